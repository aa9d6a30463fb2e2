"""Project-made BVH files of an AMASS fixture in the naming families of real rigs.

``write_rig_bvh`` writes the SMPL-H body joints of an AMASS clip as a BVH file with a rig's joint
names (and namespace), its extra joints (CMU's zero-length LHipJoint), its missing joints
(MocapBank has no toe: the ankle's End Site is the toe), a length unit, an up axis and a rest
pose (T, or A: arms 45 degrees down, the motion's rotations compensating so the same motion is
stored). Reading the file back must give the AMASS joints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from runlab.pipeline.sources import skeleton
from runlab.pipeline.sources.amass import read_amass
from runlab.pipeline.sources.formats.bvh import Y_UP_TO_Z_UP

# SMPL's rest faces +z in its y-up frame; the BVH file is written in that frame (y up), then
# optionally turned so that another axis is up.
WORLD_FROM_BVH = Rotation.from_euler("z", 90, degrees=True).as_matrix() @ Y_UP_TO_Z_UP
_SIDES = {"left": "Left", "right": "Right"}


@dataclass(frozen=True)
class RigStyle:
    name: str
    names: dict[str, str]  # SMPL joint -> BVH name (left side; "Left" becomes "Right")
    prefix: str = ""
    unit_to_m: float = 0.01
    extra_above: dict[str, str] = field(default_factory=dict)  # SMPL joint -> zero-length parent
    toe_as_end_site: bool = False
    a_pose: bool = False
    z_up: bool = False

    def bvh_name(self, smpl: str) -> str:
        side = next((s for s in _SIDES if smpl.startswith(s + "_")), None)
        key = smpl if side is None else "left_" + smpl[len(side) + 1 :]
        name = self.names[key]
        if side == "right":
            name = name.replace("Left", "Right").replace("LHip", "RHip")
        return self.prefix + name


_TRUNK = {"pelvis": "Hips", "neck": "Neck", "head": "Head"}
MIXAMO = RigStyle(
    "mixamo",
    {**_TRUNK, "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2",
     "left_hip": "LeftUpLeg", "left_knee": "LeftLeg", "left_ankle": "LeftFoot",
     "left_foot": "LeftToeBase", "left_collar": "LeftShoulder", "left_shoulder": "LeftArm",
     "left_elbow": "LeftForeArm", "left_wrist": "LeftHand"},
    prefix="mixamorig:",
)  # fmt: skip
BIOVISION = RigStyle(
    "biovision",
    {**_TRUNK, "spine1": "Chest", "spine2": "Chest2", "spine3": "Chest3",
     "left_hip": "LeftHip", "left_knee": "LeftKnee", "left_ankle": "LeftAnkle",
     "left_foot": "LeftToe", "left_collar": "LeftCollar", "left_shoulder": "LeftShoulder",
     "left_elbow": "LeftElbow", "left_wrist": "LeftWrist"},
    unit_to_m=0.0254,
    toe_as_end_site=True,
    a_pose=True,
)  # fmt: skip
CMU = RigStyle(
    "cmu",
    {**_TRUNK, "spine1": "LowerBack", "spine2": "Spine", "spine3": "Spine1",
     "left_hip": "LeftUpLeg", "left_knee": "LeftLeg", "left_ankle": "LeftFoot",
     "left_foot": "LeftToeBase", "left_collar": "LeftShoulder", "left_shoulder": "LeftArm",
     "left_elbow": "LeftForeArm", "left_wrist": "LeftHand"},
    unit_to_m=0.056444,
    extra_above={"left_hip": "LHipJoint"},
    z_up=True,
)  # fmt: skip
ARM_JOINTS = ("shoulder", "elbow", "wrist")


def _a_pose_turn(side: str) -> np.ndarray:
    """The rest-pose turn of a side's arm in the SMPL frame: 45 degrees down about +-z."""
    sign = 1.0 if side == "left" else -1.0  # SMPL: +x is the body's left
    return Rotation.from_euler("z", -sign * 45, degrees=True).as_matrix()


