"""The docs/metrics.md policy metrics over recorded episodes (pure numpy, masked by ``valid``).

E_qpos / E_qvel: per-joint mean absolute error to the prior's reference under the same command
(rad, rad/s). E_vel: mean norm of the planar velocity error ‖v_xy − c_xy‖ (m/s) after the first
``skip_s`` of each episode, overall and per commanded-speed bin. Survival: share of episodes
without a fall.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from runlab.policy.rollout import Episodes


def _masked_mean(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean of ``values`` (N, T, ...) over the steps where ``mask`` (N, T) holds."""
    m = np.broadcast_to(mask.reshape(mask.shape + (1,) * (values.ndim - 2)), values.shape)
    count = m.sum()
    return float((values * m).sum() / count) if count else float("nan")


def tracking_errors(ep: Episodes) -> dict[str, float]:
    a = ep.arrays
    q, qd = a["qpos"][..., 7:], a["qvel"][..., 6:]
    return {
        "E_qpos": _masked_mean(np.abs(q - a["q_ref"]), ep.valid),
        "E_qvel": _masked_mean(np.abs(qd - a["qd_ref"]), ep.valid),
    }


def velocity_errors(ep: Episodes, skip_s: float, bins: list[float]) -> dict[str, Any]:
    a = ep.arrays
    err = np.linalg.norm(a["velocity"][..., :2] - a["command"][..., :2], axis=-1)
    mask = ep.valid.copy()
    mask[:, : round(skip_s * ep.fps)] = False
    vx = a["command"][..., 0]
    per_bin = []
    for lo, hi in itertools.pairwise(bins):
        inside = mask & (vx >= lo) & ((vx < hi) | (hi == bins[-1]) & (vx <= hi))
        per_bin.append(
            {
                "vx_lo": lo,
                "vx_hi": hi,
                "E_vel": _masked_mean(err, inside) if inside.any() else None,
                "steps": int(inside.sum()),
            }
        )
    return {"E_vel": _masked_mean(err, mask), "per_speed_bin": per_bin}


def survival(ep: Episodes) -> dict[str, float | int]:
    return {
        "episodes": len(ep.fell),
        "falls": int(ep.fell.sum()),
        "survival": float(1.0 - ep.fell.mean()) if len(ep.fell) else float("nan"),
        "mean_length_s": float(ep.lengths.mean() / ep.fps),
    }


def rollout_frames(ep: Episodes, drop_s: float) -> np.ndarray:
    """Robot motion frames m = [q, q̇] (n, 58) from valid steps, each episode's start dropped."""
    drop = round(drop_s * ep.fps)
    q, qd = ep.arrays["qpos"][..., 7:], ep.arrays["qvel"][..., 6:]
    keep = ep.valid.copy()
    keep[:, :drop] = False
    return np.concatenate([q, qd], -1)[keep]
