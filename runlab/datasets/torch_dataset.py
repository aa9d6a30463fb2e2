"""A torch ``Dataset`` of fixed-length windows of motion features and commands.

Windows (for scheduled-sampling rollouts) never cross a clip boundary; the split is chosen by clip
(mirrored copies follow their original). Items are views into one contiguous float32 array, and
``batch`` gathers a whole batch with one fancy index, so a training loop pays no per-row Python.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch.utils.data import Dataset

from runlab.datasets.arrays import FrameArrays, read_arrays
from runlab.datasets.splits import check_split, splits_of
from runlab.datasets.store import ClipStore
from runlab.datasets.store_config import SplitSettings


def window_starts(
    lengths: np.ndarray, offsets: np.ndarray, window: int, stride: int
) -> tuple[np.ndarray, np.ndarray]:
    """Row index of every window start and its clip index (clips shorter than ``window``: none)."""
    counts = np.where(lengths >= window, (lengths - window) // stride + 1, 0)
    clip = np.repeat(np.arange(lengths.size), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    local = (np.arange(clip.size) - first) * stride
    return offsets[clip] + local, clip


class WindowDataset(Dataset):
    """Windows of ``window`` frames: ``motion`` = [joint_pos, joint_vel] (window, 58) and
    ``command`` = [vx, vy, ωz] (window, 3), plus the clip index and first row of each window."""

    def __init__(
        self,
        arrays: FrameArrays,
        window: int,
        *,
        stride: int = 1,
        split: str | Sequence[str] | None = None,
        split_settings: SplitSettings | None = None,
    ):
        if window < 1 or stride < 1:
            raise ValueError(f"window ({window}) and stride ({stride}) must be at least 1")
        missing = [c for c in ("joint_pos", "joint_vel", "command") if c not in arrays.columns]
        if missing:
            raise ValueError(f"the arrays lack columns {missing}; read them with read_arrays")
        self.arrays = arrays
        self.window = window
        self.stride = stride
        self.split = check_split(split)
        self.motion = np.ascontiguousarray(
            np.concatenate([arrays.columns["joint_pos"], arrays.columns["joint_vel"]], axis=1),
            dtype=np.float32,
        )
        self.command = np.ascontiguousarray(arrays.columns["command"], dtype=np.float32)
        self.clip_splits = splits_of(arrays.clips, split_settings)
        lengths = arrays.lengths().copy()
        if self.split is not None:
            lengths[~np.isin(self.clip_splits, self.split)] = 0
        self.starts, self.clips = window_starts(lengths, arrays.offsets, window, stride)
        self._offsets = np.arange(window)
        joints = arrays.names.get("joint_pos") or [
            f"q{i}" for i in range(self.motion.shape[1] // 2)
        ]
        self.motion_names = [f"joint_pos/{n}" for n in joints] + [f"joint_vel/{n}" for n in joints]
        self.command_names = ["vx", "vy", "wz"]

    @classmethod
    def from_store(
        cls,
        store: ClipStore,
        version: int | str | None,
        window: int,
        *,
        stride: int = 1,
        split: str | Sequence[str] | None = None,
        accepted_only: bool = True,
        include_mirrors: bool = True,
    ) -> WindowDataset:
        arrays = read_arrays(
            store, version, accepted_only=accepted_only, include_mirrors=include_mirrors
        )
        return cls(arrays, window, stride=stride, split=split, split_settings=store.config.split)

    def __len__(self) -> int:
        return int(self.starts.size)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"window {i} out of range for {len(self)} windows")
        s = int(self.starts[i])
        return {
            "motion": torch.from_numpy(self.motion[s : s + self.window]),
            "command": torch.from_numpy(self.command[s : s + self.window]),
            "clip": torch.tensor(int(self.clips[i])),
            "start": torch.tensor(s),
        }

    def batch(self, indices: np.ndarray | torch.Tensor | Sequence[int]) -> dict[str, torch.Tensor]:
        """Many windows at once: (B, window, 58) motion and (B, window, 3) command."""
        idx = np.asarray(indices.cpu() if isinstance(indices, torch.Tensor) else indices, np.int64)
        rows = self.starts[idx][:, None] + self._offsets
        return {
            "motion": torch.from_numpy(self.motion[rows]),
            "command": torch.from_numpy(self.command[rows]),
            "clip": torch.from_numpy(self.clips[idx]),
            "start": torch.from_numpy(self.starts[idx]),
        }

    def window_speeds(self) -> np.ndarray:
        """Mean commanded planar speed of each window (what the weighted sampler balances)."""
        return self.window_means(np.hypot(self.command[:, 0], self.command[:, 1]))

    def window_means(self, per_row: np.ndarray) -> np.ndarray:
        csum = np.concatenate([[0.0], np.cumsum(per_row, dtype=np.float64)])
        return (csum[self.starts + self.window] - csum[self.starts]) / self.window

    def clip_ids(self) -> list[str]:
        return self.arrays.clip_ids
