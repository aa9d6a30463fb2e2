"""Zero-phase low-pass smoothing: forward-backward filtering removes jitter without lag."""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt


def lowpass(x: np.ndarray, fps: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Butterworth low-pass applied forwards and backwards along axis 0 (zero phase)."""
    if cutoff_hz <= 0 or cutoff_hz >= fps / 2:
        return x.copy()
    sos = butter(order, cutoff_hz, fs=fps, output="sos")
    # Mirror (even) padding over half a second: an odd extension would carry a fast end-of-clip
    # motion straight through the filter; the mirror lets the filter settle it like the interior.
    padlen = min(int(fps // 2), x.shape[0] - 1)
    if padlen < 1:
        return x.copy()
    return sosfiltfilt(sos, x, axis=0, padtype="even", padlen=padlen)


def smooth_qpos(
    qpos: np.ndarray, fps: float, cutoff_hz: float, order: int, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """Smooth base position, base orientation and joint angles; joints stay within limits."""
    out = qpos.copy()
    out[:, :3] = lowpass(qpos[:, :3], fps, cutoff_hz, order)
    out[:, 7:] = np.clip(lowpass(qpos[:, 7:], fps, cutoff_hz, order), lower, upper)
    # Sign-continuous quaternion components are smooth for smooth motion; filter and renormalise.
    quat = lowpass(continuous_quat(qpos[:, 3:7]), fps, cutoff_hz, order)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    out[:, 3:7] = quat
    return out


def continuous_quat(quat: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions (..., 4) lie in the same hemisphere."""
    out = np.array(quat, dtype=np.float64, copy=True)
    dots = np.sum(out[1:] * out[:-1], axis=-1)
    flips = np.cumsum(dots < 0, axis=0) % 2
    out[1:][flips == 1] *= -1
    return out
