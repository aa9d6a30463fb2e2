"""The feasibility check as tables: a generator per command, the store per clip.

``python -m runlab.sim.feasibility_report --cmg-run NAME`` (or ``--store``) prints a one-screen
table; ``eval-cmg`` puts the generator table in its report. Definitions in
``runlab/sim/feasibility.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from runlab.cli_types import OneLineParser, positive_float, positive_int, set_action
from runlab.config import ConfigError
from runlab.datasets.errors import StoreError
from runlab.models.checkpoint import CheckpointError
from runlab.models.report import command_label
from runlab.sim.balance import BalanceGains, feedback_residual, load_gains
from runlab.sim.config import SimConfig, load_sim_config
from runlab.sim.feasibility import (
    clip_references,
    cmg_references,
    commanded_displacement,
    track_references,
)

# Forward speeds judged from standing, plus a turn and a side step.
DEFAULT_COMMANDS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0),
    (0.5, 0.0, 0.0),
    (1.0, 0.0, 0.0),
    (1.5, 0.0, 0.0),
    (2.5, 0.0, 0.0),
    (1.0, 0.0, 0.5),
    (0.0, 0.3, 0.0),
)


def prior_feasibility(
    generator,
    cfg: SimConfig,
    commands: tuple[tuple[float, float, float], ...] = DEFAULT_COMMANDS,
    seconds: float | None = None,
    randomize: tuple[bool, ...] = (False, True),
    draws: int = 4,
    seed: int = 0,
    balance: BalanceGains | None = None,
) -> dict[str, Any]:
    """The generator from its standing frame at each command, tracked with zero residual (with
    ``balance``: the balance feedback in the residual's place).

    With randomisation, ``draws`` robots per command (the table reports their mean and worst).
    Without, one robot: the nominal run is deterministic."""
    seconds = float(cfg.sim["episode"]["length_s"]) if seconds is None else float(seconds)
    steps = round(seconds / cfg.control_dt) + 1
    cmd = np.asarray(commands, dtype=np.float64)
    rows: list[dict[str, Any]] = []
    for rnd in randomize:
        k = draws if rnd else 1
        batch = np.repeat(cmd, k, axis=0)
        refs = cmg_references(generator, batch, steps, seed=seed)
        feedback = None if balance is None else feedback_residual(balance, batch)
        res = track_references(cfg, refs, randomize=rnd, seed=seed, residual=feedback)
        # drift against where the command would have taken the base by the time it fell
        want = commanded_displacement(batch, res.time_to_fall)
        res = replace(res, reference_xy=want)
        for c in range(len(cmd)):
            idx = np.arange(c * k, (c + 1) * k)
            worst = idx[np.argmin(res.time_to_fall[idx])]
            rows.append(
                {
                    "command": [float(x) for x in cmd[c]],
                    "randomized": bool(rnd),
                    "n": int(k),
                    "time_to_fall_s": float(res.time_to_fall[idx].mean()),
                    "time_to_fall_min_s": float(res.time_to_fall[idx].min()),
                    "survived": float((~res.fell[idx]).mean()),
                    "drift_m": float(np.linalg.norm(res.drift_xy[idx], axis=1).mean()),
                    "drift_error_m": float(res.drift_error[idx].mean()),
                    "tracking_error_rad": float(res.tracking_error[idx].mean()),
                    "saturated": res.saturated_joints(int(worst)),
                }
            )
    return {"seconds": (steps - 1) * cfg.control_dt, "gains": gains_label(cfg), "rows": rows}


def clip_feasibility(
    store, version=None, cfg: SimConfig | None = None, randomize: bool = False, seed: int = 0
) -> dict[str, Any]:
    """Every clip of a store version (accepted or not, no mirrors) tracked from its first frame."""
    from runlab.datasets.arrays import read_arrays

    cfg = cfg or load_sim_config()
    arrays = read_arrays(
        store,
        version,
        ["joint_pos", "joint_vel", "root_pos", "root_quat"],
        accepted_only=False,
        include_mirrors=False,
    )
    if arrays.n_clips == 0:
        return {"version": arrays.version, "gains": gains_label(cfg), "rows": []}
    clips = [arrays.clip(i) for i in range(arrays.n_clips)]
    refs, lengths, xy, base = clip_references(
        [c["joint_pos"] for c in clips],
        [c["joint_vel"] for c in clips],
        [c["root_pos"] for c in clips],
        [c["root_quat"] for c in clips],
        1.0 / cfg.control_dt,
    )
    res = track_references(cfg, refs, xy, base, randomize=randomize, seed=seed)
    classes = dict(
        zip(
            arrays.clips["clip_id"].to_pylist(),
            arrays.clips["motion_class"].to_pylist(),
            strict=True,
        )
    )
    rows = []
    for i, cid in enumerate(arrays.clip_ids):
        duration = (lengths[i] - 1) * cfg.control_dt
        held = min(float(res.time_to_fall[i]), duration)
        rows.append(
            {
                "clip_id": cid,
                "motion_class": classes.get(cid),
                "duration_s": duration,
                "held_s": held,
                "held_pct": 100.0 * held / max(duration, 1e-9),
                **{k: v for k, v in res.row(i).items() if k != "time_to_fall_s"},
            }
        )
    return {"version": arrays.version, "gains": gains_label(cfg), "rows": rows}


def gains_label(cfg: SimConfig) -> str:
    act = cfg.sim["actuation"]
    return (
        f"{act['natural_frequency_hz']:g} Hz, ζ = {act['damping_ratio']:g}, "
        f"action scale at {act.get('action_scale_hz', act['natural_frequency_hz']):g} Hz"
    )


def _print_table(title: str, header: list[str], rows: list[list[str]]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for h in header:
        table.add_column(h)
    for r in rows:
        table.add_row(*r)
    Console(width=160).print(table)


def _balance_arg(value: str | None, cfg: SimConfig) -> BalanceGains | None:
    if value is None:
        return None
    if value == "config":
        return BalanceGains.from_dict(cfg.balance)
    return load_gains(Path(value))


def add_generator_args(p: argparse.ArgumentParser) -> argparse._MutuallyExclusiveGroup:
    """``--cmg-run`` / ``--cmg`` (one required), ``--seed`` and ``--data``: which generator;
    returns the group so a command can add another source to it."""
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--cmg-run", help="train-cmg run name under <data>/runs/train-cmg")
    src.add_argument("--cmg", help="a generator.pt file")
    p.add_argument("--seed", type=int, default=0, help="CMG seed of --cmg-run")
    p.add_argument("--data", help="data root (default: $RUNLAB_DATA or ./data)")
    return src


def load_generator_arg(args: argparse.Namespace):
    """The generator that ``--cmg`` or ``--cmg-run``/``--seed``/``--data`` name."""
    from runlab.models.checkpoint import load_generator
    from runlab.paths import data_root

    if args.cmg:
        return load_generator(args.cmg)
    run = data_root(args.data) / "runs" / "train-cmg" / args.cmg_run
    path = run / "cmg" / f"seed{args.seed}" / "generator.pt"
    if not path.is_file():
        raise ConfigError(f"{path}: no CMG seed {args.seed} in train-cmg run {args.cmg_run!r}")
    return load_generator(path)


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(
        prog="python -m runlab.sim.feasibility_report",
        description="Zero-residual feasibility of a CMG (per command) or of a store (per clip).",
    )
    src = add_generator_args(p)
    src.add_argument("--store", action="store_true", help="every clip of the clip store")
    p.add_argument("--version", help="store version (default: latest)")
    p.add_argument("--seconds", type=positive_float,
                   help="per command (default: the episode length)")  # fmt: skip
    p.add_argument("--draws", type=positive_int, default=4, help="randomised robots per command")
    p.add_argument("--set", action=set_action("runlab.sim.config:sim_schema"), default=[],
                   help="sim override, e.g. sim.actuation.natural_frequency_hz=10")  # fmt: skip
    p.add_argument("--balance", help="add the balance feedback: a gains TOML (from "
                   "balance_search --out), or 'config' for assets/sim/balance.toml")  # fmt: skip
    p.add_argument("--json", help="write the result as JSON here")
    args = p.parse_args(argv)
    try:
        cfg = load_sim_config(args.set)
        if args.store:
            from runlab.datasets.store import ClipStore
            from runlab.paths import data_root, store_dir

            store = ClipStore(store_dir(data_root(args.data)))
            result = clip_feasibility(store, args.version, cfg)
            _print_table(
                f"zero-residual tracking per clip, store v{result['version']} ({result['gains']})",
                ["clip", "class", "held s", "of s", "tracking err rad", "saturated"],
                [
                    [
                        r["clip_id"],
                        str(r["motion_class"]),
                        f"{r['held_s']:.2f}",
                        f"{r['duration_s']:.2f}",
                        f"{r['tracking_error_rad']:.3f}",
                        ", ".join(r["saturated"][:2]) or "-",
                    ]
                    for r in result["rows"]
                ],
            )
        else:
            gen = load_generator_arg(args)
            balance = _balance_arg(args.balance, cfg)
            result = prior_feasibility(
                gen, cfg, seconds=args.seconds, draws=args.draws, balance=balance
            )
            what = "zero-residual" if balance is None else f"balance feedback ({args.balance})"
            _print_table(
                f"{what} tracking of the CMG from standing ({result['gains']})",
                ["command", "DR", "N", "fall s (worst)", "survived", "drift m", "err rad"],
                [
                    [
                        command_label(r["command"]),
                        "on" if r["randomized"] else "off",
                        str(r["n"]),
                        f"{r['time_to_fall_s']:.2f} ({r['time_to_fall_min_s']:.2f})",
                        f"{r['survived']:.2f}",
                        f"{r['drift_m']:.2f}",
                        f"{r['tracking_error_rad']:.3f}",
                    ]
                    for r in result["rows"]
                ],
            )
    except (ConfigError, FileNotFoundError, ValueError, StoreError, CheckpointError) as exc:
        print(f"feasibility: {exc}", file=sys.stderr)
        return 2
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
