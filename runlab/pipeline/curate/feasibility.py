"""Curation's physics check: can the policy's PD controller hold a clip's standing start?

A clip that opens standing still (both feet down, the pelvis neither moving nor turning, the
joints nearly at rest) is tracked from its first frame with zero residual (the policy simulator,
``runlab/sim/feasibility.py``) for as long as it stays so (at most ``max_s``). A pose a G1 can
stand in holds that far; one whose centre of mass is off the soles, or whose feet are not flat,
falls first. Open-loop motion is never feasible (a weight shift, a pivot or a step needs the
residual's feedback), so the check ends where the clip starts to move, and clips that open
moving are not judged.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np


@lru_cache(maxsize=1)
def _simulator():
    from runlab.sim.config import load_sim_config
    from runlab.sim.model import build_sim_model

    cfg = load_sim_config(["randomization.enabled=false"])
    return cfg, build_sim_model(cfg)


def sim_settings_hash() -> str:
    """What the verdict depends on besides the clip: the simulator's configuration."""
    return _simulator()[0].hash()


def still_frames(command: np.ndarray, joint_vel: np.ndarray, rule: dict[str, Any]) -> np.ndarray:
    """(T,) True where the clip stands still: planar speed, yaw rate (the smoothed command
    labels) and RMS joint speed all under the rule's ``still_max_*`` limits."""
    speed = np.hypot(command[:, 0], command[:, 1])
    joints = np.sqrt(np.mean(np.asarray(joint_vel, dtype=np.float64) ** 2, axis=1))
    return (
        (speed < float(rule["still_max_speed"]))
        & (np.abs(command[:, 2]) < float(rule["still_max_yaw_rate"]))
        & (joints < float(rule["still_max_joint_speed"]))
    )


def standing_start(
    contact: np.ndarray, fps: float, max_s: float, still: np.ndarray | None = None
) -> int:
    """Frames of the clip's opening segment with both feet down (and ``still``, when given): 0
    when it opens with a foot up or moving, capped at ``max_s``."""
    both = np.logical_and.reduce(np.asarray(contact, dtype=bool), axis=1)  # (T,) all feet down
    if still is not None:
        both = both & np.asarray(still, dtype=bool)
    if not both.size or not both[0]:
        return 0
    lift = int(np.argmax(~both)) if (~both).any() else len(both)
    return min(lift, round(max_s * fps) + 1)


def feasibility_reason(
    cols: dict[str, np.ndarray], command: np.ndarray, fps: float, rule: dict[str, Any]
) -> str | None:
    """A rejection reason when the clip's still standing start falls under zero residual, else
    None. ``command`` is the clip's smoothed [vx, vy, ωz] labels."""
    from runlab.sim.feasibility import clip_references, track_references

    if not rule.get("enabled", False):
        return None
    still = still_frames(command, cols["joint_vel"], rule)
    n = standing_start(cols["contact"], fps, float(rule["max_s"]), still)
    if n / fps < float(rule["min_s"]):
        return None  # opens moving, or lifts a foot almost at once: nothing to judge
    cfg, sim = _simulator()
    refs, _, xy, base = clip_references(
        [cols["joint_pos"][:n]],
        [cols["joint_vel"][:n]],
        [cols["root_pos"][:n]],
        [cols["root_quat"][:n]],
        fps,
    )
    res = track_references(cfg, refs, xy, base, sim=sim, nthread=1)
    if not res.fell[0]:
        return None
    return (
        f"feasibility: fell at {res.time_to_fall[0]:.2f} s of its {(n - 1) / fps:.2f} s still "
        "standing start under zero residual"
    )
