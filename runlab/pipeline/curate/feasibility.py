"""Curation's physics check: can the policy's PD controller hold a clip's standing start?

A clip that opens in double support is tracked from its first frame with zero residual (the
policy simulator, ``runlab/sim/feasibility.py``) until the first foot lifts (at most
``max_s``). A reference a G1 can stand on holds that far; one whose centre of mass is off the
soles, or whose feet are not flat, falls first. Open-loop stepping is never feasible (stepping
needs the residual's feedback), so the check stops at the first lift-off, and clips that open
mid-stride are not judged.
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


def standing_start(contact: np.ndarray, fps: float, max_s: float) -> int:
    """Frames of the clip's opening double-support segment (0 when it opens with a foot up),
    capped at ``max_s``."""
    both = np.logical_and.reduce(np.asarray(contact, dtype=bool), axis=1)  # (T,) all feet down
    if not both.size or not both[0]:
        return 0
    lift = int(np.argmax(~both)) if (~both).any() else len(both)
    return min(lift, round(max_s * fps) + 1)


def feasibility_reason(cols: dict[str, np.ndarray], fps: float, rule: dict[str, Any]) -> str | None:
    """A rejection reason when the clip's standing start falls under zero residual, else None."""
    from runlab.sim.feasibility import clip_references, track_references

    if not rule.get("enabled", False):
        return None
    n = standing_start(cols["contact"], fps, float(rule["max_s"]))
    if n / fps < float(rule["min_s"]):
        return None  # opens mid-stride, or lifts a foot almost at once: nothing to judge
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
        f"feasibility: fell at {res.time_to_fall[0]:.2f} s of its {(n - 1) / fps:.2f} s standing "
        "start under zero residual"
    )