def joint_block(pad: str, name: str, offset: np.ndarray, root: bool) -> list[str]:
    """The opening lines of one BVH joint: name, offset and channels (position too at the root)."""
    chans = ("Xposition Yposition Zposition Zrotation Yrotation Xrotation" if root
             else "Zrotation Yrotation Xrotation")  # fmt: skip
    return [f"{pad}{'ROOT' if root else 'JOINT'} {name}", pad + "{",
            f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}",
            f"{pad}  CHANNELS {6 if root else 3} {chans}"]  # fmt: skip


def write_rig_bvh(src: Path, out: Path, frames: int, rest: np.ndarray, style: RigStyle) -> None:
    """The first ``frames`` frames of the AMASS clip ``src`` (rest joints ``rest`` of its body
    model) as a BVH file of ``style``."""
    m = read_amass(src)
    par = list(skeleton.parents("smplh")[:22])
    smpl = list(skeleton.BODY_JOINTS)
    local = Rotation.from_rotvec(m.rotations[:frames, :22].reshape(-1, 3)).as_matrix()
    local = local.reshape(frames, 22, 3, 3)
    # BVH frame = SMPL's y-up frame; the root also carries the turn SMPL -> BVH world.
    root = WORLD_FROM_BVH.T @ local[:, 0]
    local[:, 0] = root
    offsets = {j: (rest[j] - rest[par[j]]) if j else np.zeros(3) for j in range(22)}
    if style.a_pose:
        for side in ("left", "right"):
            q = _a_pose_turn(side)
            shoulder = smpl.index(f"{side}_shoulder")
            below = [j for j in range(22) if _below(par, j, shoulder) and j != shoulder]
            for j in below:
                offsets[j] = q @ offsets[j]
                local[:, j] = q @ local[:, j] @ q.T
            local[:, shoulder] = local[:, shoulder] @ q.T
    root_pos = (m.trans[:frames] + rest[0]) @ WORLD_FROM_BVH  # = W^T p, row vectors
    if style.z_up:  # the same motion in a z-up file: a change of basis of every frame
        up = Rotation.from_euler("x", 90, degrees=True).as_matrix()
        offsets = {j: up @ o for j, o in offsets.items()}
        local = np.einsum("ab,tjbc,dc->tjad", up, local, up)
        root_pos = root_pos @ up.T
    scale = 1.0 / style.unit_to_m
    children = {j: [k for k in range(22) if par[k] == j] for j in range(22)}
    toe = {smpl.index(f"{s}_foot") for s in ("left", "right")} if style.toe_as_end_site else set()
    lines = ["HIERARCHY"]
    order: list[tuple[int, bool]] = []  # (SMPL joint, extra zero joint above it)

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        extra = next((v for k, v in style.extra_above.items()
                      if smpl[j] == k or smpl[j] == k.replace("left", "right")), None)  # fmt: skip
        if extra is not None:
            name = extra.replace("LHip", "RHip") if smpl[j].startswith("right") else extra
            lines.extend([f"{pad}JOINT {style.prefix}{name}", pad + "{", f"{pad}  OFFSET 0 0 0",
                          f"{pad}  CHANNELS 3 Zrotation Yrotation Xrotation"])  # fmt: skip
            order.append((-1, True))
            pad = "  " * (depth + 1)
        lines.extend(joint_block(pad, style.bvh_name(smpl[j]), offsets[j] * scale, j == 0))
        order.append((j, False))
        kids = [k for k in children[j] if k not in toe]
        for k in kids:
            emit(k, depth + 1)
        end = next((k for k in children[j] if k in toe), None)
        if end is not None:
            o = offsets[end] * scale
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET {o[0]:.6f} "
                          f"{o[1]:.6f} {o[2]:.6f}", pad + "  }"])  # fmt: skip
        elif not kids:
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 -1 0", pad + "  }"])
        lines.append(pad + "}")
        if extra is not None:
            lines.append("  " * depth + "}")

    emit(0, 0)
    euler = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler("ZYX", degrees=True)
    euler = euler.reshape(frames, 22, 3)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1 / m.fps:.8f}"]
    for t in range(frames):
        vals = list(root_pos[t] * scale)
        for j, extra in order:
            vals += [0.0, 0.0, 0.0] if extra else list(euler[t, j])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    out.write_text("\n".join(lines) + "\n")


def _below(parents: list[int], j: int, top: int) -> bool:
    while j >= 0:
        if j == top:
            return True
        j = parents[j]
    return False
