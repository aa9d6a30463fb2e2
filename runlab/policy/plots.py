"""The eval-policy figures: commanded vs actual speed on the ramp, reward curves of training,
and the velocity error per commanded-speed bin."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def _save(fig, axes, path: Path, grid_axis: str = "both") -> Path:
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis=grid_axis)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _setting_label(setting: str) -> str:
    return setting.replace("_", " ").replace("randomization", "randomisation")


def speed_tracking(ramps: Mapping[str, Mapping[str, Mapping[str, np.ndarray]]], path: Path) -> Path:
    """``ramps[variant][setting]`` holds command, velocity and valid of the ramp episode."""
    settings = sorted({s for r in ramps.values() for s in r})
    fig, axes = plt.subplots(1, len(settings), figsize=(6 * len(settings), 4), squeeze=False)
    for ax, setting in zip(axes[0], settings, strict=True):
        drawn_cmd = False
        for variant, r in ramps.items():
            if setting not in r:
                continue
            d = r[setting]
            t = np.arange(len(d["command"])) / 50.0
            if not drawn_cmd and "planned" in d:
                tp = np.arange(len(d["planned"])) / 50.0
                ax.plot(tp, d["planned"][:, 0], "k--", label="commanded vx")
                drawn_cmd = True
            v = np.where(d["valid"], d["velocity"][:, 0], np.nan)
            ax.plot(t, v, label=f"{variant}")
        ax.set(
            title=f"0 → 2.5 → 0 m/s ramp, {_setting_label(setting)}",
            xlabel="time (s)",
            ylabel="forward speed (m/s)",
        )
    return _save(fig, axes[0], path)


def reward_curves(histories: dict[str, Path], path: Path) -> Path:
    """Training efficiency (docs/metrics.md): mean return of the episodes that ended in each
    iteration against environment steps and wall-clock, and their mean length (time to fall or
    time-out)."""
    fig, (a, b, c) = plt.subplots(1, 3, figsize=(15, 4))
    for variant, hpath in histories.items():
        history = json.loads(Path(hpath).read_text())["history"]
        rows = [r for r in history if r.get("mean_episode_return") is not None]
        steps = [r["env_steps"] for r in rows]
        ret = [r["mean_episode_return"] for r in rows]
        a.plot(steps, ret, label=variant)
        b.plot([r["wall_s"] for r in rows], ret, label=variant)
        c.plot(steps, [r["mean_episode_length_s"] for r in rows], label=variant)
    a.set(xlabel="environment steps", ylabel="mean episode return", title="training efficiency")
    b.set(xlabel="wall-clock (s)", ylabel="mean episode return", title="against wall-clock")
    c.set(xlabel="environment steps", ylabel="mean episode length (s)", title="time to fall")
    return _save(fig, (a, b, c), path)


def velocity_error_bins(results: dict[str, Any], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    variants = list(results)
    width = 0.8 / max(1, len(variants))
    for k, variant in enumerate(variants):
        bins = results[variant]["settings"]["randomization_off"]["E_vel_per_speed_bin"]
        x = np.arange(len(bins)) + k * width
        ax.bar(
            x,
            [b["E_vel"] if b["E_vel"] is not None else np.nan for b in bins],
            width,
            label=variant,
        )
    labels = [f"{b['vx_lo']:.2g}–{b['vx_hi']:.2g}" for b in bins]
    ax.set_xticks(np.arange(len(labels)) + 0.4 - width / 2, labels)
    ax.set(
        xlabel="commanded vx bin (m/s)",
        ylabel="E_vel (m/s)",
        title="velocity error per speed bin (randomisation off)",
    )
    return _save(fig, (ax,), path, grid_axis="y")
