"""Batch kinematics of stored G1 motion with Pinocchio.

Everything downstream (quality metrics, curation, command labels) is computed here from the stored
qpos, never from the IK solver's internal state, so a clip read back from the store gives the same
numbers as the clip just retargeted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from runlab.robot import G1, qpos_to_pinocchio


@dataclass(frozen=True)
class MotionKinematics:
    """Per-frame kinematic quantities of a G1 clip sampled at ``fps``."""

    fps: float
    body_names: tuple[str, ...]  # roles from the robot config (pelvis, left_ankle, ...)
    body_pos: np.ndarray  # (T, B, 3) world positions of the key bodies
    body_rot: np.ndarray  # (T, B, 3, 3) world orientations
    sole_height: np.ndarray  # (T, 2) lowest sole point per foot (left, right)
    foot_pos: np.ndarray  # (T, 2, 3) foot body positions
    foot_vel: np.ndarray  # (T, 2, 3) foot body velocities
    sole_vel: np.ndarray  # (T, 2, 3) velocity of each foot's lowest sole point (the contact point)
    sole_points: np.ndarray  # (T, 2, P, 3) world positions of the sole points
    joint_vel: np.ndarray  # (T, 29)
    base_vel_heading: np.ndarray  # (T, 2) vx, vy of the pelvis in the heading (yaw-only) frame
    yaw_rate: np.ndarray  # (T,)
    heading: np.ndarray  # (T,) unwrapped yaw
    com: np.ndarray  # (T, 3)

    @property
    def command(self) -> np.ndarray:
        """Command labels [vx, vy, ωz] (T, 3), unsmoothed."""
        return np.column_stack([self.base_vel_heading, self.yaw_rate])

    def body(self, role: str) -> np.ndarray:
        return self.body_pos[:, self.body_names.index(role)]


def time_derivative(x: np.ndarray, fps: float) -> np.ndarray:
    """Central differences along axis 0, one-sided at the ends (docs/conventions.md)."""
    if x.shape[0] < 2:
        return np.zeros_like(x)
    return np.gradient(x, 1.0 / fps, axis=0)


def yaw_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(quat_wxyz, -1, 0)
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def compute_kinematics(qpos: np.ndarray, fps: float, g1: G1) -> MotionKinematics:
    """Forward kinematics of every frame of ``qpos`` (T, 36, MuJoCo layout)."""
    model = g1.pin_model
    data = model.createData()
    roles = tuple(g1.key_bodies)
    frame_ids = [model.getFrameId(g1.key_bodies[r]) for r in roles]
    foot_ids = [model.getFrameId(g1.key_bodies[f"{side}_ankle"]) for side in ("left", "right")]
    soles = [g1.sole_points["left"], g1.sole_points["right"]]
    q_pin = qpos_to_pinocchio(qpos)
    n = qpos.shape[0]
    body_pos = np.empty((n, len(roles), 3))
    body_rot = np.empty((n, len(roles), 3, 3))
    foot_pos = np.empty((n, 2, 3))
    sole_height = np.empty((n, 2))
    sole_world = np.empty((n, 2, len(soles[0]), 3))
    com = np.empty((n, 3))
    for t in range(n):
        pin.forwardKinematics(model, data, q_pin[t])
        pin.updateFramePlacements(model, data)
        for b, fid in enumerate(frame_ids):
            placement = data.oMf[fid]
            body_pos[t, b] = placement.translation
            body_rot[t, b] = placement.rotation
        for s, fid in enumerate(foot_ids):
            placement = data.oMf[fid]
            foot_pos[t, s] = placement.translation
            sole_world[t, s] = soles[s] @ placement.rotation.T + placement.translation
            sole_height[t, s] = sole_world[t, s, :, 2].min()
        com[t] = pin.centerOfMass(model, data, q_pin[t], False)
    heading = np.unwrap(yaw_from_quat(qpos[:, 3:7]))
    vel_world = time_derivative(qpos[:, :2], fps)
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    vx, vy = vel_world[:, 0], vel_world[:, 1]
    base_vel_heading = np.column_stack([cos_h * vx + sin_h * vy, -sin_h * vx + cos_h * vy])
    return MotionKinematics(
        fps=fps,
        body_names=roles,
        body_pos=body_pos,
        body_rot=body_rot,
        sole_height=sole_height,
        foot_pos=foot_pos,
        foot_vel=time_derivative(foot_pos, fps),
        sole_vel=_lowest_point_velocity(sole_world, fps),
        sole_points=sole_world,
        joint_vel=time_derivative(qpos[:, 7:], fps),
        base_vel_heading=base_vel_heading,
        yaw_rate=time_derivative(heading, fps),
        heading=heading,
        com=com,
    )


def _lowest_point_velocity(points: np.ndarray, fps: float) -> np.ndarray:
    """Velocity of the sole point that is lowest at each frame, as a material point of the foot.

    A rolling foot moves its body origin but not its contact point: slip is measured here.
    """
    vel = time_derivative(points, fps)  # (T, 2, P, 3)
    lowest = np.argmin(points[..., 2], axis=-1)  # (T, 2)
    return np.take_along_axis(vel, lowest[..., None, None], axis=2)[:, :, 0]
