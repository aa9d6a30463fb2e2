"""The generator's view of the data: per-clip arrays, split by clip, cut into rollout windows.

Everything in ``runlab.models`` is written against :class:`ClipArrays`, so models can be trained
and tested on synthetic gaits and on the clip store alike (one adapter: ``store_adapter``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np

NUM_JOINTS = 29
MOTION_DIM = 2 * NUM_JOINTS
COMMAND_DIM = 3


class DataError(ValueError):
    """The clips cannot be used for training or evaluation as given."""


@dataclass(frozen=True)
class Clip:
    """One clip at the store rate: joint positions and velocities, commands, sole heights."""

    clip_id: str
    joint_pos: np.ndarray  # (T, 29) rad
    joint_vel: np.ndarray  # (T, 29) rad/s
    command: np.ndarray  # (T, 3) vx, vy, ωz in the heading frame
    contact: np.ndarray | None = None  # (T, 2) source (human) foot contact 0/1, if known
    origin: str = ""  # the clip this one mirrors ("" for an original)

    def __post_init__(self) -> None:
        t = self.joint_pos.shape[0]
        for name, arr, d in (
            ("joint_pos", self.joint_pos, NUM_JOINTS),
            ("joint_vel", self.joint_vel, NUM_JOINTS),
            ("command", self.command, COMMAND_DIM),
        ):
            if arr.shape != (t, d):
                raise DataError(
                    f"clip {self.clip_id}: {name} has shape {arr.shape}, expected ({t}, {d})"
                )

    @property
    def frames(self) -> int:
        return self.joint_pos.shape[0]

    @property
    def motion(self) -> np.ndarray:
        """m = [q, q̇] (T, 58)."""
        return np.concatenate([self.joint_pos, self.joint_vel], axis=1)

    @property
    def group(self) -> str:
        """Split key: a mirrored copy stays with its original."""
        return self.origin or self.clip_id


@dataclass(frozen=True)
class ClipArrays:
    """A set of clips sharing one joint order and frame rate."""

    clips: tuple[Clip, ...]
    fps: float
    joint_names: tuple[str, ...]
    source: dict = field(default_factory=dict)  # where they came from (store, version, ...)

    def __len__(self) -> int:
        return len(self.clips)

    @property
    def frames(self) -> int:
        return sum(c.frames for c in self.clips)

    def subset(self, ids: set[str]) -> ClipArrays:
        return ClipArrays(
            tuple(c for c in self.clips if c.clip_id in ids),
            self.fps,
            self.joint_names,
            self.source,
        )

    def motion(self) -> np.ndarray:
        return np.concatenate([c.motion for c in self.clips]) if self.clips else np.zeros((0, 58))

    def commands(self) -> np.ndarray:
        return np.concatenate([c.command for c in self.clips]) if self.clips else np.zeros((0, 3))


@dataclass(frozen=True)
class Split:
    train: ClipArrays
    val: ClipArrays
    test: ClipArrays

    def counts(self) -> dict[str, dict[str, int]]:
        return {
            name: {"clips": len(part), "frames": part.frames}
            for name, part in (("train", self.train), ("val", self.val), ("test", self.test))
        }


def _rank(group: str, seed: int) -> str:
    return hashlib.sha256(f"{seed}:{group}".encode()).hexdigest()


def split_clips(data: ClipArrays, val: float = 0.1, test: float = 0.1, seed: int = 0) -> Split:
    """80/10/10 by clip group (METRICS.md): deterministic, stable when unrelated clips are added.

    Groups are ranked by a hash of (seed, group); the first ``test`` share goes to test, the next
    ``val`` share to validation. Each of val and test gets at least one group when there are three
    or more groups.
    """
    groups = sorted({c.group for c in data.clips}, key=lambda g: _rank(g, seed))
    n = len(groups)
    if n < 3:
        raise DataError(f"need at least 3 clip groups to split train/val/test, got {n}")
    n_test = max(1, round(test * n))
    n_val = max(1, round(val * n))
    if n_test + n_val >= n:
        raise DataError(f"{n} clip groups leave none for training at val={val}, test={test}")
    test_g, val_g = set(groups[:n_test]), set(groups[n_test : n_test + n_val])

    def pick(keep) -> set[str]:
        return {c.clip_id for c in data.clips if keep(c.group)}

    return Split(
        train=data.subset(pick(lambda g: g not in test_g and g not in val_g)),
        val=data.subset(pick(lambda g: g in val_g)),
        test=data.subset(pick(lambda g: g in test_g)),
    )


@dataclass(frozen=True)
class Windows:
    """All clips concatenated, plus the start index of every full window of ``length`` frames."""

    motion: np.ndarray  # (N, 58)
    command: np.ndarray  # (N, 3)
    starts: np.ndarray  # (W,) int64 indices into the concatenation
    length: int

    def gather(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rows = self.starts[idx][:, None] + np.arange(self.length)[None, :]
        return self.motion[rows], self.command[rows]

    def mean_vx(self) -> np.ndarray:
        rows = self.starts[:, None] + np.arange(self.length)[None, :]
        return self.command[rows, 0].mean(axis=1)


def make_windows(data: ClipArrays, length: int) -> Windows:
    if length < 2:
        raise DataError(f"a window needs at least 2 frames, got {length}")
    starts, offset = [], 0
    for clip in data.clips:
        if clip.frames >= length:
            starts.append(offset + np.arange(clip.frames - length + 1))
        offset += clip.frames
    if not starts:
        raise DataError(f"no clip has {length} frames (clips: {len(data)}, frames: {data.frames})")
    return Windows(
        data.motion().astype(np.float32),
        data.commands().astype(np.float32),
        np.concatenate(starts).astype(np.int64),
        length,
    )
