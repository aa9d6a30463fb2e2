"""The ``train-cmg`` stage: train the CMG and the CVAE baseline for every seed on one store version.

Outputs go to ``<data>/runs/train-cmg/<run name>/`` (default name ``v<store version>-<config
hash>``): one folder per generator and seed (``generator.pt``, ``checkpoints/last.pt``,
``tensorboard/``), the CMG's ONNX export, and ``run.json`` saying exactly what the run was made
from (store, version, config and overrides, split membership, code version).
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table

from runlab.config import ConfigError
from runlab.paths import runs_dir, store_dir
from runlab.stages import StageContext


def parse_seeds(text: str | None) -> tuple[int, ...] | None:
    if not text:
        return None
    try:
        return tuple(int(s) for s in str(text).split(",") if s.strip())
    except ValueError as exc:
        raise ValueError(f"--seeds takes comma-separated integers, got {text!r}") from exc


def resolve_config(ctx: StageContext):
    from runlab.models.config import config_from_raw, load_cmg_config

    opts = ctx.options
    cfg = load_cmg_config(opts.get("config") or "cmg.toml", opts.get("set") or [])
    seeds = parse_seeds(opts.get("seeds"))
    if seeds:
        cfg = config_from_raw({**cfg.raw, "seeds": list(seeds)})
    return cfg


def run(ctx: StageContext) -> dict[str, Any]:
    import torch

    import runlab
    from runlab.datasets.store import git_commit
    from runlab.models.export import export_onnx
    from runlab.models.store_adapter import config_split, load_store_split
    from runlab.models.train_cmg import Trainer
    from runlab.sim.feasibility import poses_hold
    from runlab.threads import set_torch_threads

    opts = ctx.options
    cfg = resolve_config(ctx)
    set_torch_threads(cfg.train.threads)
    store = Path(opts.get("store") or store_dir(ctx.data_root))
    split = load_store_split(
        store,
        opts.get("store_version"),
        accepted_only=cfg.data.accepted_only,
        command_lowpass_s=cfg.data.command_lowpass_s,
        command_lead_s=cfg.data.command_lead_s,
        split=config_split(cfg.data),
    )
    version = split.train.source["store_version"]
    if split.train.fps != cfg.fps:  # the generator steps once per stored frame
        raise ConfigError(
            f"CMG fps {cfg.fps:g} Hz differs from the store's frame rate {split.train.fps:g} Hz "
            f"(store {store}, version {version})"
        )
    name = opts.get("run_name") or f"v{version}-{cfg.hash[:8]}"
    out = runs_dir(ctx.data_root, "train-cmg") / name
    meta = {"store": str(store.resolve()), "store_version": version, "store_fps": split.train.fps}
    started = time.time()
    generators, sampler_report = [], None
    for kind in cfg.models:
        for seed in cfg.seeds:
            trainer = Trainer(kind, cfg, split, seed, out / kind / f"seed{seed}", meta,
                              standing_check=poses_hold)  # fmt: skip
            result = trainer.fit(resume=bool(opts.get("resume")))
            sampler_report = sampler_report or result.sampler_report
            last = result.history[-1] if result.history else {}
            generators.append(
                {
                    "kind": kind,
                    "seed": seed,
                    "path": str(result.generator.relative_to(out)),
                    "best_epoch": result.best_epoch,
                    "seconds": round(result.seconds, 1),
                    "resumed_from_epoch": result.resumed_from,
                    "final": {k: last.get(k) for k in ("train_mse", "val_teacher", "val_rollout")},
                    "history": result.history,
                    **result.extra,
                }
            )
    onnx = None
    if "cmg" in cfg.models:
        first = next(g for g in generators if g["kind"] == "cmg")
        onnx = export_onnx(out / first["path"], out / "cmg" / f"seed{first['seed']}" / "cmg.onnx")
    run_info = {
        "stage": "train-cmg",
        "run": name,
        "run_dir": str(out),
        "store": str(store.resolve()),
        "store_version": version,
        "config": opts.get("config") or "cmg.toml",
        "overrides": list(opts.get("set") or []),
        "config_hash": cfg.hash,
        "config_values": cfg.raw,
        "split": {
            k: {**v, "clip_ids": [c.clip_id for c in getattr(split, k).clips]}
            for k, v in split.counts().items()
        },
        "split_units": split.train.source.get("split"),  # the unit used and units per split
        "sampler": sampler_report,
        "generators": generators,
        "onnx": onnx,
        "runlab_version": runlab.__version__,
        "git_commit": git_commit(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "seconds": round(time.time() - started, 1),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps(run_info, indent=2, sort_keys=True, default=str))
    return {
        k: run_info[k]
        for k in (
            "run",
            "run_dir",
            "store",
            "store_version",
            "config_hash",
            "split",
            "onnx",
            "seconds",
        )
    } | {
        "generators": [
            {k: g[k] for k in ("kind", "seed", "path", "best_epoch", "seconds", "final")}
            for g in generators
        ],
        "sampler_ratio": {
            k: (sampler_report or {}).get(k)
            for k in ("ratio_before", "ratio_after_expected", "ratio_after_sampled")
        },
    }


def render(summary: dict[str, Any]):
    head = Table(title=f"train-cmg → {summary['run_dir']}", show_header=False)
    head.add_row("store", f"{summary['store']} (version {summary['store_version']})")
    for part, c in summary["split"].items():
        head.add_row(f"{part} split", f"{c['clips']} clips, {c['frames']} frames")
    r = summary.get("sampler_ratio") or {}
    if r.get("ratio_before") is not None:
        head.add_row(
            "sampler rare/common", f"{r['ratio_before']:.3f} → {r['ratio_after_sampled']:.3f}"
        )
    if summary.get("onnx"):
        head.add_row(
            "ONNX",
            f"{summary['onnx']['path']} (max |onnx - torch| {summary['onnx']['max_abs_diff']:.2e})",
        )
    head.add_row("time", f"{summary['seconds']:.0f} s")
    table = Table(title="generators")
    for col in ("kind", "seed", "best epoch", "train mse", "val teacher", "val rollout", "s"):
        table.add_column(col)
    for g in summary["generators"]:
        f = g["final"]
        table.add_row(
            g["kind"],
            str(g["seed"]),
            str(g["best_epoch"]),
            *(
                f"{f[k]:.4f}" if f.get(k) is not None else "-"
                for k in ("train_mse", "val_teacher", "val_rollout")
            ),
            f"{g['seconds']:.0f}",
        )
    return Group(head, table)
