"""Per-joint PD gains, effort limits and action scales from the armature table.

kp = armature·ω², kd = 2·ζ·armature·ω: each joint behaves like a critically over-damped second
order system of the same natural frequency, whatever its reflected inertia (mjlab/BeyondMimic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from runlab.config import ConfigError
from runlab.robot import match_joints


@dataclass(frozen=True)
class JointActuation:
    """Arrays in joint (MJCF) order."""

    names: tuple[str, ...]
    group: tuple[str, ...]
    armature: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    effort: np.ndarray
    action_scale: np.ndarray


def joint_actuation(names: tuple[str, ...], actuation: dict[str, Any]) -> JointActuation:
    omega = 2.0 * math.pi * float(actuation["natural_frequency_hz"])
    zeta = float(actuation["damping_ratio"])
    n = len(names)
    armature = np.full(n, np.nan)
    effort = np.full(n, np.nan)
    group = [""] * n
    for row in actuation["groups"]:
        for i in match_joints(names, row["joints"]):
            if group[i]:
                raise ConfigError(f"joint {names[i]} is in groups {group[i]!r} and {row['name']!r}")
            armature[i], effort[i], group[i] = row["armature"], row["effort"], row["name"]
    missing = [names[i] for i in range(n) if not group[i]]
    if missing:
        raise ConfigError(f"joints without an actuator group: {missing}")
    kp = armature * omega**2
    kd = 2.0 * zeta * armature * omega
    scale = float(actuation["action_scale_factor"]) * effort / kp
    return JointActuation(names, tuple(group), armature, kp, kd, effort, scale)
