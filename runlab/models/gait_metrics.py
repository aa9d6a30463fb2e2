"""Gait measures of joint trajectories alone (no base motion): cadence, duty factor, anti-phase,
implied speed, walk-run transition.

The motion feature has no base pose, so feet are placed by forward kinematics of the joints with
the pelvis fixed at the origin (Pinocchio, the same MJCF; only the two ankle-roll frames are
updated). A foot is in stance when its lowest sole point is within ``band`` of the lowest level any
sole reaches over the surrounding stride (a rolling minimum) *and*, when the body is moving, it
sweeps backwards relative to the pelvis. The same estimator is applied to the reference clips and
reported next to their duty factor from the source's foot contacts, which calibrates it: on the
default fixtures a 6 cm band gives a mean bias of -0.015 and a mean absolute error of 0.042 over
steady windows from 0.3 to 3 m/s (4 cm: -0.14; 8 cm: +0.06).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import pinocchio as pin
from scipy.ndimage import minimum_filter1d, uniform_filter1d

from runlab.robot import G1

LEFT_HIP_PITCH, RIGHT_HIP_PITCH = 0, 6


@dataclass(frozen=True)
class FootTrack:
    sole_z: np.ndarray  # (T, 2) lowest sole point, pelvis frame
    pos: np.ndarray  # (T, 2, 3) ankle-roll frame positions, pelvis frame
    vel: np.ndarray  # (T, 2, 3)


def foot_track(joint_pos: np.ndarray, g1: G1, fps: float) -> FootTrack:
    model = g1.pin_model
    data = model.createData()
    ids = [model.getFrameId(g1.key_bodies[f"{s}_ankle"]) for s in ("left", "right")]
    soles = [g1.sole_points["left"], g1.sole_points["right"]]
    q = np.zeros(model.nq)
    q[6] = 1.0  # identity base quaternion (x y z w)
    n = joint_pos.shape[0]
    sole_z, pos = np.empty((n, 2)), np.empty((n, 2, 3))
    for t in range(n):
        q[7:] = joint_pos[t]
        pin.forwardKinematics(model, data, q)
        for s, fid in enumerate(ids):
            placement = pin.updateFramePlacement(model, data, fid)
            pos[t, s] = placement.translation
            sole_z[t, s] = (soles[s] @ placement.rotation.T)[:, 2].min() + placement.translation[2]
    # one axis: one array (numpy's stub also covers the tuple of several axes)
    vel = cast(np.ndarray, np.gradient(pos, 1.0 / fps, axis=0)) if n > 1 else np.zeros_like(pos)
    return FootTrack(sole_z, pos, vel)


def stance(track: FootTrack, fps: float, band: float, moving: bool) -> np.ndarray:
    """(T, 2) boolean stance estimate (see the module docstring)."""
    lowest = minimum_filter1d(track.sole_z.min(axis=1), size=int(fps), mode="nearest")
    low = track.sole_z <= lowest[:, None] + band
    if not moving:
        return low
    return low & (track.vel[:, :, 0] < 0.0)


def stride_period(x: np.ndarray, fps: float, lo_s: float = 0.4, hi_s: float = 2.5) -> float:
    """First autocorrelation peak (≥ 0.5) with a lag in [lo_s, hi_s]; NaN when none (no gait)."""
    x = np.asarray(x, np.float64) - np.mean(x)
    if x.size < int(2 * lo_s * fps) + 2 or np.std(x) < 1e-4:
        return float("nan")
    ac = np.correlate(x, x, "full")[x.size - 1 :]
    ac = ac / ac[0]
    lo, hi = int(lo_s * fps), min(int(hi_s * fps), x.size // 2)
    for k in range(max(lo, 1), hi):
        if ac[k] >= 0.5 and ac[k] >= ac[k - 1] and ac[k] >= ac[k + 1]:
            return k / fps
    return float("nan")


def anti_phase(left: np.ndarray, right: np.ndarray, period: float, fps: float) -> float:
    """Lag (fraction of a stride) at which the right hip pitch best matches the left."""
    if not np.isfinite(period):
        return float("nan")
    a, b = left - left.mean(), right - right.mean()
    lags = np.arange(round(period * fps))
    scores = [np.dot(a[: a.size - k], b[k:]) for k in lags]
    return float(lags[int(np.argmax(scores))] / (period * fps))


@dataclass(frozen=True)
class GaitStats:
    cadence: float  # steps per minute
    duty: float
    anti_phase: float
    implied_speed: float  # m/s: stance sweep speed of the feet relative to the pelvis
    step_length: float  # m

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


def gait_stats(
    joint_pos: np.ndarray,
    commanded_speed: float,
    g1: G1,
    fps: float,
    band: float,
    stance_model=None,
) -> GaitStats:
    """Gait of one steady segment; ``stance_model`` (models.stance) replaces the band rule."""
    period = stride_period(joint_pos[:, LEFT_HIP_PITCH], fps)
    track = foot_track(joint_pos, g1, fps)
    if stance_model is not None:
        contact = stance_model.predict(track, fps)
    else:
        contact = stance(track, fps, band, moving=commanded_speed > 0.1)
    duty = float(contact.mean())
    sweep = -track.vel[:, :, 0][contact]
    implied = float(sweep.mean()) if sweep.size else float("nan")
    cadence = 120.0 / period if np.isfinite(period) else float("nan")
    step = implied * 60.0 / cadence if np.isfinite(cadence) else float("nan")
    return GaitStats(
        cadence,
        duty,
        anti_phase(joint_pos[:, LEFT_HIP_PITCH], joint_pos[:, RIGHT_HIP_PITCH], period, fps),
        implied,
        step,
    )


def source_duty(contact: np.ndarray) -> float:
    """Duty factor of reference frames from the source's own foot contacts (the fixtures' and
    AMASS's ground truth, stored per frame)."""
    return float((contact > 0.5).mean())


def transition_speed(speeds: np.ndarray, duty: np.ndarray) -> float:
    """First speed where the duty factor falls through 0.5 (linear interpolation between the
    nearest speeds that have a value); NaN if never."""
    s, d = np.asarray(speeds, float), np.asarray(duty, float)
    ok = np.isfinite(d)  # speeds without a value (no steady data there) are stepped over
    s, d = s[ok], d[ok]
    for i in range(len(s) - 1):
        if d[i] >= 0.5 > d[i + 1]:
            return float(s[i] + (d[i] - 0.5) / (d[i] - d[i + 1]) * (s[i + 1] - s[i]))
    return float("nan")


def rolling_std(x: np.ndarray, window: int) -> np.ndarray:
    """Std over a centred window along axis 0 (same length as x)."""
    m = uniform_filter1d(x, window, axis=0, mode="nearest")
    m2 = uniform_filter1d(x * x, window, axis=0, mode="nearest")
    return np.sqrt(np.clip(m2 - m * m, 0.0, None))
