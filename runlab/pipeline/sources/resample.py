"""Resample motion to the clip store's rate: linear for positions and angles, slerp for rotations.

Output samples sit at 0, 1/fps, ... up to the input duration (floor), so a clip never gains time
it was not recorded over. Slerp is computed for all frames and joints at once (the same formula
as scipy's ``Slerp``: ``r0 * exp(w * log(r0^-1 r1))``), and the axis-angle it returns is chosen,
among the equivalent representations, closest to the input's so that values never flip at pi.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation

from runlab.pipeline.sources.motion import HumanMotion

_SNAP = 1e-9  # fractional sample positions this close to an integer are that sample exactly
_TINY_ANGLE = 1e-12


def _check_fps(name: str, fps: float) -> float:
    fps = float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"{name} must be a positive finite frame rate, got {fps}")
    return fps


def _n_out(n_in: int, fps_in: float, fps_out: float) -> int:
    if n_in < 1:
        raise ValueError(f"cannot resample {n_in} samples: need at least one")
    return int(np.floor((n_in - 1) * fps_out / fps_in + _SNAP)) + 1


def resample_times(n_in: int, fps_in: float, fps_out: float) -> np.ndarray:
    """Output times 0, 1/fps_out, ... that fit within the input's (n_in - 1) / fps_in seconds."""
    fps_in, fps_out = _check_fps("fps_in", fps_in), _check_fps("fps_out", fps_out)
    return np.arange(_n_out(n_in, fps_in, fps_out)) / fps_out


def sample_positions(n_in: int, fps_in: float, fps_out: float) -> tuple[np.ndarray, np.ndarray]:
    """Left input index ``i0`` and weight ``w`` in [0, 1) of every output sample.

    Output k lies at input position k * fps_in / fps_out, so for rational rate ratios the
    coincident samples are hit exactly (w == 0) rather than up to rounding.
    """
    fps_in, fps_out = _check_fps("fps_in", fps_in), _check_fps("fps_out", fps_out)
    u = np.arange(_n_out(n_in, fps_in, fps_out)) * fps_in / fps_out
    nearest = np.rint(u)
    u = np.where(np.abs(u - nearest) < _SNAP, nearest, u)
    i0 = np.minimum(np.floor(u).astype(np.int64), max(n_in - 2, 0))
    return i0, np.clip(u - i0, 0.0, 1.0)


def _as_frames(values: np.ndarray, name: str, trailing: int | None = None) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim < 1 or values.shape[0] < 1:
        raise ValueError(f"{name} must have a leading frame axis with >= 1 frame: {values.shape}")
    if trailing is not None and (values.ndim < 2 or values.shape[-1] != trailing):
        raise ValueError(f"{name} must have shape (N, ..., {trailing}), got {values.shape}")
    return values


