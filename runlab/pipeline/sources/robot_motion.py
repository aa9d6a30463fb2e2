"""G1 motion as runlab holds it in memory: base pose plus joint angles, with the joint names."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RobotMotion:
    """A G1 clip. ``root_quat`` is w x y z; ``joint_pos`` columns follow ``joint_names``."""

    source: Path
    source_format: str  # "amass-smplh", "amass-smplx", "bvh", "lafan1-csv", "mjlab-npz", "gmr-pkl"
    fps: float
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4) w x y z, unit, sign-continuous
    joint_pos: np.ndarray  # (T, 29)
    joint_names: tuple[str, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.joint_pos.shape[0])

    @property
    def duration(self) -> float:
        return (self.n_frames - 1) / self.fps

    @property
    def qpos(self) -> np.ndarray:
        """MuJoCo qpos (T, 36)."""
        return np.concatenate([self.root_pos, self.root_quat, self.joint_pos], axis=1)

    def reordered(self, joint_names: tuple[str, ...]) -> RobotMotion:
        """The same motion with columns in another joint order (names must match as a set)."""
        if set(joint_names) != set(self.joint_names) or len(joint_names) != len(self.joint_names):
            missing = sorted(set(joint_names) - set(self.joint_names))
            extra = sorted(set(self.joint_names) - set(joint_names))
            raise ValueError(
                f"{self.source}: joint names differ (missing {missing}, extra {extra})"
            )
        idx = [self.joint_names.index(n) for n in joint_names]
        return RobotMotion(
            self.source, self.source_format, self.fps, self.root_pos, self.root_quat,
            self.joint_pos[:, idx], tuple(joint_names), dict(self.meta),
        )  # fmt: skip

    def shifted_up(self, dz: float) -> RobotMotion:
        """The same motion with the base ``dz`` metres higher (a floor-offset repair)."""
        root = self.root_pos.copy()
        root[:, 2] += dz
        return dataclasses.replace(self, root_pos=root)
