"""The ``eval-cmg`` stage: every metric of docs/metrics.md for every generator and seed of a
``train-cmg`` run, as ``metrics.json``, ``report.md`` and PNG plots under
``<data>/runs/eval-cmg/<run name>/``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table

from runlab.paths import runs_dir
from runlab.stages import StageContext, find_stage_run


def find_run(ctx: StageContext) -> Path:
    """``--run`` (a folder or a run name), else the run of the last train-cmg summary."""
    return find_stage_run(ctx, "train-cmg", ctx.options.get("run"))


def selection_info(cfg: Any) -> dict[str, Any]:
    """How the run chose its exported epochs, and whether that choice already looked at the
    standing-start grid rollouts the checks below judge (then those checks are not independent
    evidence; FD on the test split, the test starts and the off-grid commands still are)."""
    sc = cfg.train.selection
    rollouts = sc.seconds > 0
    return {
        "rollout_seconds": sc.seconds,
        "command_set": sc.command_set if rollouts else None,
        "rank": sc.rank,
        "start_epoch": sc.start_epoch if rollouts or sc.rank != "loss" else 0,
        "on_eval_grid": bool(
            rollouts and sc.command_set == "grid" and sc.seconds >= cfg.eval.stability_s
        ),
    }


FD_RATIO_LIMIT = 3.0  # acceptance: FD_frame within 3x its floor (seed mean)


def checks(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The acceptance checks of the CMG, on its seed means."""
    if "cmg" not in results["generators"]:
        return []
    agg = results["generators"]["cmg"]["aggregate"]
    per = results["generators"]["cmg"]["per_seed"]
    ratio = agg["FD_frame / floor"]["mean"]
    n = per[0]["fd_frame"]["n"]
    div = max(m["stability"]["standing"]["divergence_rate"] for m in per)
    frz = [m["stability"]["standing"]["freeze_rate"] for m in per]
    frz_max = max((f for f in frz if f == f), default=float("nan"))
    slope = agg["cadence slope"]["mean"]
    trans = agg["walk-run transition"]
    selected = (
        " (checkpoints selected on these rollouts: train.selection)"
        if results.get("selection", {}).get("on_eval_grid")
        else ""
    )
    return [
        {
            "name": "FD_frame within 3x its floor",
            "ok": bool(ratio <= FD_RATIO_LIMIT),
            # three decimals and the seeds: a mean of 3.004 printed as "3.00" reads as a pass
            "detail": f"seed mean {ratio:.3f} (seeds "
            + ", ".join(f"{m['fd_frame']['ratio']:.3f}" for m in per)
            + f") at N = {n}, limit {FD_RATIO_LIMIT:g}",
        },
        {
            "name": "no divergence from standing, any grid command",
            "ok": bool(div == 0.0),
            "detail": f"worst seed {div:.3f}{selected}",
        },
        {
            "name": "no freeze from standing, any judged grid command",
            "ok": bool(frz_max == 0.0),
            "detail": f"worst seed {frz_max:.3f}{selected}",
        },
        {
            "name": "cadence rises with commanded speed",
            "ok": bool(slope > 0),
            "detail": f"slope {slope:.1f} spm per m/s",
        },
        {
            "name": "walk-run transition between 1.5 and 2.5 m/s",
            "ok": bool(trans["finite"] == trans["seeds"] and 1.5 <= trans["mean"] <= 2.5),
            "detail": f"{trans['mean']:.2f} m/s ({trans['finite']}/{trans['seeds']} seeds cross)",
        },
    ]