def resample_linear(values: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Linearly resample (N, ...) samples along axis 0 (positions, robot joint angles)."""
    values = _as_frames(values, "values")
    i0, w = sample_positions(values.shape[0], fps_in, fps_out)
    if values.shape[0] == 1:
        return values[i0].copy()
    w = w.reshape(-1, *([1] * (values.ndim - 1)))
    left, right = values[i0], values[i0 + 1]
    mixed = np.where(w == 1.0, right, left + w * (right - left))
    return np.where(w == 0.0, left, mixed)  # coincident samples are copied, not recomputed


def closest_rotvec(rotvec: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The axis-angle of each rotation in ``rotvec`` nearest to ``reference`` (same shape).

    A rotation by angle t about axis a is also (t + 2 pi k) a for every integer k; pick k.
    """
    rotvec = np.asarray(rotvec, dtype=np.float64)
    reference = np.broadcast_to(np.asarray(reference, dtype=np.float64), rotvec.shape)
    angle = np.linalg.norm(rotvec, axis=-1, keepdims=True)
    ref_norm = np.linalg.norm(reference, axis=-1, keepdims=True)
    # The identity is every vector of length 2 pi k: take the reference's direction for its axis.
    axis = np.where(
        angle > _TINY_ANGLE,
        rotvec / np.maximum(angle, _TINY_ANGLE),
        reference / np.maximum(ref_norm, _TINY_ANGLE),
    )
    along = np.sum(axis * reference, axis=-1, keepdims=True)
    k = np.rint((along - angle) / (2 * np.pi))
    return (angle + 2 * np.pi * k) * axis


def continuous_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Re-express an (N, ..., 3) axis-angle sequence without jumps along axis 0.

    The first frame is kept. Axes are sign-aligned frame to frame, then the signed angle about
    them is unwrapped (period 2 pi): no per-frame loop, and each frame's value is the nearest
    representation to the previous one whenever consecutive axes agree.
    """
    rotvec = _as_frames(rotvec, "rotvec", trailing=3)
    angle = np.linalg.norm(rotvec, axis=-1)
    valid = angle > _TINY_ANGLE
    axis = np.where(valid[..., None], rotvec / np.maximum(angle, _TINY_ANGLE)[..., None], 0.0)
    # Carry the last defined axis through (near-)identity frames; default x before any.
    frame = np.arange(len(rotvec)).reshape(-1, *[1] * (rotvec.ndim - 2))
    idx = np.maximum.accumulate(np.where(valid, frame, 0), axis=0)
    axis = np.take_along_axis(axis, idx[..., None], axis=0)
    axis[~np.take_along_axis(valid, idx, axis=0)] = (1.0, 0.0, 0.0)
    flips = np.ones_like(angle)
    flips[1:] = np.where(np.sum(axis[1:] * axis[:-1], axis=-1) < 0, -1.0, 1.0)
    sign = np.cumprod(flips, axis=0)
    signed = np.unwrap(sign * angle, axis=0, period=2 * np.pi)
    return signed[..., None] * sign[..., None] * axis


def resample_rotvec(rotvec: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Slerp an (N, ..., 3) axis-angle sequence along axis 0; output is continuous, like input."""
    rotvec = continuous_rotvec(rotvec)
    i0, w = sample_positions(rotvec.shape[0], fps_in, fps_out)
    if rotvec.shape[0] == 1:
        return rotvec[i0].copy()
    inner = rotvec.shape[1:-1]
    left = Rotation.from_rotvec(rotvec[i0].reshape(-1, 3))
    right = Rotation.from_rotvec(rotvec[i0 + 1].reshape(-1, 3))
    step = (left.inv() * right).as_rotvec()
    weight = np.repeat(w, int(np.prod(inner, dtype=np.int64)))[:, None]
    out = (left * Rotation.from_rotvec(weight * step)).as_rotvec()
    out = out.reshape(len(i0), *inner, 3)
    out = closest_rotvec(out, rotvec[i0])
    # Exact at coincident samples: the (continuous) input value itself, not a round trip.
    shape = (-1, *[1] * (rotvec.ndim - 1))
    out = np.where((w == 1.0).reshape(shape), rotvec[i0 + 1], out)
    return np.where((w == 0.0).reshape(shape), rotvec[i0], out)


def resample_quat_wxyz(quat: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Slerp an (N, ..., 4) w-x-y-z quaternion sequence; output hemispheres are continuous."""
    quat = _as_frames(quat, "quat", trailing=4)
    norm = np.linalg.norm(quat, axis=-1)
    if not (np.isfinite(norm).all() and (norm > 0).all()):
        raise ValueError("quaternions must be finite and non-zero")
    flat = quat.reshape(-1, 4)
    rotvec = Rotation.from_quat(flat, scalar_first=True).as_rotvec().reshape(*quat.shape[:-1], 3)
    out = resample_rotvec(rotvec, fps_in, fps_out)
    q = Rotation.from_rotvec(out.reshape(-1, 3)).as_quat(scalar_first=True)
    q = q.reshape(*out.shape[:-1], 4)
    # Rotation canonicalises w >= 0; undo that so consecutive quaternions stay on one hemisphere.
    flips = np.ones(q.shape[:-1])
    flips[0] = np.where(np.sum(q[0] * quat[0], axis=-1) < 0, -1.0, 1.0)  # start as the input
    flips[1:] = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0)
    return q * np.cumprod(flips, axis=0)[..., None]


def resample(motion: HumanMotion, fps: float = 50.0) -> HumanMotion:
    """The motion at ``fps``: trans linear, every joint's rotation slerped; original fps in meta."""
    fps = _check_fps("fps", fps)
    trans = resample_linear(motion.trans, motion.fps, fps)
    rotations = resample_rotvec(motion.rotations, motion.fps, fps)
    meta = dict(motion.meta)
    meta.setdefault("original_fps", float(motion.fps))
    meta.setdefault("original_n_frames", motion.n_frames)
    meta["resampled_fps"] = fps
    return dataclasses.replace(motion, fps=fps, trans=trans, rotations=rotations, meta=meta)
