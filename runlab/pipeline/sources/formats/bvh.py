"""BVH to HumanSkeletonMotion: the rig recognised, forward kinematics, then runlab's world frame.

Conventions resolved here:

- Euler channels compose in file order: ``Zrotation Yrotation Xrotation`` is Rz @ Ry @ Rx (each
  joint's own order is honoured), angles in degrees.
- Position channels *replace* the matching OFFSET component as the joint's local translation
  (LAFAN1 stores the bone offset in the position channels of every joint, and its root OFFSET is
  a position, not zero, so adding the two would double it). The rest pose uses the OFFSETs.
- Rest pose: every rotation zero, root at the origin (whatever pose that is: T, A or LAFAN1's
  bones along +x; the scale fit turns bones onto a canonical T-pose by their directions).
- World frame: the up axis the rig recognition found (BVH's usual +y: ``Y_UP_TO_Z_UP``, a +90
  degree turn about x) is turned to +z; then a turn about z makes the rest pose face +x, the
  heading being (left hip - right hip) x up. Lengths go to metres by the recognised unit. One
  rotation ``world_from_bvh`` (in meta) is applied to the whole clip: positions p -> A p, joint
  orientations R -> A R (joint frames keep their BVH axes, as AMASS orientations keep SMPL's;
  ``rest_rotations`` are in the same convention).
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats import _checks
from runlab.pipeline.sources.formats.bvh_parse import BvhFile, parse_bvh
from runlab.pipeline.sources.formats.bvh_rig import Rig, RigMapping, recognise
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


def _up_to_z(axis: str) -> np.ndarray:
    """The rotation taking the file's up axis (``+y``, ``-z``, ...) to runlab's +z."""
    from runlab.pipeline.sources.tpose import _align

    a = np.zeros(3)
    a["xyz".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    return _align(a, np.array([0.0, 0.0, 1.0]))


def _heading_alignment(path: Path, rest_pos: np.ndarray, left: int, right: int) -> np.ndarray:
    """The turn about z that makes the rest pose's heading (left-right axis x up) point along +x."""
    axis = rest_pos[left] - rest_pos[right]
    forward = np.cross(axis, [0.0, 0.0, 1.0])
    if np.hypot(forward[0], forward[1]) < 1e-6 * max(float(np.linalg.norm(axis)), 1e-12):
        raise MotionFileError(path, None, "the rest pose's hips are vertically aligned: no heading")
    yaw = np.arctan2(forward[1], forward[0])
    c, s = np.cos(-yaw), np.sin(-yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _snap_fps(frame_time: float) -> float:
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= FPS_SNAP * fps else fps


def _subject(bvh: BvhFile, rig: Rig) -> str:
    """The rig family's subject pattern on the file name; else the folder and the skeleton's
    bone lengths, so that files of one actor share a scale fit and two rigs never do."""
    pattern = rig.subject_pattern
    match = re.search(pattern, bvh.path.stem) if pattern else None
    if match and match.groups():
        return match.group(1)
    index = {j.name: i for i, j in enumerate(bvh.joints)}
    bones = sorted(
        (joint, [round(float(x) * rig.unit_to_m, 3) for x in bvh.joints[index[name]].offset])
        for name, joint in rig.names.items()
    )
    digest = hashlib.sha256(json.dumps(bones).encode()).hexdigest()[:6]
    return f"{bvh.path.parent.name}#{digest}"


def read_bvh(path: str | Path, mapping: RigMapping | None = None) -> HumanSkeletonMotion:
    """Read a BVH clip; its rig is recognised (``bvh_rig``), or named by ``mapping``."""
    bvh = parse_bvh(path)
    _checks.require_frames(bvh.path, None, len(bvh.frames))
    rig = recognise(bvh, mapping)
    parents = np.array([j.parent for j in bvh.joints])
    names = tuple(rig.names.get(n, n) for n in bvh.names)

    rest_rot_local, rest_trans = local_transforms(bvh, bvh.frames[:1] * 0.0, use_positions=False)
    rest_trans[:, parents < 0] = 0.0  # root at the origin
    rest_pos, rest_rot = forward_kinematics(parents, rest_rot_local, rest_trans)
    up = _up_to_z(rig.up_axis)
    rest_pos_up = rest_pos[0] * rig.unit_to_m @ up.T
    by_joint = {v: k for k, v in rig.names.items()}
    left = bvh.names.index(by_joint["left_hip"])
    right = bvh.names.index(by_joint["right_hip"])
    world = _heading_alignment(bvh.path, rest_pos_up, left, right) @ up

    pos, rot = forward_kinematics(parents, *local_transforms(bvh, bvh.frames))
    return HumanSkeletonMotion(
        source=bvh.path,
        source_format=FORMAT,
        subject=_subject(bvh, rig),
        fps=_checks.frame_rate(bvh.path, "Frame Time", _snap_fps(bvh.frame_time)),
        joint_names=names,
        parents=parents,
        positions=pos * rig.unit_to_m @ world.T,
        rotations=world @ rot,
        rest_positions=rest_pos[0] * rig.unit_to_m @ world.T,
        rest_rotations=world @ rest_rot[0],
        meta={
            "skeleton": rig.family,
            "rig": rig.describe(),
            "unit_to_m": rig.unit_to_m,
            "frame_time": bvh.frame_time,
            "world_from_bvh": world.tolist(),
            "bvh_joint_names": list(bvh.names),
            "rest_pose": rig.rest_pose,
        },
    )
