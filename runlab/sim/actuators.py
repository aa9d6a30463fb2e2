"""Per-joint PD gains, effort limits and action scales from the armature table.

kp = armature·ω², kd = 2·ζ·armature·ω: each joint behaves like a damped second order system of a
chosen natural frequency, whatever its reflected inertia (the mjlab/BeyondMimic convention). A
group row may set its own ``natural_frequency_hz``. The action scale is a separate setting: it is
``action_scale_factor·effort/kp`` evaluated at ``action_scale_hz`` (the table's armature at that
frequency), so stiffening the gains does not shrink how far one action unit moves a joint target.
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
    default_hz = float(actuation["natural_frequency_hz"])
    zeta = float(actuation["damping_ratio"])
    n = len(names)
    armature = np.full(n, np.nan)
    effort = np.full(n, np.nan)
    hz = np.full(n, default_hz)
    group = [""] * n
    for row in actuation["groups"]:
        for i in match_joints(names, row["joints"]):
            if group[i]:
                raise ConfigError(f"joint {names[i]} is in groups {group[i]!r} and {row['name']!r}")
            armature[i], effort[i], group[i] = row["armature"], row["effort"], row["name"]
            hz[i] = float(row.get("natural_frequency_hz", default_hz))
    missing = [names[i] for i in range(n) if not group[i]]
    if missing:
        raise ConfigError(f"joints without an actuator group: {missing}")
    if (hz <= 0).any():
        raise ConfigError("actuation natural_frequency_hz must be positive")
    omega = 2.0 * math.pi * hz
    kp = armature * omega**2
    kd = 2.0 * zeta * armature * omega
    scale_hz = float(actuation.get("action_scale_hz", default_hz))
    kp_scale_ref = armature * (2.0 * math.pi * scale_hz) ** 2
    scale = float(actuation["action_scale_factor"]) * effort / kp_scale_ref
    return JointActuation(names, tuple(group), armature, kp, kd, effort, scale)
