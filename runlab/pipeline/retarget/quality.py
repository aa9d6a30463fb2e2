"""Retargeting quality metrics, as the project defines them (each function's docstring says how).

All of them are computed from the stored qpos through the robot's own kinematics (Pinocchio for
bodies and soles, MuJoCo for the self-contact check), never from the solver's state.
"""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np

from runlab.pipeline.retarget.kinematics import MotionKinematics
from runlab.pipeline.retarget.zmp import zmp_metrics
from runlab.robot import G1, resolve_model_path

CONTACT_SOLE_HEIGHT = 0.025  # m: a foot counts as in contact below this (and in the source)
SKATE_FAST = 0.3  # m/s
PENETRATION_DEPTH = -0.01  # m
# Self-contact is judged on the full model's collision meshes (MuJoCo collides their convex
# hulls), which follow the robot's shell; the simulator's capsules are fatter and put a hand
# swinging past the hip 5-6 cm deep where the meshes meet at 1-3 cm. Deeper than this is one body
# through another: half the thinnest link that collides (the wrist, 54 mm), so the centre of one
# is inside the other's hull. Shallower contact is a brush the policy simulator, with robot-robot
# contacts off, never feels.
SELF_CONTACT_ENTRY = "g1"
SELF_COLLISION_DEEP = 0.025  # m
FEET_AND_PELVIS = ("pelvis", "left_ankle_roll_link", "right_ankle_roll_link")
# Per-part errors reported next to the feet and pelvis (elbows and wrists are store columns): the
# arms are where real mocap differs most from the fixtures' locomotion.
BODY_PARTS = {
    "torso": ("torso_link",),
    "shoulders": ("left_shoulder_roll_link", "right_shoulder_roll_link"),
    "elbows": ("left_elbow_link", "right_elbow_link"),
    "wrists": ("left_wrist_yaw_link", "right_wrist_yaw_link"),
    "knees": ("left_knee_link", "right_knee_link"),
}
AT_LIMIT_RAD = 0.02  # a joint this close to a limit is "on" it


@cache
def _collision_model(entry: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(resolve_model_path(entry)))


def self_collision_depths(qpos: np.ndarray, entry: str = SELF_CONTACT_ENTRY) -> np.ndarray:
    """Per frame: the deepest penetration (m, 0 when none) between two robot bodies that are not
    parent and child, on the collision shapes of Menagerie entry ``entry`` (the meshes)."""
    model = _collision_model(entry)
    data = mujoco.MjData(model)
    depth = np.zeros(qpos.shape[0])
    parent = model.body_parentid
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for c in data.contact[: data.ncon]:
            b1, b2 = model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]
            if 0 in (b1, b2) or parent[b1] == b2 or parent[b2] == b1:
                continue
            depth[t] = max(depth[t], -c.dist)
    return depth


def self_collision_frames(qpos: np.ndarray, entry: str = SELF_CONTACT_ENTRY) -> np.ndarray:
    """Per frame: any penetrating contact between two robot bodies that are not parent and child."""
    return self_collision_depths(qpos, entry) > 0


def _robot_body_positions(kin: MotionKinematics, g1: G1, bodies: tuple[str, ...]) -> np.ndarray:
    role_of = {name: role for role, name in g1.key_bodies.items()}
    missing = [b for b in bodies if b not in role_of]
    if missing:
        raise KeyError(f"mapped bodies {missing} are not key bodies in assets/robot/g1.toml")
    return np.stack([kin.body(role_of[b]) for b in bodies], axis=1)


def keypoint_errors(
    kin: MotionKinematics, g1: G1, bodies: tuple[str, ...], targets: np.ndarray
) -> dict[str, float]:
    dist = np.linalg.norm(_robot_body_positions(kin, g1, bodies) - targets, axis=-1) * 1000
    fp = [i for i, b in enumerate(bodies) if b in FEET_AND_PELVIS]
    out = {
        "keypoint_error_mm": float(dist.mean()),
        "keypoint_error_p95_mm": float(np.percentile(dist, 95)),
        "keypoint_error_feet_pelvis_mm": float(dist[:, fp].mean()),
        "keypoint_error_feet_pelvis_p95_mm": float(np.percentile(dist[:, fp], 95)),
    }
    for part, names in BODY_PARTS.items():
        cols = [i for i, b in enumerate(bodies) if b in names]
        if cols:
            out[f"keypoint_error_{part}_mm"] = float(dist[:, cols].mean())
    return out


