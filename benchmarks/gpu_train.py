"""Paper-scale residual-policy training for a fixed wall time, everything under one folder.

On a CUDA machine (MuJoCo Warp on the GPU, the learner on CUDA)::

    python benchmarks/gpu_train.py --cmg data/runs/train-cmg/<run>/cmg/seed0/generator.pt \\
        --minutes 8 --out gpu_run

trains ``assets/policy_large.toml``'s variants one after another, each for ``--minutes``, and
prints environment steps per second, the learning curve (episode length, return, falls,
curriculum level) and the end-of-training check. ``--backend warp --device cpu`` runs the same
path on Warp's CPU device (the tests do, at a tiny size). Needs no clip store: only a generator.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from runlab.config import ConfigError
from runlab.models.checkpoint import CheckpointError, load_generator
from runlab.policy.config import load_policy_config
from runlab.policy.train import train_variant
from runlab.sim.config import load_sim_config
from runlab.sim.model import build_sim_model


def _args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cmg", required=True, help="generator.pt of a trained CMG")
    p.add_argument("--out", required=True, help="output folder (one sub-folder per variant)")
    p.add_argument("--minutes", type=float, default=8.0, help="training wall time per variant")
    p.add_argument("--config", default="policy_large.toml")
    p.add_argument("--variants", help="comma-separated (default: the config's run_variants)")
    p.add_argument("--backend", default="warp:cuda", help="warp:cuda | warp | cpu")
    p.add_argument("--device", default="cuda", help="torch device of the learner and buffers")
    p.add_argument("--num-envs", type=int, help="default: the config's")
    p.add_argument("--set", action="append", default=[], help="policy or sim override")
    return p.parse_args(argv)


def curve_rows(history: list[dict], rows: int = 8) -> list[dict]:
    """About ``rows`` evenly spaced points of a training history (the last one included)."""
    if not history:
        return []
    step = max(1, len(history) // rows)
    picked = history[::step]
    if picked[-1] is not history[-1]:
        picked.append(history[-1])
    return picked


def main(argv: list[str] | None = None) -> int:
    args = _args(argv)
    out = Path(args.out)
    sim_keys = ("sim", "rewards", "randomization")
    sim_sets = [s for s in args.set if s.split(".")[0] in sim_keys]
    overrides = [s for s in args.set if s not in sim_sets]
    overrides += [
        f'env.backend="{args.backend}"',
        f'env.device="{args.device}"',
        f"train.max_wall_s={60.0 * args.minutes}",
    ]
    if args.num_envs:
        overrides.append(f"env.num_envs={args.num_envs}")
    if args.variants:
        names = [v.strip() for v in args.variants.split(",") if v.strip()]
        overrides.append(f"run_variants={json.dumps(names)}")
    try:
        pcfg = load_policy_config(args.config, overrides)
        sim_cfg = load_sim_config(sim_sets)
        gen = load_generator(args.cmg, "cpu")
    except (CheckpointError, ConfigError, FileNotFoundError, ValueError) as exc:
        print(f"gpu_train: {exc}", file=sys.stderr)
        return 2
    sim = build_sim_model(sim_cfg)
    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    results = []
    for name in pcfg.variant_names:
        print(f"== {name}: {pcfg.env['num_envs']} envs on {args.backend}, {args.minutes:g} min")
        r = train_variant(pcfg, sim_cfg, gen, name, out / name, sim=sim)
        history = json.loads((out / name / "history.json").read_text())["history"]
        print(f"{'iter':>6} {'env steps':>12} {'wall s':>8} {'ep len s':>9} {'return':>8} "
              f"{'falls':>6} {'box':>5}")  # fmt: skip
        for h in curve_rows(history):
            length, ret, fall = (
                h["mean_episode_length_s"],
                h["mean_episode_return"],
                h["fall_fraction"],
            )
            print(
                f"{h['iteration']:>6} {h['env_steps']:>12,} {h['wall_s']:>8.0f} "
                f"{'-' if length is None else f'{length:.2f}':>9} "
                f"{'-' if ret is None else f'{ret:.2f}':>8} "
                f"{'-' if fall is None else f'{fall:.2f}':>6} {h['command_level']:>5.0%}"
            )
        u, t = r["untrained"], r["trained"]
        print(
            f"{name}: {r['env_steps']:,} env steps in {r['wall_s']:.0f} s = "
            f"{r['samples_per_s']:,.0f} env steps/s; check untrained → trained: return "
            f"{u['mean_return']:.1f} → {t['mean_return']:.1f}, survival "
            f"{u['survival']:.2f} → {t['survival']:.2f}"
        )
        results.append(r)
    summary = {
        "config": args.config,
        "overrides": overrides + sim_sets,
        "backend": args.backend,
        "device": args.device,
        "generator": args.cmg,
        "seconds": round(time.time() - started, 1),
        "variants": results,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    print(f"everything under {out}/ (summary.json, <variant>/history.json, checkpoints, ONNX)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
