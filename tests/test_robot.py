"""The G1 description: one robot for MuJoCo and Pinocchio, and a correct mirror map."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from runlab.robot import NUM_JOINTS, load_g1, qpos_from_pinocchio, qpos_to_pinocchio


@pytest.fixture(scope="module")
def g1():
    return load_g1()


def _random_qpos(g1, rng):
    q = rng.uniform(g1.lower, g1.upper)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return np.concatenate([rng.uniform(-2, 2, 3), quat, q])


def test_joint_order_is_mjcf_order(g1):
    assert len(g1.joint_names) == NUM_JOINTS
    assert g1.joint_names[:6] == (
        "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint",
        "left_knee_joint", "left_ankle_pitch_joint", "left_ankle_roll_joint",
    )  # fmt: skip
    assert g1.joint_names[12:15] == ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint")
    assert g1.joint_names[-1] == "right_wrist_yaw_joint"
    assert np.all(g1.lower < g1.upper)


def test_mujoco_and_pinocchio_forward_kinematics_agree(g1):
    model = g1.mj_model
    data = mujoco.MjData(model)
    pmodel = g1.pin_model
    pdata = pmodel.createData()
    rng = np.random.default_rng(0)
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, model.nbody)]
    frame_ids = [pmodel.getFrameId(name) for name in bodies]
    worst = 0.0
    for _ in range(50):
        qpos = _random_qpos(g1, rng)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        pin.framesForwardKinematics(pmodel, pdata, qpos_to_pinocchio(qpos))
        for body, fid in zip(range(1, model.nbody), frame_ids, strict=True):
            worst = max(worst, np.abs(pdata.oMf[fid].translation - data.xpos[body]).max())
            rot_err = np.abs(pdata.oMf[fid].rotation - data.xmat[body].reshape(3, 3)).max()
            assert rot_err < 1e-6
    assert worst < 1e-6


def test_quaternion_order_conversion_round_trips(g1):
    qpos = _random_qpos(g1, np.random.default_rng(1))
    back = qpos_from_pinocchio(qpos_to_pinocchio(qpos))
    np.testing.assert_array_equal(back, qpos)
    assert qpos_to_pinocchio(qpos)[6] == qpos[3]  # w last for Pinocchio


def test_mirror_is_an_involution(g1):
    q = np.random.default_rng(2).uniform(g1.lower, g1.upper, size=(10, NUM_JOINTS))
    np.testing.assert_array_equal(g1.mirror_joints(g1.mirror_joints(q)), q)


def test_mirror_maps_standing_poses_to_themselves(g1):
    for pose in ("stand", "default"):
        q = g1.default_qpos(pose)[7:]
        np.testing.assert_allclose(g1.mirror_joints(q), q)


def test_mirror_signs_follow_joint_axes(g1):
    for name, sign in zip(g1.joint_names, g1.mirror_sign, strict=True):
        expected = 1.0 if ("pitch" in name or "knee" in name or "elbow" in name) else -1.0
        assert sign == expected, name
    i, j = g1.joint_index("left_hip_roll_joint"), g1.joint_index("right_hip_roll_joint")
    assert g1.mirror_perm[i] == j


def test_mirror_is_a_geometric_reflection(g1):
    """FK of the mirrored pose equals the reflected FK of the original (y -> -y)."""
    model, data = g1.mj_model, mujoco.MjData(g1.mj_model)
    rng = np.random.default_rng(3)
    q = np.clip(rng.normal(0, 0.3, NUM_JOINTS), g1.lower, g1.upper)
    q = np.clip(q, g1.mirror_joints(g1.lower), g1.mirror_joints(g1.upper))
    base = np.array([0, 0, 0.8, 1, 0, 0, 0.0])

    def positions(joints):
        data.qpos[:] = np.concatenate([base, joints])
        mujoco.mj_kinematics(model, data)
        return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b): data.xpos[b].copy()
                for b in range(1, model.nbody)}  # fmt: skip

    original, mirrored = positions(q), positions(g1.mirror_joints(q))
    for name, pos in original.items():
        partner = name.replace("left_", "@").replace("right_", "left_").replace("@", "right_")
        np.testing.assert_allclose(mirrored[partner], pos * [1, -1, 1], atol=2e-3, err_msg=name)


def test_key_bodies_and_soles_exist(g1):
    for role in g1.key_bodies:
        assert g1.body_id(role) > 0
    assert g1.sole_points["left"].shape == (4, 3)
