"""The one adapter from the clip store to :class:`ClipArrays` (columnar, no per-row Python)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from scipy.ndimage import gaussian_filter1d

from runlab.models.data import Clip, ClipArrays, DataError

COLUMNS = ["clip_id", "frame", "joint_pos", "joint_vel", "command", "sole_height"]
STORE_FPS = 50.0


def _matrix(column: pa.ChunkedArray, width: int, name: str) -> np.ndarray:
    flat = pc.list_flatten(column).to_numpy(zero_copy_only=False)
    if flat.size != len(column) * width:
        raise DataError(f"store column {name} is not {width} values per frame")
    return flat.reshape(len(column), width).astype(np.float64)


def smooth_commands(command: np.ndarray, fps: float, sigma_s: float) -> np.ndarray:
    """Zero-phase Gaussian low-pass: removes within-stride ripple without lag."""
    if sigma_s <= 0:
        return command
    return gaussian_filter1d(command, sigma_s * fps, axis=0, mode="nearest")


def load_store_clips(
    root: str | Path,
    version: int | None = None,
    *,
    accepted_only: bool = True,
    command_lowpass_s: float = 0.0,
    joint_names: tuple[str, ...] | None = None,
) -> ClipArrays:
    """Clips of one store version (latest when ``version`` is None) as ClipArrays."""
    from runlab.datasets.store import ClipStore

    store = ClipStore(root)
    info = store.version_info(version)
    clips = store.clips(info.version)
    keep = pc.equal(clips["status"], "ok")
    if accepted_only:
        keep = pc.and_(keep, clips["accepted"])
    clips = clips.filter(keep)
    if clips.num_rows == 0:
        raise DataError(f"store {root} version {info.version} has no usable clips")
    names = _joint_names(clips, joint_names)
    origin = dict(zip(clips["clip_id"].to_pylist(), clips["mirror_of"].to_pylist(), strict=True))
    frames = store.frames(info.version, columns=COLUMNS)
    frames = frames.filter(pc.is_in(frames["clip_id"], value_set=clips["clip_id"]))
    frames = frames.sort_by([("clip_id", "ascending"), ("frame", "ascending")])
    ids = frames["clip_id"].to_numpy(zero_copy_only=False)
    q = _matrix(frames["joint_pos"], 29, "joint_pos")
    qd = _matrix(frames["joint_vel"], 29, "joint_vel")
    cmd = _matrix(frames["command"], 3, "command")
    sole = _matrix(frames["sole_height"], 2, "sole_height")
    bounds = np.flatnonzero(ids[1:] != ids[:-1]) + 1
    out = []
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(ids)], strict=True):
        cid = str(ids[lo])
        out.append(Clip(cid, q[lo:hi], qd[lo:hi], smooth_commands(cmd[lo:hi], STORE_FPS,
                   command_lowpass_s), sole[lo:hi], origin.get(cid) or ""))  # fmt: skip
    source = {"store": str(Path(root).resolve()), "store_version": info.version,
              "frames_version": info.frames_version}  # fmt: skip
    return ClipArrays(tuple(out), STORE_FPS, names, source)


def _joint_names(clips: pa.Table, expected: tuple[str, ...] | None) -> tuple[str, ...]:
    if expected is None:
        from runlab.robot import load_g1

        expected = load_g1().joint_names
    for names in clips["joint_names"].to_pylist():
        if names is not None and tuple(names) != tuple(expected):
            raise DataError(f"store joint order {names} differs from the G1's {expected}")
    return tuple(expected)
