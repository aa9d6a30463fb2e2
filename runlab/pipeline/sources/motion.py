"""The one typed human-motion object every source reader returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from runlab.pipeline.sources.skeleton import ModelType, joint_names


@dataclass(frozen=True)
class HumanMotion:
    """A human clip in SMPL-family parameters, z-up world, metres, radians.

    ``rotations[:, 0]`` is the global root orientation (AMASS ``root_orient`` / ``poses[:, :3]``);
    the rest are local joint rotations, axis-angle, in the order of ``joint_names``.
    """

    source: Path
    model_type: ModelType
    fps: float
    trans: np.ndarray  # (N, 3) float64
    rotations: np.ndarray  # (N, J, 3) float64 axis-angle
    betas: np.ndarray  # (B,) float64
    gender: str  # "male" | "female" | "neutral"
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.trans.shape[0])

    @property
    def duration(self) -> float:
        """Time spanned by the samples, (N - 1) / fps seconds."""
        return (self.n_frames - 1) / self.fps

    @property
    def joint_names(self) -> tuple[str, ...]:
        return joint_names(self.model_type)

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps

    @property
    def clip_name(self) -> str:
        return self.source.stem
