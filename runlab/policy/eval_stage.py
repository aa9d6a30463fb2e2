"""The ``eval-policy`` stage: every variant of a train-policy run on fixed command schedules with
randomisation off and on; ``metrics.json``, ``report.md``, PNG plots and one MCAP file per
episode under ``<data>/runs/eval-policy/<run name>/``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Group
from rich.table import Table

from runlab.paths import runs_dir
from runlab.stages import StageContext, find_stage_run


def find_policy_run(ctx: StageContext) -> Path:
    return find_stage_run(ctx, "train-policy", ctx.options.get("run"))


def run(ctx: StageContext) -> dict[str, Any]:
    from runlab.models.checkpoint import load_generator
    from runlab.models.store_adapter import load_store_split
    from runlab.overrides import apply_overrides
    from runlab.paths import store_dir
    from runlab.policy import plots
    from runlab.policy.config import PolicyConfig, policy_schema
    from runlab.policy.evaluate import evaluate_variant, reference_halves
    from runlab.policy.train_stage import progress_bar
    from runlab.sim.config import SimConfig
    from runlab.sim.model import build_sim_model
    from runlab.threads import set_torch_threads

    run_dir = find_policy_run(ctx)
    info = json.loads((run_dir / "run.json").read_text())
    overrides = list(ctx.options.get("set") or [])
    raw = info["policy_config"]
    pcfg = PolicyConfig(apply_overrides(raw, overrides, policy_schema(raw=raw)))
    sim_cfg = SimConfig(info["sim_config"])
    set_torch_threads(int(pcfg.train["torch_threads"]))
    gen = load_generator(info["generator"])
    store = Path(ctx.options.get("store") or store_dir(ctx.data_root))
    split = load_store_split(store, info.get("store_version"))
    drop = round(0.5 * 50)
    halves = reference_halves(gen, [c.motion for c in split.test.clips], drop, 50.0)
    out = runs_dir(ctx.data_root, "eval-policy") / info["run"]
    out.mkdir(parents=True, exist_ok=True)
    sim = build_sim_model(sim_cfg)
    wanted = ctx.options.get("variants")
    variants = [v["variant"] for v in info["variants"]]
    if wanted:
        variants = [v for v in variants if v in str(wanted).split(",")]
    started = time.time()
    results: dict[str, Any] = {}
    with progress_bar() as progress:
        for variant in variants:
            vdir = out / variant
            vdir.mkdir(parents=True, exist_ok=True)
            results[variant] = evaluate_variant(
                variant,
                run_dir / variant / "checkpoints" / "last.pt",
                pcfg,
                sim_cfg,
                sim,
                gen,
                halves,
                vdir,
                progress,
                meta={
                    "policy_run": info["run"],
                    "seed": pcfg.raw["seed"],
                    "cmg_seed": pcfg.raw["cmg_seed"],
                },
            )
    ramps = {
        v: {
            k: dict(np.load(out / v / f"ramp_{k}.npz"))
            for k in ("randomization_off", "randomization_on")
            if (out / v / f"ramp_{k}.npz").is_file()
        }
        for v in variants
    }
    figures = [
        str(plots.speed_tracking(ramps, out / "speed_tracking.png")),
        str(
            plots.reward_curves(
                {v: run_dir / v / "history.json" for v in variants}, out / "reward_curves.png"
            )
        ),
        str(plots.velocity_error_bins(results, out / "velocity_error_bins.png")),
    ]
    meta = {
        "policy_run": str(run_dir),
        "generator": info["generator"],
        "store_version": info.get("store_version"),
        "policy_seed": pcfg.raw["seed"],
        "cmg_seed": pcfg.raw["cmg_seed"],
        "train": {
            v["variant"]: {k: v[k] for k in ("env_steps", "wall_s")} for v in info["variants"]
        },
    }
    report = markdown_report(results, meta)
    (out / "report.md").write_text(report)
    (out / "metrics.json").write_text(
        json.dumps({"meta": meta, "results": results}, indent=2, default=float)
    )
    return {
        "run_dir": str(out),
        "policy_run": str(run_dir),
        "store_version": info.get("store_version"),
        "seconds": round(time.time() - started, 1),
        "figures": figures,
        "report": str(out / "report.md"),
        "mcap_files": sum(
            len(s.get("mcap", [])) for r in results.values() for s in r["settings"].values()
        ),
        "table": summary_rows(results),
    }


def summary_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for variant, r in results.items():
        for setting, m in r["settings"].items():
            fd = m.get("FD_frame") or {}
            rows.append(
                {
                    "variant": variant,
                    "randomization": setting == "randomization_on",
                    "episodes": m["episodes"],
                    "survival": m["survival"],
                    "E_qpos": m["E_qpos"],
                    "E_qvel": m["E_qvel"],
                    "E_vel": m["E_vel"],
                    "FD_frame": fd.get("fd"),
                    "FD_floor": fd.get("floor"),
                    "FD_n": fd.get("n"),
                    "mean_return": m["mean_return"],
                }
            )
    return rows


def _fmt(x: Any, spec: str = ".3f") -> str:
    return "–" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, spec)


def markdown_report(results: dict[str, Any], meta: dict[str, Any]) -> str:
    lines = [
        "# Policy evaluation",
        "",
        f"Policy run `{meta['policy_run']}`; motion prior `{meta['generator']}` (store version "
        f"{meta['store_version']}). Policy seed {meta['policy_seed']}, CMG seed {meta['cmg_seed']} "
        "(one training seed per variant at this budget).",
        "",
        "Metrics as docs/metrics.md defines them: E_qpos/E_qvel per-joint mean absolute error to "
        "the CMG "
        "reference under the same commands (for w/o CMG, the CMG run open-loop alongside), E_vel "
        "mean ‖v_xy − c_xy‖ after the first second, FD_frame of rollout frames against the store's "
        "test frames with the floor at the same N, survival = share of episodes without a fall.",
        "",
        "| variant | randomisation | episodes | train env steps | survival | E_qpos (rad) | "
        "E_qvel (rad/s) | E_vel (m/s) | FD_frame | floor | N | mean return |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in summary_rows(results):
        train = meta["train"].get(row["variant"], {})
        lines.append(
            f"| {row['variant']} | {'on' if row['randomization'] else 'off'} | {row['episodes']} | "
            f"{train.get('env_steps', 0):,} | {_fmt(row['survival'], '.2f')} | "
            f"{_fmt(row['E_qpos'])} | {_fmt(row['E_qvel'])} | {_fmt(row['E_vel'])} | "
            f"{_fmt(row['FD_frame'], '.2f')} | {_fmt(row['FD_floor'], '.2f')} | "
            f"{row['FD_n'] or '–'} | {_fmt(row['mean_return'], '.1f')} |"
        )
    lines += ["", "## Per schedule (randomisation off)", ""]
    lines += [
        "| variant | schedule | survival | mean length (s) | E_qpos | E_vel |",
        "|---|---|---|---|---|---|",
    ]
    for variant, r in results.items():
        for name, m in r["settings"]["randomization_off"]["per_schedule"].items():
            lines.append(
                f"| {variant} | {name} | {_fmt(m['survival'], '.2f')} | "
                f"{_fmt(m['mean_length_s'], '.1f')} | {_fmt(m['E_qpos'])} | {_fmt(m['E_vel'])} |"
            )
    return "\n".join(lines) + "\n"


def render(summary: dict[str, Any]):
    head = Table(title=f"eval-policy → {summary['run_dir']}", show_header=False)
    head.add_row("policy run", summary["policy_run"])
    head.add_row("report", summary["report"])
    head.add_row("MCAP episodes", str(summary["mcap_files"]))
    head.add_row("figures", "\n".join(summary["figures"]))
    head.add_row("time", f"{summary['seconds']:.0f} s")
    table = Table(title="variants")
    for col in (
        "variant",
        "DR",
        "episodes",
        "survival",
        "E_qpos",
        "E_qvel",
        "E_vel",
        "FD/floor (N)",
    ):
        table.add_column(col)
    for r in summary["table"]:
        fd = (
            f"{r['FD_frame']:.1f}/{r['FD_floor']:.2f} ({r['FD_n']})"
            if r["FD_frame"] is not None
            else "–"
        )
        table.add_row(
            r["variant"],
            "on" if r["randomization"] else "off",
            str(r["episodes"]),
            _fmt(r["survival"], ".2f"),
            _fmt(r["E_qpos"]),
            _fmt(r["E_qvel"]),
            _fmt(r["E_vel"]),
            fd,
        )
    return Group(head, table)
