"""Per-frame floor repair of imported G1 motion: frames whose soles dip under the floor are lifted.

Real retargeted G1 clips put a sole 1-4 cm under the floor in part of their frames (a heel or
toe edge rolling through it) while the clip as a whole stands on it, so the whole-clip offset
cannot remove the dips. The base is raised in those frames by the depth of the lowest sole
point, smoothly (the upper envelope of the per-frame depth: a running maximum, then a running
mean of the same width, never less than the dip) and with no joint changed. Raising the foot
with its own leg instead keeps the other foot down but, with the leg nearly straight at heel
strike, bends the knee by up to 0.6 rad for a 4 cm dip and can push the legs into each other;
the base lift leaves the pose as recorded and floats the other foot by at most the dip (numbers
in docs/experiments/2026-12-25-real-g1-clips.md). Dips deeper than ``max_lift_m`` are not small
and are left for the quality limits to judge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, uniform_filter1d


@dataclass(frozen=True)
class FloorLift:
    """The per-frame base lift (T,) in metres; zero where nothing was lifted."""

    lift: np.ndarray

    @property
    def frames(self) -> int:
        return int((self.lift > 0).sum())

    def applied(self, root_pos: np.ndarray) -> np.ndarray:
        """``root_pos`` (T, 3) with the lift added to its height."""
        out = np.array(root_pos, dtype=np.float64, copy=True)
        out[:, 2] += self.lift
        return out

    def as_repairs(self) -> dict[str, float]:
        """The entries for the clip's ``repairs`` column (empty when nothing was lifted)."""
        if not self.frames:
            return {}
        top = round(float(self.lift.max()), 4)
        return {"floor_lift_frames": self.frames, "floor_lift_max_m": top}


def lift_profile(lowest: np.ndarray, fps: float, tolerance_m: float, max_lift_m: float,
                 smooth_s: float) -> np.ndarray:  # fmt: skip
    """(T,) lift from the lowest sole point per frame: zero where it is within ``tolerance_m``
    of the floor or more than ``max_lift_m`` under it, else the smooth envelope of its depth
    over ``smooth_s`` either side."""
    depth = np.maximum(-np.asarray(lowest, dtype=np.float64), 0.0)
    dip = np.where((depth > tolerance_m) & (depth <= max_lift_m), depth, 0.0)
    width = 2 * max(round(smooth_s * fps), 0) + 1
    envelope = maximum_filter1d(dip, size=width, mode="nearest")
    lift = uniform_filter1d(envelope, size=width, mode="nearest")
    return np.where(lift > 1e-4, lift, 0.0)


def floor_lift(sole_height: np.ndarray, fps: float, cfg: dict) -> FloorLift:
    """The per-frame floor repair of ``[import_repair]`` (``floor_lift`` and its settings) for
    the soles' heights (T, 2) after the whole-clip offset."""
    lowest = np.asarray(sole_height).min(axis=1)
    if not cfg.get("floor_lift", False):
        return FloorLift(np.zeros_like(lowest, dtype=np.float64))
    limits = (float(cfg["tolerance_m"]), float(cfg["max_lift_m"]), float(cfg["lift_smooth_s"]))
    return FloorLift(lift_profile(lowest, fps, *limits))
