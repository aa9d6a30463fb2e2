"""Velocities from sampled poses by central differences (one-sided at the two ends).

Linear velocities difference positions; angular velocities difference rotations on SO(3): the
world-frame rotation from frame t-1 to t+1, as axis-angle, over 2 dt. Differencing quaternion
components instead would be wrong by the quaternion's non-linearity.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def linear_velocity(values: np.ndarray, fps: float) -> np.ndarray:
    """d/dt of (T, ...) samples along axis 0 (positions, joint angles); needs T >= 2."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape[0] < 2:
        raise ValueError(f"velocities need at least 2 frames, got {values.shape[0]}")
    return np.gradient(values, 1.0 / fps, axis=0)


def angular_velocity_world(quat_wxyz: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T, ..., 3) of (T, ..., 4) w x y z orientations."""
    quat = np.asarray(quat_wxyz, dtype=np.float64)
    t = quat.shape[0]
    if t < 2:
        raise ValueError(f"angular velocities need at least 2 frames, got {t}")
    inner = quat.shape[1:-1]
    rot = Rotation.from_quat(quat.reshape(-1, 4), scalar_first=True)
    flat = int(np.prod(inner, dtype=np.int64))

    def frames(a: int, b: int) -> Rotation:
        return rot[a * flat : b * flat]

    # omega_world: q_next = exp(omega * h) q_prev, so the world-frame step is q_next q_prev^-1.
    out = np.empty((t, flat, 3))
    if t > 2:
        out[1:-1] = ((frames(2, t) * frames(0, t - 2).inv()).as_rotvec() * fps / 2.0).reshape(
            t - 2, flat, 3
        )
    out[0] = (frames(1, 2) * frames(0, 1).inv()).as_rotvec() * fps
    out[-1] = (frames(t - 1, t) * frames(t - 2, t - 1).inv()).as_rotvec() * fps
    return out.reshape(t, *inner, 3)
