"""The eval-cmg figures: cadence and duty factor against commanded speed, and a joint strip of a
0 → 2.5 → 0 m/s ramp."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

STRIP_JOINTS = (
    ("left_hip_pitch_joint", 0),
    ("right_hip_pitch_joint", 6),
    ("left_knee_joint", 3),
    ("right_knee_joint", 9),
)
COLORS = {"cmg": "tab:blue", "baseline": "tab:orange", "reference": "black"}


def _vs_speed(
    results: dict[str, Any], key: str, ylabel: str, path: Path, hline: float | None = None
) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    for kind, g in results["generators"].items():
        rows = np.array([m["gait"][key] for m in g["per_seed"]], float)
        vx = np.asarray(g["per_seed"][0]["gait"]["vx"])
        with warnings.catch_warnings():  # speeds where no seed has a value stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            mean, std = np.nanmean(rows, 0), np.nanstd(rows, 0)
        ax.errorbar(
            vx,
            mean,
            yerr=std,
            marker="o",
            capsize=3,
            color=COLORS.get(kind),
            label=f"{kind} ({len(rows)} seeds)",
        )
    ref = results["reference_gait"]
    ax.plot(ref["vx"], ref[key], "s--", color=COLORS["reference"], label="data (same estimator)")
    if key == "duty" and np.isfinite(ref["source_duty"]).any():
        ax.plot(ref["vx"], ref["source_duty"], "x:", color="gray", label="data (source contacts)")
    if hline is not None:
        ax.axhline(hline, color="gray", lw=0.8)
    ax.set_xlabel("commanded vx (m/s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def ramp_strip(ramps: dict[str, dict[str, np.ndarray]], path: Path) -> Path:
    fig, axes = plt.subplots(len(STRIP_JOINTS) + 1, 1, figsize=(9, 8), sharex=True)
    first = next(iter(ramps.values()))
    axes[0].plot(first["t"], first["vx"], color="black")
    axes[0].set_ylabel("vx cmd")
    for ax, (name, j) in zip(axes[1:], STRIP_JOINTS, strict=True):
        for kind, r in ramps.items():
            ax.plot(r["t"], r["q"][:, j], lw=0.8, color=COLORS.get(kind), label=kind)
        ax.set_ylabel(name.replace("_joint", ""), fontsize=8)
    axes[1].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle("0 → 2.5 → 0 m/s ramp from standing (seed 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(
    results: dict[str, Any], ramps: dict[str, dict[str, np.ndarray]], folder: Path
) -> dict[str, str]:
    folder.mkdir(parents=True, exist_ok=True)
    return {
        "cadence_vs_speed": str(
            _vs_speed(results, "cadence", "cadence (steps/min)", folder / "cadence_vs_speed.png")
        ),
        "duty_vs_speed": str(
            _vs_speed(results, "duty", "duty factor", folder / "duty_vs_speed.png", hline=0.5)
        ),
        "ramp_strip": str(ramp_strip(ramps, folder / "ramp_joint_strip.png")),
    }