def run(ctx: StageContext) -> dict[str, Any]:
    from runlab.config import load_toml
    from runlab.models.checkpoint import load_generator
    from runlab.models.config import cmg_schema, config_from_raw
    from runlab.models.eval_cmg import build_reference, evaluate_generator
    from runlab.models.plots import write_plots
    from runlab.models.report import aggregate, markdown
    from runlab.models.store_adapter import config_split, load_store_split
    from runlab.models.train_cmg_stage import parse_seeds
    from runlab.overrides import apply_overrides
    from runlab.robot import load_g1
    from runlab.sim.config import load_sim_config
    from runlab.sim.feasibility_report import prior_feasibility
    from runlab.threads import set_torch_threads

    started = time.time()
    run_dir = find_run(ctx)
    info = json.loads((run_dir / "run.json").read_text())
    opts = ctx.options
    raw = dict(info["config_values"])
    if opts.get("config"):  # evaluate with another config's [eval] section (the model is fixed)
        raw["eval"] = load_toml(opts["config"]).get("eval", {})
    cfg = config_from_raw(apply_overrides(raw, opts.get("set"), cmg_schema()))
    set_torch_threads(cfg.train.threads)
    version = opts.get("store_version")
    version = info["store_version"] if version is None else version
    split = load_store_split(
        info["store"],
        version,
        accepted_only=cfg.data.accepted_only,
        command_lowpass_s=cfg.data.command_lowpass_s,
        command_lead_s=cfg.data.command_lead_s,
        split=config_split(cfg.data),
    )
    from runlab.models.data_grid import cell_coverage, with_data_grid

    train_commands = split.train.commands()
    config_hash = cfg.hash  # of the config as given; the grid below is derived from the data
    cfg = with_data_grid(cfg, train_commands)
    g1 = load_g1()
    ref = build_reference(split, cfg, g1)
    wanted = parse_seeds(opts.get("seeds"))
    per_kind: dict[str, list[dict[str, Any]]] = {}
    ramps: dict[str, Any] = {}
    feasibility: dict[str, Any] = {}
    for entry in info["generators"]:
        if wanted and entry["seed"] not in wanted:
            continue
        gen = load_generator(run_dir / entry["path"])
        metrics, arrays = evaluate_generator(gen, ref, cfg, g1, seed=entry["seed"])
        per_kind.setdefault(entry["kind"], []).append(
            {"seed": entry["seed"], "epoch": gen.meta.get("epoch"), **metrics}
        )
        ramps.setdefault(entry["kind"], arrays["ramp"])
        if entry["kind"] == "cmg":
            feasibility[str(entry["seed"])] = prior_feasibility(gen, load_sim_config())
    out = runs_dir(ctx.data_root, "eval-cmg") / info["run"]
    results: dict[str, Any] = {
        "stage": "eval-cmg",
        "run": info["run"],
        "train_run_dir": str(run_dir),
        "store": info["store"],
        "store_version": split.test.source["store_version"],
        "test": split.counts()["test"],
        "test_clips": [c.clip_id for c in split.test.clips],
        "generators": {
            k: {"seeds": [m["seed"] for m in v], "aggregate": aggregate(v), "per_seed": v}
            for k, v in per_kind.items()
        },
        "reference_gait": ref.gait,
        "overrides": list(opts.get("set") or []),
        "selection": selection_info(cfg),
        "feasibility": feasibility,
        "grid_coverage": cell_coverage(train_commands, cfg.eval),
    }
    results["checks"] = checks(results)
    results["plots"] = write_plots(results, ramps, out / "plots")
    results["seconds"] = round(time.time() - started, 1)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(results, indent=2, sort_keys=True, default=str))
    (out / "report.md").write_text(markdown(results))
    (out / "run.json").write_text(
        json.dumps(
            {
                "stage": "eval-cmg",
                "train_run": str(run_dir),
                "store": info["store"],
                "store_version": results["store_version"],
                "config_hash": config_hash,
                "overrides": results["overrides"],
                "seconds": results["seconds"],
            },
            indent=2,
        )
    )
    return {
        "out_dir": str(out),
        "report": str(out / "report.md"),
        "run": info["run"],
        "store_version": results["store_version"],
        "seconds": results["seconds"],
        "checks": results["checks"],
        "plots": results["plots"],
        "table": {k: v["aggregate"] for k, v in results["generators"].items()},
        "fd_frame_n": {
            k: v["per_seed"][0]["fd_frame"]["n"] for k, v in results["generators"].items()
        },
    }


def render(summary: dict[str, Any]):
    from runlab.models.report import ROWS

    kinds = sorted(summary["table"], key=lambda k: (k != "cmg", k))  # JSON sorts keys
    table = Table(title=f"eval-cmg (store v{summary['store_version']}) → {summary['report']}")
    table.add_column("metric")
    for k in kinds:
        table.add_column(k)
    for label, _, fmt, unit in ROWS:
        cells = []
        for k in kinds:
            a = summary["table"][k][label]
            cells.append("n/a" if a["finite"] == 0 else f"{a['mean']:{fmt}} ± {a['std']:{fmt}}")
        table.add_row(f"{label} {unit}".strip(), *cells)
    parts: list[Any] = [table, f"FD N: {summary['fd_frame_n']}"]
    for c in summary["checks"]:
        mark = "[green]ok[/green]" if c["ok"] else "[red]no[/red]"
        parts.append(f"{mark} {c['name']}: {c['detail']}")
    return Group(*parts)
