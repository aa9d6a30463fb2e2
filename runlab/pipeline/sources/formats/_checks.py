"""Validation shared by the format readers: frame counts, finite values, unit quaternions, G1 order.

Every failure is a MotionFileError naming the file and where in it (key, row or frame) the problem
sits, so a bad file in a folder of thousands can be found and fixed without a debugger.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import NUM_JOINTS, load_g1

MIN_FRAMES = 2  # velocities (central differences) and durations need two samples
# Frame rates a motion file may declare (open below, closed above): below 10 fps gait phases are
# not sampled, above 1000 fps the value is almost surely seconds per frame or a unit mix-up.
FPS_RANGE = (10.0, 1000.0)
QUAT_NORM_TOL = 1e-3  # |norm - 1| up to this is rounding (float32, 6-digit text) and is normalised

Locate = Callable[[int], str]


def frame_label(i: int) -> str:
    return f"frame {i}"


def require_frames(path: Path, key: str | None, n: int) -> None:
    if n == 0:
        raise MotionFileError(path, key, "has no frames")
    if n < MIN_FRAMES:
        raise MotionFileError(path, key, f"has {n} frame; a motion needs at least {MIN_FRAMES}")


def require_finite(path: Path, key: str | None, values: np.ndarray, where: Locate) -> None:
    """Error on the first NaN or infinity, naming its frame and (0-based) index within it."""
    bad = ~np.isfinite(values)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        inner = f", index {list(index[1:])}" if len(index) > 1 else ""
        raise MotionFileError(
            path, key, f"{where(index[0])}{inner}: value {values[index]} is not finite"
        )


def unit_quaternions(path: Path, key: str | None, quat: np.ndarray, where: Locate) -> np.ndarray:
    """(T, 4) quaternions normalised (within QUAT_NORM_TOL of unit) and made sign-continuous.

    q and -q are one rotation; flipping so consecutive frames have a positive dot product keeps
    interpolation and finite differences on the short path. The first frame keeps its sign.
    """
    quat = np.asarray(quat, dtype=np.float64)
    norm = np.linalg.norm(quat, axis=-1)
    off = np.abs(norm - 1.0) > QUAT_NORM_TOL
    if off.any():
        i = int(np.argmax(off))
        raise MotionFileError(
            path, key, f"{where(i)}: quaternion {quat[i].tolist()} has norm {norm[i]:.6g}, "
            f"not 1 (tolerance {QUAT_NORM_TOL})",
        )  # fmt: skip
    return sign_continuous(quat / norm[:, None])


def sign_continuous(quat: np.ndarray) -> np.ndarray:
    """Flip quaternions along axis 0 so each has a non-negative dot product with its predecessor."""
    flips = np.ones(quat.shape[:-1])
    flips[1:] = np.where(np.sum(quat[1:] * quat[:-1], axis=-1) < 0, -1.0, 1.0)
    return quat * np.cumprod(flips, axis=0)[..., None]


def xyzw_to_wxyz(quat: np.ndarray) -> np.ndarray:
    return np.asarray(quat)[..., [3, 0, 1, 2]]


def wxyz_to_xyzw(quat: np.ndarray) -> np.ndarray:
    return np.asarray(quat)[..., [1, 2, 3, 0]]


def frame_rate(path: Path, key: str | None, value: Any) -> float:
    """A frame rate stored as a number, a 0-d array or a 1-element array, within FPS_RANGE.

    Every importer (AMASS, BVH, CSV, npz, pkl) checks its rate here, so one file cannot be
    refused in one format and stored as a one-frame clip in another."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise MotionFileError(path, key, f"frame rate {value!r} is not a number") from exc
    if array.size != 1 or array.dtype.kind not in "iuf":
        raise MotionFileError(path, key, f"frame rate must be one number, got {value!r}")
    fps = float(array.reshape(()))
    if not (np.isfinite(fps) and fps > 0):
        raise MotionFileError(path, key, f"frame rate must be positive and finite, got {fps}")
    low, high = FPS_RANGE
    if not low < fps <= high:
        raise MotionFileError(
            path, key, f"implausible frame rate {fps:g} fps (expected within ({low:g}, {high:g}])"
        )
    return fps


def require_resampled_frames(
    path: Path, n_in: int, fps_in: float, n_out: int, fps_out: float
) -> None:
    """After resampling to the store's rate a motion must still have MIN_FRAMES frames."""
    if n_out < MIN_FRAMES:
        seconds = (n_in - 1) / fps_in
        raise MotionFileError(
            path, None, f"lasts {seconds:.4g} s ({n_in} frames at {fps_in:g} fps): fewer than "
            f"{MIN_FRAMES} frames at the store's {fps_out:g} Hz",
        )  # fmt: skip


def g1_joint_names() -> tuple[str, ...]:
    return load_g1().joint_names


def in_g1_order(motion: RobotMotion, target: Path) -> RobotMotion:
    """The motion with columns in MJCF order, which the positional formats (CSV, npz) require."""
    names = g1_joint_names()
    if tuple(motion.joint_names) == names:
        return motion
    try:
        return motion.reordered(names)
    except ValueError as exc:
        raise ValueError(f"cannot write {target}: the motion is not a G1 motion ({exc})") from exc


def check_writable(motion: RobotMotion, target: Path) -> None:
    """Shapes a writer relies on; a malformed in-memory motion is a programming error."""
    t = motion.n_frames
    expected = {"root_pos": (t, 3), "root_quat": (t, 4), "joint_pos": (t, NUM_JOINTS)}
    for name, shape in expected.items():
        actual = np.shape(getattr(motion, name))
        if actual != shape:
            raise ValueError(f"cannot write {target}: {name} has shape {actual}, expected {shape}")
    if not (np.isfinite(motion.fps) and motion.fps > 0):
        raise ValueError(f"cannot write {target}: fps must be positive, got {motion.fps}")
