"""Gait speed: how fast a command makes the legs move, turning included.

Shared by the training sampler (which balances it) and the stability metric (which judges a
rollout's leg motion against the data's at the same gait speed), so both mean the same thing.
"""

from __future__ import annotations

import numpy as np

TURN_RADIUS = 0.5  # m: a yaw rate moves the feet about like this much forward speed per rad/s


def gait_speed(command: np.ndarray) -> np.ndarray:
    """|(vx, vy, TURN_RADIUS * ωz)| over the last axis: turning in place is compared with
    turning, standing with standing."""
    c = np.asarray(command, np.float64)
    return np.sqrt(c[..., 0] ** 2 + c[..., 1] ** 2 + (TURN_RADIUS * c[..., 2]) ** 2)