def contact_slip_speed(kin: MotionKinematics, contact: np.ndarray) -> np.ndarray:
    """Horizontal speed of each foot's contact point over intervals spent wholly in contact.

    The contact point is the sole point lowest at the interval's start, followed as a material
    point of the foot, so a foot rolling heel to toe is not skating; an interval only counts when
    the foot is in contact at both ends, so the approach to touchdown is not counted as slip.
    """
    pts = kin.sole_points  # (T, 2, P, 3)
    lowest = np.argmin(pts[:-1, ..., 2], axis=-1)  # (T-1, 2)
    idx = lowest[..., None, None]
    step = (
        np.take_along_axis(pts[1:], idx, 2)[:, :, 0] - np.take_along_axis(pts[:-1], idx, 2)[:, :, 0]
    )
    speed = np.linalg.norm(step[..., :2], axis=-1) * kin.fps
    both = contact[1:] & contact[:-1]
    return speed[both]


def ankle_slip_speed(kin: MotionKinematics, contact: np.ndarray) -> np.ndarray:
    """Horizontal speed of the ankle (foot body origin) over intervals wholly in contact.

    The second definition of skate, next to ``contact_slip_speed``: a pivot on a pinned sole
    moves the ankle but not the contact point, a sole sliding flat moves both, so reporting the two
    tells a turn from a slide and never hides one.
    """
    step = np.diff(kin.foot_pos[..., :2], axis=0)  # (T-1, 2, 2)
    speed = np.linalg.norm(step, axis=-1) * kin.fps
    return speed[contact[1:] & contact[:-1]]


def foot_metrics(kin: MotionKinematics, human_contact: np.ndarray) -> dict[str, float]:
    contact = (kin.sole_height < CONTACT_SOLE_HEIGHT) & human_contact
    in_contact = contact_slip_speed(kin, contact)
    ankle = ankle_slip_speed(kin, contact)
    lowest = kin.sole_height.min(axis=1)
    src = human_contact.any(axis=1)
    lowest_in_contact = np.where(human_contact, kin.sole_height, np.inf).min(axis=1)[src]
    return {
        "foot_skate_cm_s": float(in_contact.mean() * 100) if in_contact.size else 0.0,
        "foot_skate_fast_pct": float((in_contact > SKATE_FAST).mean() * 100)
        if in_contact.size
        else 0.0,
        "ankle_skate_cm_s": float(ankle.mean() * 100) if ankle.size else 0.0,
        "contact_frames": int(contact.sum()),
        "penetration_pct": float((lowest < PENETRATION_DEPTH).mean() * 100),
        "penetration_deepest_mm": float(max(0.0, -lowest.min()) * 1000),
        "floating_p95_mm": float(np.percentile(lowest_in_contact, 95) * 1000)
        if lowest_in_contact.size
        else 0.0,
    }


def joint_metrics(qpos: np.ndarray, fps: float, g1: G1) -> dict[str, float]:
    q = qpos[:, 7:]
    outside = (q < g1.lower - 1e-6) | (q > g1.upper + 1e-6)
    jump = np.abs(np.diff(q, axis=0)).max() if q.shape[0] > 1 else 0.0
    if q.shape[0] >= 4:
        jerk = np.diff(q, n=3, axis=0) * fps**3
        jerk_mean = float(np.abs(jerk).mean())
    else:
        jerk_mean = 0.0
    speed = np.abs(np.gradient(q, 1.0 / fps, axis=0)) if q.shape[0] > 1 else np.zeros_like(q)
    at_limit = (q < g1.lower + AT_LIMIT_RAD) | (q > g1.upper - AT_LIMIT_RAD)
    shoulders = [i for i, n in enumerate(g1.joint_names) if "shoulder" in n]
    return {
        "joint_limit_violation_pct": float(outside.any(axis=1).mean() * 100),
        "joint_jump_rad": float(jump),
        "jerk_rad_s3": jerk_mean,
        # speed against the G1's velocity limits, time spent on a shoulder limit
        "joint_speed_max_rad_s": float(speed.max()),
        "joint_speed_over_limit_pct": float((speed > g1.velocity_limit).any(axis=1).mean() * 100),
        "shoulder_at_limit_pct": float(at_limit[:, shoulders].any(axis=1).mean() * 100),
    }


def quality_metrics(
    qpos: np.ndarray,
    kin: MotionKinematics,
    g1: G1,
    human_contact: np.ndarray,
    bodies: tuple[str, ...] | None = None,
    targets: np.ndarray | None = None,
) -> dict[str, float]:
    """Every per-clip retargeting metric; keypoint errors only when targets are known."""
    metrics: dict[str, float] = {"frames": int(qpos.shape[0])}
    if bodies is not None and targets is not None:
        metrics |= keypoint_errors(kin, g1, bodies, targets)
    metrics |= foot_metrics(kin, human_contact)
    metrics |= joint_metrics(qpos, kin.fps, g1)
    depth = self_collision_depths(qpos)
    metrics["self_collision_pct"] = float((depth > 0).mean() * 100)
    metrics["self_collision_deep_pct"] = float((depth > SELF_COLLISION_DEEP).mean() * 100)
    metrics["self_collision_depth_mm"] = float(depth.max() * 1000) if depth.size else 0.0
    metrics |= zmp_metrics(kin.com, kin.sole_points, kin.fps)
    return metrics
