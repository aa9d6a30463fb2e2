"""Mirror augmentation: reflect a clip through the sagittal (x-z) plane with the robot's mirror map.

Under the reflection M = diag(1, -1, 1): positions (x, y, z) -> (x, -y, z); a rotation R -> M R M,
which for a quaternion is (w, x, y, z) -> (w, -x, y, -z); joints swap left and right and the roll
and yaw joints change sign (``G1.mirror_joints``); the heading-frame command (vx, vy, ωz) ->
(vx, -vy, -ωz); left and right contacts, soles and key bodies swap. Mirroring twice is the identity.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from runlab.robot import G1
from runlab.robot import mirror_name as robot_mirror_name

POS = np.array([1.0, -1.0, 1.0])
QUAT = np.array([1.0, -1.0, 1.0, -1.0])
COMMAND = np.array([1.0, -1.0, -1.0])


mirror_name = robot_mirror_name


def body_permutation(roles: tuple[str, ...] | list[str]) -> np.ndarray:
    """Index of each key body's mirror partner (left <-> right, others themselves)."""
    roles = list(roles)
    missing = [mirror_name(r) for r in roles if mirror_name(r) not in roles]
    if missing:
        raise ValueError(f"key bodies {missing} have no mirror partner among {roles}")
    return np.array([roles.index(mirror_name(r)) for r in roles])


def mirror_columns(
    cols: dict[str, np.ndarray], g1: G1, body_perm: np.ndarray
) -> dict[str, np.ndarray]:
    """The mirrored frame columns of one clip (same keys as ``cols``)."""
    n = cols["joint_pos"].shape[0]
    body = cols["body_pos"].reshape(n, -1, 3)
    if body.shape[1] != body_perm.size:
        raise ValueError(f"body_pos holds {body.shape[1]} bodies, the mirror map {body_perm.size}")
    out = {
        "root_pos": cols["root_pos"] * POS,
        "root_quat": cols["root_quat"] * QUAT,
        "joint_pos": g1.mirror_joints(cols["joint_pos"]),
        "joint_vel": g1.mirror_joints(cols["joint_vel"]),
        "command": cols["command"] * COMMAND,
        "contact": cols["contact"][:, ::-1],
        "sole_height": cols["sole_height"][:, ::-1],
        "body_pos": (body[:, body_perm] * POS).reshape(n, -1),
    }
    return {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in out.items()}


def joint_limit_violation_pct(joint_pos: np.ndarray, g1: G1) -> float:
    """docs/metrics.md: share of frames with any joint outside its MJCF range, in percent."""
    outside = (joint_pos < g1.lower) | (joint_pos > g1.upper)
    return float(outside.any(axis=1).mean() * 100.0) if joint_pos.size else 0.0


def mirror_row(
    row: dict[str, Any], mirrored_joints: np.ndarray, g1: G1, suffix: str
) -> dict[str, Any]:
    """The clip row of a mirrored copy: linked to its original, limits re-measured (a mirrored
    pose may leave an asymmetric joint range even when the original did not)."""
    out = dict(row)
    out.update(
        clip_id=row["clip_id"] + suffix,
        mirror=True,
        mirror_of=row["clip_id"],
        q_joint_limit_violation_pct=joint_limit_violation_pct(mirrored_joints, g1),
        frames_sha256=None,
    )
    out["segments"] = [dict(s) for s in row.get("segments") or []]
    return out
