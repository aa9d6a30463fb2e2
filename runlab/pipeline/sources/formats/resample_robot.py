"""Resample a G1 motion to the clip store's rate (50 Hz by default).

Root position and joint angles are interpolated linearly, the root quaternion by slerp, using the
human-motion resampler's helpers so both paths sample the same times: 0, 1/fps, ... up to the
input duration. The duration is therefore kept exactly when it is a whole number of output frames
and otherwise shortened by less than one output frame (no extrapolation).
"""

from __future__ import annotations

import dataclasses

from runlab.pipeline.sources.resample import resample_linear, resample_quat_wxyz
from runlab.pipeline.sources.robot_motion import RobotMotion


def resample_robot_motion(motion: RobotMotion, fps: float = 50.0) -> RobotMotion:
    """``motion`` at ``fps``; the original rate and frame count are recorded in ``meta``."""
    fps = float(fps)
    if not (fps > 0 and fps < float("inf")):
        raise ValueError(f"{motion.source}: target fps must be positive and finite, got {fps}")
    meta = dict(motion.meta)
    meta.setdefault("original_fps", float(motion.fps))
    meta.setdefault("original_n_frames", motion.n_frames)
    meta["resampled_fps"] = fps
    return dataclasses.replace(
        motion,
        fps=fps,
        root_pos=resample_linear(motion.root_pos, motion.fps, fps),
        root_quat=resample_quat_wxyz(motion.root_quat, motion.fps, fps),
        joint_pos=resample_linear(motion.joint_pos, motion.fps, fps),
        meta=meta,
    )
