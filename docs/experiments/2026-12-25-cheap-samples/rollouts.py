"""Rollout figure of the 25M-step comparison: what RuN and w/o residual do under one command.

    python docs/experiments/2026-12-25-cheap-samples/rollouts.py \
        data/runs/eval-policy/e3_long_run data/runs/eval-policy/e3_long_no_residual \
        --out docs/experiments/2026-12-25-cheap-samples/long-run/rollouts.png

Reads eval-policy's MCAP episodes (randomisation off, the first episode of each constant-speed
schedule) and plots forward speed against the command, pelvis height, both hip-pitch angles
against the prior's reference, and the size of the policy's change to the prior's targets.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from runlab.sim.mcap_log import read_episode

SPEEDS = ("0.0", "0.5", "1.0")
LEGS = slice(0, 12)


def summary(ep) -> dict[str, float]:
    """Per episode: length, mean forward speed after 1 s, mean |target - reference| on the legs."""
    after = ep.time >= 1.0
    delta = np.abs(ep.joint_target[:, LEGS] - ep.q_ref[:, LEGS]).mean(axis=1)
    return {
        "length_s": float(ep.time[-1]),
        "fell": bool(ep.fell),
        "vx_mean": float(ep.velocity[after, 0].mean()) if after.any() else float("nan"),
        "leg_change_rad": float(delta.mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("evals", nargs="+", type=Path, help="eval-policy run folders")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    episodes = {}
    for folder in args.evals:
        for variant in sorted(p.name for p in folder.iterdir() if (p / "mcap").is_dir()):
            for speed in SPEEDS:
                path = folder / variant / "mcap" / "randomization_off" / f"speed_{speed}-0.mcap"
                episodes[(variant, speed)] = read_episode(path)
    variants = sorted({v for v, _ in episodes}, key=lambda v: v != "run")
    fig, axes = plt.subplots(4, len(SPEEDS), figsize=(4.2 * len(SPEEDS), 10), sharex="col")
    colours = {"run": "tab:red", "no_residual": "tab:blue"}
    for col, speed in enumerate(SPEEDS):
        for variant in variants:
            ep = episodes[(variant, speed)]
            c = colours.get(variant, "k")
            hip = [ep.joint_names.index(f"{s}_hip_pitch_joint") for s in ("left", "right")]
            axes[0, col].plot(ep.time, ep.velocity[:, 0], c, label=variant)
            axes[1, col].plot(ep.time, ep.qpos[:, 2], c)
            for k, style in zip(hip, ("-", "--"), strict=True):
                axes[2, col].plot(ep.time, ep.qpos[:, 7 + k], c, ls=style, lw=1)
                axes[2, col].plot(ep.time, ep.q_ref[:, k], c, ls=style, lw=0.6, alpha=0.4)
            delta = np.abs(ep.joint_target[:, LEGS] - ep.q_ref[:, LEGS]).mean(axis=1)
            axes[3, col].plot(ep.time, delta, c)
        axes[0, col].axhline(float(speed), color="k", lw=0.8, ls=":")
        axes[0, col].set_title(f"command vx = {speed} m/s")
        axes[3, col].set_xlabel("time (s)")
    for row, label in enumerate(("vx (m/s)", "pelvis height (m)",
                                 "hip pitch (rad): L solid, R dashed;\nfaint: prior reference",
                                 "|target − prior| legs (rad)")):  # fmt: skip
        axes[row, 0].set_ylabel(label)
    axes[0, 0].legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    table = {f"{v} speed {s}": summary(ep) for (v, s), ep in sorted(episodes.items())}
    print(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
