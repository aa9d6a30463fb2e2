"""Human motion as world-space joint frames: what every human source becomes before IK.

AMASS clips reach this form through body-model forward kinematics, BVH files through their own
hierarchy. The retargeter only ever sees this type, so a new human source needs one converter.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class HumanSkeletonMotion:
    """World z-up metres. Joint names use SMPL's vocabulary (``pelvis``, ``left_knee``, ...) for the
    joints the body map refers to; other joints keep their source names.

    ``rest_positions`` / ``rest_rotations`` describe the subject in its rest pose (T-pose for SMPL,
    the zero pose of a BVH), pelvis at the origin, facing +x, z up: the pose the scale fit matches
    against the robot's T-pose.
    """

    source: Path
    source_format: str
    subject: str
    fps: float
    joint_names: tuple[str, ...]
    parents: np.ndarray  # (J,) int, -1 for the root
    positions: np.ndarray  # (N, J, 3) world joint positions
    rotations: np.ndarray  # (N, J, 3, 3) world joint orientations
    rest_positions: np.ndarray  # (J, 3)
    rest_rotations: np.ndarray  # (J, 3, 3)
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        return (self.n_frames - 1) / self.fps

    def index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"{self.source}: skeleton has no joint {name!r}") from None


def resample_skeleton(motion: HumanSkeletonMotion, fps: float) -> HumanSkeletonMotion:
    """Linear positions and slerped orientations at a new rate (same duration, floor)."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    from runlab.pipeline.sources.resample import resample_linear, resample_rotvec

    if abs(motion.fps - fps) < 1e-9:
        return motion
    n, j = motion.rotations.shape[:2]
    rotvec = Rotation.from_matrix(motion.rotations.reshape(-1, 3, 3)).as_rotvec().reshape(n, j, 3)
    rot = resample_rotvec(rotvec, motion.fps, fps)
    m = rot.shape[0]
    matrices = Rotation.from_rotvec(rot.reshape(-1, 3)).as_matrix().reshape(m, j, 3, 3)
    return replace(
        motion,
        fps=float(fps),
        positions=resample_linear(motion.positions, motion.fps, fps),
        rotations=matrices,
        meta={**motion.meta, "original_fps": motion.fps},
    )
