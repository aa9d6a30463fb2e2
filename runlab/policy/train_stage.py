"""The ``train-policy`` stage: train every configured variant on the frozen CMG of a train-cmg run.

Outputs go to ``<data>/runs/train-policy/<run name>/<variant>/`` (default run name
``<cmg run>-<config hash>``): ``checkpoints/last.pt`` (full state, exact resume),
``tensorboard/`` (rsl_rl's scalars plus each reward term), ``history.json``, ``policy.onnx``,
``rsl_rl.log`` (the runner's console output), and ``run.json`` for the whole run.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from rich.console import Console, Group
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from runlab.paths import runs_dir
from runlab.policy.progress import StatusColumn
from runlab.stages import StageContext, provenance


def cmg_run_dir(ctx: StageContext) -> Path:
    from runlab.models.eval_cmg_stage import find_run

    opts = dict(ctx.options)
    return find_run(StageContext(ctx.data_root, {"run": opts.get("cmg_run")}))


SIM_SECTIONS = ("sim", "rewards", "randomization")


def train_policy_schema(name: str = "policy.toml"):
    """One schema for ``--set``: the policy config's keys and the simulator's (under ``sim.``,
    ``rewards.`` and ``randomization.``), so a typo's nearest keys come from both."""
    from runlab.config_schema import Schema, merge
    from runlab.policy.config import policy_schema
    from runlab.sim.config import sim_schema

    policy, sim = policy_schema(name), sim_schema()
    files = {**{k: policy.file for k in policy.template}, **sim.files}
    return Schema(merge(policy.template, sim.template), policy.file, files, policy.example)


def resolve(ctx: StageContext):
    from runlab.overrides import check_overrides
    from runlab.policy.config import load_policy_config
    from runlab.sim.config import load_sim_config

    opts = ctx.options
    name = opts.get("config") or "policy.toml"
    overrides = list(opts.get("set") or [])
    check_overrides(overrides, train_policy_schema(name))
    sim_overrides = [o for o in overrides if o.split(".")[0].strip() in SIM_SECTIONS]
    policy_overrides = [o for o in overrides if o not in sim_overrides]
    if opts.get("variants"):
        names = [v.strip() for v in str(opts["variants"]).split(",") if v.strip()]
        policy_overrides.append(f"run_variants={json.dumps(names)}")
    return load_policy_config(name, policy_overrides), load_sim_config(sim_overrides)


def generator_path(cmg_dir: Path, seed: int) -> Path:
    path = cmg_dir / "cmg" / f"seed{seed}" / "generator.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no CMG generator for seed {seed} in {cmg_dir} ({path})")
    return path


def progress_bar() -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        StatusColumn(),
        console=Console(stderr=True),
        transient=True,
    )


def run(ctx: StageContext) -> dict[str, Any]:
    from runlab.models.checkpoint import load_generator
    from runlab.policy.train import train_variant
    from runlab.sim.model import build_sim_model
    from runlab.threads import set_torch_threads

    pcfg, sim_cfg = resolve(ctx)
    set_torch_threads(int(pcfg.train["torch_threads"]))
    cmg_dir = cmg_run_dir(ctx)
    gen_path = generator_path(cmg_dir, int(pcfg.raw["cmg_seed"]))
    gen = load_generator(gen_path)
    name = ctx.options.get("run_name") or f"{cmg_dir.name}-{pcfg.hash()[:8]}-{sim_cfg.hash()[:6]}"
    out = runs_dir(ctx.data_root, "train-policy") / name
    sim = build_sim_model(sim_cfg)
    started = time.time()
    results = []
    with progress_bar() as progress:
        for variant in pcfg.variant_names:
            results.append(
                train_variant(
                    pcfg,
                    sim_cfg,
                    gen,
                    variant,
                    out / variant,
                    resume=bool(ctx.options.get("resume")),
                    progress=progress,
                    sim=sim,
                )
            )
    info = {
        "stage": "train-policy",
        "run": name,
        "run_dir": str(out),
        "cmg_run": str(cmg_dir),
        "generator": str(gen_path),
        "store_version": gen.meta.get("store_version"),
        "config": ctx.options.get("config") or "policy.toml",
        "overrides": list(ctx.options.get("set") or []),
        "policy_config": pcfg.raw,
        "sim_config": sim_cfg.raw,
        "variants": results,
        **provenance(),
        "seconds": round(time.time() - started, 1),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps(info, indent=2, sort_keys=True, default=str))
    return {
        k: info[k] for k in ("run", "run_dir", "cmg_run", "generator", "store_version", "seconds")
    } | {
        "variants": [
            {
                k: r[k]
                for k in (
                    "variant",
                    "iterations",
                    "env_steps",
                    "wall_s",
                    "samples_per_s",
                    "untrained",
                    "trained",
                    "command_level",
                    "onnx",
                )
            }
            for r in results
        ]
    }


def render(summary: dict[str, Any]):
    head = Table(title=f"train-policy → {summary['run_dir']}", show_header=False)
    head.add_row("motion prior", f"{summary['generator']} (store v{summary['store_version']})")
    head.add_row("time", f"{summary['seconds']:.0f} s")
    table = Table(title="untrained → trained (fixed commands, randomisation off)")
    cols = ("variant", "env steps", "steps/s", "command box", "return", "reward/step", "survival")
    for col in (*cols, "ONNX Δ"):
        table.add_column(col)
    for v in summary["variants"]:
        u, t = v["untrained"], v["trained"]
        table.add_row(
            v["variant"],
            f"{v['env_steps']:,}",
            f"{v['samples_per_s']:.0f}",
            f"{v.get('command_level', 1.0):.0%}",
            f"{u['mean_return']:.1f} → {t['mean_return']:.1f}",
            f"{u['mean_reward_per_step']:.2f} → {t['mean_reward_per_step']:.2f}",
            f"{u['survival']:.2f} → {t['survival']:.2f}",
            f"{v['onnx']['max_abs_diff']:.1e}",
        )
    return Group(head, table)
