"""A BVH source through the same IK.

An AMASS fixture rewritten as a LAFAN1-style BVH file must give the same human joints (after BVH's
y-up centimetres become runlab's z-up metres) and a clean retargeted clip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from bvh_rigs import joint_block
from scipy.spatial.transform import Rotation

from runlab.datasets.store import ClipStore
from runlab.paths import body_models_dir, fixtures_dir
from runlab.pipeline.retarget.batch import run_retarget
from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.sources import skeleton
from runlab.pipeline.sources.amass import read_amass
from runlab.pipeline.sources.body_model import BodyModel
from runlab.pipeline.sources.formats.bvh import Y_UP_TO_Z_UP, read_bvh
from runlab.pipeline.sources.human_amass import skeleton_motion

LAFAN = {
    "pelvis": "Hips", "left_hip": "LeftUpLeg", "left_knee": "LeftLeg", "left_ankle": "LeftFoot",
    "left_foot": "LeftToe", "right_hip": "RightUpLeg", "right_knee": "RightLeg",
    "right_ankle": "RightFoot", "right_foot": "RightToe", "spine1": "Spine", "spine2": "Spine1",
    "spine3": "Spine2", "neck": "Neck", "head": "Head", "left_collar": "LeftShoulder",
    "left_shoulder": "LeftArm", "left_elbow": "LeftForeArm", "left_wrist": "LeftHand",
    "right_collar": "RightShoulder", "right_shoulder": "RightArm", "right_elbow": "RightForeArm",
    "right_wrist": "RightHand",
}  # fmt: skip
# The reader turns BVH's y-up world to z-up, then about z so that the rest pose (SMPL: facing +z
# in y-up) faces +x.
WORLD_FROM_BVH = Rotation.from_euler("z", 90, degrees=True).as_matrix() @ Y_UP_TO_Z_UP


def write_bvh_from_amass(src: Path, out: Path, frames: int, rest: np.ndarray) -> None:
    m = read_amass(src)
    par = skeleton.parents("smplh")[:22]
    names = skeleton.BODY_JOINTS
    rot = m.rotations[:frames, :22].copy()
    root = Rotation.from_matrix(WORLD_FROM_BVH.T @ Rotation.from_rotvec(rot[:, 0]).as_matrix())
    rot[:, 0] = root.as_rotvec()
    root_pos = (m.trans[:frames] + rest[0]) @ WORLD_FROM_BVH  # = W^T p, row vectors
    lines = ["HIERARCHY"]
    children = {j: [k for k in range(22) if par[k] == j] for j in range(22)}

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        offset = (rest[j] - rest[par[j]]) * 100 if j else np.zeros(3)
        lines.extend(joint_block(pad, LAFAN[names[j]], offset, j == 0))
        for k in children[j]:
            emit(k, depth + 1)
        if not children[j]:
            lines.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 -1 0", pad + "  }"])
        lines.append(pad + "}")

    emit(0, 0)
    euler = Rotation.from_rotvec(rot.reshape(-1, 3)).as_euler("ZYX", degrees=True)
    euler = euler.reshape(frames, 22, 3)
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {1 / m.fps:.8f}"]
    order = []

    def walk(j: int) -> None:
        order.append(j)
        for k in children[j]:
            walk(k)

    walk(0)
    for t in range(frames):
        vals = list(root_pos[t] * 100)
        for j in order:
            vals += list(euler[t, j])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    out.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def bvh_case(tmp_path_factory, small_data):
    root = tmp_path_factory.mktemp("bvh")
    (src,) = fixtures_dir(small_data).rglob("walk_1p3_poses.npz")
    m = read_amass(src)
    model = BodyModel.load(body_models_dir(small_data), "smplh", m.gender, 16)
    rest = model.rest_joints(m.betas)
    folder = root / "src"
    folder.mkdir()
    write_bvh_from_amass(src, folder / "subject1_walk.bvh", 240, rest)
    return src, folder, model, m, root


def test_bvh_joints_equal_the_amass_joints(bvh_case):
    _, folder, model, m, _ = bvh_case
    human = read_bvh(folder / "subject1_walk.bvh")
    amass = skeleton_motion(m, model)
    for name in ("pelvis", "left_knee", "right_ankle", "left_wrist", "head"):
        np.testing.assert_allclose(human.positions[:, human.index(name)],
                                   amass.positions[:240, amass.index(name)], atol=1e-5)  # fmt: skip


def test_bvh_clip_is_retargeted_like_its_amass_original(bvh_case, small_data):
    _, folder, _, _, root = bvh_case
    summary = run_retarget(folder, root / "store", load_retarget_config(),
                           body_models_dir(small_data), True, progress=False)  # fmt: skip
    assert summary["counts"]["retargeted"] == 1, summary["failed"]
    (row,) = ClipStore(root / "store").clips().to_pylist()
    assert row["source_format"] == "bvh"
    assert row["q_keypoint_error_feet_pelvis_mm"] < 30
    assert row["q_foot_skate_cm_s"] < 2.0
    assert row["q_penetration_pct"] == 0.0
    assert row["q_self_collision_pct"] <= 1.0
