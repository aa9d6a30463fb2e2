"""BVH (LAFAN1, CMU) to HumanSkeletonMotion: forward kinematics, then runlab's world frame.

Conventions resolved here:

- Euler channels compose in file order: ``Zrotation Yrotation Xrotation`` is Rz @ Ry @ Rx (each
  joint's own order is honoured), angles in degrees.
- Position channels *replace* the matching OFFSET component as the joint's local translation
  (LAFAN1 stores the bone offset in the position channels of every joint, and its root OFFSET is
  a position, not zero, so adding the two would double it). The rest pose uses the OFFSETs.
- Rest pose: every rotation zero (unless the skeleton's config gives a ``rest_pose``), root at
  the origin.
- World frame: BVH is y up. ``Y_UP_TO_Z_UP`` (a +90 degree turn about x) takes +y to +z; then a turn
  about z makes the rest pose face +x, the heading being (left hip - right hip) x up. Lengths go
  to metres by the skeleton's ``unit_to_m``. One rotation ``world_from_bvh`` (in meta) is applied
  to the whole clip: positions p -> A p, joint orientations R -> A R (joint frames keep their BVH
  axes, as AMASS orientations keep SMPL's; ``rest_rotations`` are in the same convention).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats import _checks
from runlab.pipeline.sources.formats.bvh_parse import BvhFile, parse_bvh
from runlab.pipeline.sources.formats.bvh_skeletons import (
    CONFIG,
    REQUIRED_TARGETS,
    BvhSkeleton,
    detect_skeleton,
    skeletons,
)
from runlab.pipeline.sources.human_skeleton import HumanSkeletonMotion

FORMAT = "bvh"
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
FPS_SNAP = 1e-4  # Frame Time is printed to ~6 digits: 0.033333 s is 30 fps, not 30.0003
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def axis_rotations(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``degrees`` (N,) about the x, y or z axis."""
    a = np.deg2rad(np.asarray(degrees, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    i = _AXIS[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out = np.zeros((len(a), 3, 3))
    out[:, i, i] = 1.0
    out[:, j, j], out[:, j, k], out[:, k, j], out[:, k, k] = c, -s, s, c
    return out


def local_transforms(
    bvh: BvhFile, frames: np.ndarray, use_positions: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local rotations (N, J, 3, 3) and translations (N, J, 3) from channel values."""
    n, nj = len(frames), len(bvh.joints)
    rot = np.broadcast_to(np.eye(3), (n, nj, 3, 3)).copy()
    trans = np.empty((n, nj, 3))
    for j, joint in enumerate(bvh.joints):
        trans[:, j] = joint.offset
        for c, channel in enumerate(joint.channels):
            values = frames[:, joint.first_column + c]
            if channel.endswith("position"):
                if use_positions:
                    trans[:, j, _AXIS[channel[0]]] = values
            else:
                rot[:, j] = rot[:, j] @ axis_rotations(channel[0], values)
    return rot, trans


def forward_kinematics(
    parents: np.ndarray, local_rot: np.ndarray, local_trans: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World positions (N, J, 3) and orientations (N, J, 3, 3); parents precede children."""
    pos = np.empty_like(local_trans)
    rot = np.empty_like(local_rot)
    for j, p in enumerate(parents):
        if p < 0:
            pos[:, j], rot[:, j] = local_trans[:, j], local_rot[:, j]
        else:
            pos[:, j] = pos[:, p] + np.einsum("nab,nb->na", rot[:, p], local_trans[:, j])
            rot[:, j] = rot[:, p] @ local_rot[:, j]
    return pos, rot


def _rest_frame(bvh: BvhFile, skeleton: BvhSkeleton) -> np.ndarray:
    """A channel row that puts the skeleton in its rest pose (zero unless configured)."""
    row = np.zeros((1, bvh.frames.shape[1]))
    by_name = {j.name: j for j in bvh.joints}
    for name, angles in skeleton.rest_pose.items():
        joint = by_name.get(name)
        rotations = (
            [c for c, ch in enumerate(joint.channels) if ch.endswith("rotation")] if joint else []
        )
        if joint is None or len(rotations) != 3:
            raise MotionFileError(
                bvh.path, None, f"{CONFIG} [{skeleton.name}.rest_pose] names {name!r}, which the "
                "file lacks or which has no three rotation channels",
            )  # fmt: skip
        for c, angle in zip(rotations, angles, strict=True):
            row[0, joint.first_column + c] = angle
    return row


def _heading_alignment(path: Path, rest_pos: np.ndarray, left: int, right: int) -> np.ndarray:
    """The turn about z that makes the rest pose's heading (left-right axis x up) point along +x."""
    axis = rest_pos[left] - rest_pos[right]
    forward = np.cross(axis, [0.0, 0.0, 1.0])
    if np.hypot(forward[0], forward[1]) < 1e-6 * max(float(np.linalg.norm(axis)), 1e-12):
        raise MotionFileError(path, None, "the rest pose's hips are vertically aligned: no heading")
    yaw = np.arctan2(forward[1], forward[0])
    c, s = np.cos(-yaw), np.sin(-yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _skeleton_for(bvh: BvhFile, name: str | None) -> BvhSkeleton:
    known = skeletons()
    if name is not None:
        if name not in known:
            raise ValueError(f"unknown BVH skeleton {name!r}; {CONFIG} defines {sorted(known)}")
        skel = known[name]
    else:
        found = detect_skeleton(bvh.names)
        if found is None:
            raise MotionFileError(
                bvh.path, None, f"unknown BVH skeleton: none of {sorted(known)} in {CONFIG} "
                f"matches its joints ({', '.join(bvh.names[:8])}, ...); add it there or pass "
                "skeleton=",
            )  # fmt: skip
        skel = found
    # Mapped joints beyond these may be absent (a variant without hands still reads); whatever
    # needs them then fails on HumanSkeletonMotion.index, which names the file and the joint.
    missing = [s for s in map(skel.source_joint, REQUIRED_TARGETS) if s not in bvh.names]
    if missing:
        raise MotionFileError(
            bvh.path, None, f"skeleton {skel.name!r}: the file lacks {missing}, which it needs"
        )
    return skel


def _snap_fps(frame_time: float) -> float:
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= FPS_SNAP * fps else fps


def _joint_names(bvh: BvhFile, skeleton: BvhSkeleton) -> tuple[str, ...]:
    names = tuple(skeleton.names.get(n, n) for n in bvh.names)
    if len(set(names)) != len(names):
        clash = sorted({n for n in names if names.count(n) > 1})
        raise MotionFileError(
            bvh.path, None, f"joint names clash after mapping to SMPL names: {clash}"
        )
    return names


def read_bvh(path: str | Path, skeleton: str | None = None) -> HumanSkeletonMotion:
    """Read a BVH clip; ``skeleton`` names an entry of the config, else it is detected."""
    bvh = parse_bvh(path)
    _checks.require_frames(bvh.path, None, len(bvh.frames))
    skel = _skeleton_for(bvh, skeleton)
    parents = np.array([j.parent for j in bvh.joints])
    names = _joint_names(bvh, skel)

    rest_rot_local, rest_trans = local_transforms(bvh, _rest_frame(bvh, skel), use_positions=False)
    rest_trans[:, parents < 0] = 0.0  # root at the origin
    rest_pos, rest_rot = forward_kinematics(parents, rest_rot_local, rest_trans)
    rest_pos_up = rest_pos[0] * skel.unit_to_m @ Y_UP_TO_Z_UP.T
    left = bvh.names.index(skel.source_joint("left_hip"))
    right = bvh.names.index(skel.source_joint("right_hip"))
    world = _heading_alignment(bvh.path, rest_pos_up, left, right) @ Y_UP_TO_Z_UP

    pos, rot = forward_kinematics(parents, *local_transforms(bvh, bvh.frames))
    return HumanSkeletonMotion(
        source=bvh.path,
        source_format=FORMAT,
        subject=skel.subject(bvh.path),
        fps=_checks.frame_rate(bvh.path, "Frame Time", _snap_fps(bvh.frame_time)),
        joint_names=names,
        parents=parents,
        positions=pos * skel.unit_to_m @ world.T,
        rotations=world @ rot,
        rest_positions=rest_pos[0] * skel.unit_to_m @ world.T,
        rest_rotations=world @ rest_rot[0],
        meta={
            "skeleton": skel.name,
            "unit_to_m": skel.unit_to_m,
            "frame_time": bvh.frame_time,
            "world_from_bvh": world.tolist(),
            "bvh_joint_names": list(bvh.names),
            "rest_pose": "configured" if skel.rest_pose else "zero",
        },
    )
