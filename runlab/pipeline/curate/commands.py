"""Command labels [vx, vy, ωz] in the heading frame: raw from the root, then zero-phase smoothed.

The raw labels are recomputed from the stored root trajectory (the same central differences as
``kinematics.compute_kinematics``) so curation is idempotent: curating an already curated clip
starts from the same raw labels instead of smoothing twice.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.signal import butter, sosfiltfilt

from runlab.pipeline.retarget.kinematics import time_derivative, yaw_from_quat


def raw_command(root_pos: np.ndarray, root_quat: np.ndarray, fps: float) -> np.ndarray:
    """(T, 3) planar velocity of the root in its heading frame, and its yaw rate."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    heading = np.unwrap(yaw_from_quat(np.asarray(root_quat, dtype=np.float64)))
    vel = time_derivative(root_pos[:, :2], fps)
    c, s = np.cos(heading), np.sin(heading)
    vx = c * vel[:, 0] + s * vel[:, 1]
    vy = -s * vel[:, 0] + c * vel[:, 1]
    return np.column_stack([vx, vy, time_derivative(heading, fps)])


def describe(settings: dict[str, Any]) -> str:
    return (
        f"butterworth order {settings['order']} cutoff {settings['cutoff_hz']} Hz, "
        f"forward-backward (zero phase), odd padding {settings['pad_s']} s"
    )


def smooth_command(
    command: np.ndarray, fps: float, settings: dict[str, Any]
) -> tuple[np.ndarray, str]:
    """Zero-phase low-pass of the labels and a description of what was done."""
    command = np.asarray(command, dtype=np.float64)
    n = command.shape[0]
    sos = butter(int(settings["order"]), float(settings["cutoff_hz"]), fs=fps, output="sos")
    pad = min(round(float(settings["pad_s"]) * fps), n - 1)
    if n < 2 * int(settings["order"]) + 2 or pad < 1:
        return command.copy(), "raw (clip too short to filter)"
    return sosfiltfilt(sos, command, axis=0, padtype="odd", padlen=pad), describe(settings)
