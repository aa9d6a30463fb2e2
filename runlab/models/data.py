"""The generator's view of the data: per-clip arrays, split by unit, cut into rollout windows.

Everything in ``runlab.models`` is written against :class:`ClipArrays`, so models can be trained
and tested on synthetic gaits and on the clip store alike (one adapter: ``store_adapter``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from runlab.control import COMMAND_AXES
from runlab.datasets.splits import SPLITS, SplitMember, assign_splits
from runlab.datasets.store_config import SplitSettings, load_store_config, split_settings_of
from runlab.joints import MOTION_DIM, NUM_JOINTS

COMMAND_DIM = len(COMMAND_AXES)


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
    subject: str = ""  # who moved ("" unknown): the split's unit when it splits by subject
    content: str = ""  # content hash of the source recording ("" unknown): the clip's split key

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
        return (
            np.concatenate([c.motion for c in self.clips])
            if self.clips
            else np.zeros((0, MOTION_DIM))
        )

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


def split_settings(
    val: float = 0.1, test: float = 0.1, seed: int = 0, unit: str = "auto", where: str = "[data]"
) -> SplitSettings:
    """The CMG's split: the store's (``assets/store.toml [split]``: its salt, so the defaults
    give the store's own membership) with these fractions and unit; ``seed`` 0 keeps the store's
    salt, any other draws another split of the same kind."""
    salt = load_store_config().split.salt
    return split_settings_of(
        1.0 - val - test, val, test, salt if seed == 0 else f"{salt}/seed{seed}", unit, where
    )


def split_clips(
    data: ClipArrays,
    val: float = 0.1,
    test: float = 0.1,
    seed: int = 0,
    unit: str = "auto",
    *,
    settings: SplitSettings | None = None,
    where: str = "[data]",
) -> Split:
    """80 / 10 / 10 by unit (docs/conventions.md "Splits"), through the store's own rule
    (``runlab.datasets.splits.assign_splits``): by subject or by clip content, a mirrored copy
    with its original, stable when other clips are added, every split non-empty; too few units is
    a ``ConfigError``. ``settings`` (else ``split_settings(val, test, seed, unit)``) decides."""
    s = settings or split_settings(val, test, seed, unit, where)
    members = [
        SplitMember(c.clip_id, c.content, c.subject or None, c.origin or None) for c in data.clips
    ]
    assigned = assign_splits(members, s, where)
    ids: dict[str, set[str]] = {name: set() for name in SPLITS}
    for clip, name in zip(data.clips, assigned.splits, strict=True):
        ids[name].add(clip.clip_id)
    source = {**data.source, "split": assigned.as_dict()}
    part = {
        name: ClipArrays(
            tuple(c for c in data.clips if c.clip_id in ids[name]),
            data.fps,
            data.joint_names,
            source,
        )
        for name in SPLITS
    }
    return Split(part["train"], part["val"], part["test"])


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
