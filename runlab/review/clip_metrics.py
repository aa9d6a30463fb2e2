"""Per-frame quality signals of a stored clip, so a bad clip shows *where* it is bad.

The store keeps per-clip aggregates (docs/metrics.md); these are the per-frame quantities behind
them, computed from the stored motion through the robot's own kinematics.
"""

from __future__ import annotations

import numpy as np

from runlab.review.clip_data import StoredClip
from runlab.review.human import HumanOverlay
from runlab.robot import G1

FEET_AND_PELVIS = ("pelvis", "left_ankle_roll_link", "right_ankle_roll_link")


def keypoint_error_mm(
    body_pos: np.ndarray, body_names: tuple[str, ...], overlay: HumanOverlay
) -> np.ndarray:
    """(T, 2): mean distance of the mapped robot bodies to their IK targets, all and
    feet + pelvis, in millimetres. ``body_pos`` is (T, B, 3) in ``body_names`` order."""
    idx = [body_names.index(b) for b in overlay.robot_bodies]
    dist = np.linalg.norm(body_pos[:, idx] - overlay.targets, axis=-1) * 1000.0
    fp = [k for k, b in enumerate(overlay.robot_bodies) if b in FEET_AND_PELVIS]
    feet = dist[:, fp].mean(axis=1) if fp else np.full(dist.shape[0], np.nan)
    return np.column_stack([dist.mean(axis=1), feet])


def joint_limit_violations(joint_pos: np.ndarray, g1: G1) -> np.ndarray:
    """(T,) number of joints outside their MJCF range."""
    return ((joint_pos < g1.lower - 1e-6) | (joint_pos > g1.upper + 1e-6)).sum(axis=1)


def joint_step_rad(joint_pos: np.ndarray) -> np.ndarray:
    """(T,) largest joint change from the previous frame (0 at the first frame)."""
    step = np.abs(np.diff(joint_pos, axis=0)).max(axis=1) if len(joint_pos) > 1 else []
    return np.concatenate([[0.0], step])


def self_collision(clip: StoredClip) -> np.ndarray:
    """(T,) 1 where two non-adjacent robot bodies touch (the metric's own collision pass)."""
    from runlab.pipeline.retarget.quality import self_collision_frames

    return self_collision_frames(clip.qpos).astype(np.float64)
