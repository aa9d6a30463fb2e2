"""Pinocchio batch kinematics of stored motion, checked against MuJoCo and against known motion."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from runlab.pipeline.retarget.kinematics import compute_kinematics
from runlab.pipeline.retarget.quality import joint_metrics, quality_metrics
from runlab.robot import load_g1

FPS = 50.0


@pytest.fixture(scope="module")
def g1():
    return load_g1()


def _walk_in_a_circle(g1, n=200, speed=0.8, yaw_rate=0.4):
    q = np.tile(g1.default_qpos(), (n, 1))
    t = np.arange(n) / FPS
    yaw = yaw_rate * t
    # Moving forward along the heading: world velocity = speed * (cos yaw, sin yaw).
    q[:, 0] = speed / yaw_rate * np.sin(yaw)
    q[:, 1] = speed / yaw_rate * (1 - np.cos(yaw))
    q[:, 3] = np.cos(yaw / 2)
    q[:, 6] = np.sin(yaw / 2)
    return q


def test_command_labels_are_in_the_heading_frame(g1):
    kin = compute_kinematics(_walk_in_a_circle(g1), FPS, g1)
    inner = slice(2, -2)
    np.testing.assert_allclose(kin.command[inner, 0], 0.8, atol=1e-3)
    np.testing.assert_allclose(kin.command[inner, 1], 0.0, atol=1e-3)
    np.testing.assert_allclose(kin.command[inner, 2], 0.4, atol=1e-6)


def test_body_positions_match_mujoco(g1):
    rng = np.random.default_rng(0)
    q = np.tile(g1.default_qpos(), (5, 1))
    q[:, 7:] = rng.uniform(g1.lower, g1.upper, (5, 29))
    kin = compute_kinematics(q, FPS, g1)
    model, data = g1.mj_model, mujoco.MjData(g1.mj_model)
    for t in range(5):
        data.qpos[:] = q[t]
        mujoco.mj_kinematics(model, data)
        for b, role in enumerate(kin.body_names):
            np.testing.assert_allclose(kin.body_pos[t, b], data.xpos[g1.body_id(role)], atol=1e-9)
        mujoco.mj_comPos(model, data)
        np.testing.assert_allclose(kin.com[t], data.subtree_com[1], atol=1e-9)


def test_standing_soles_touch_the_floor(g1):
    kin = compute_kinematics(np.tile(g1.default_qpos(), (3, 1)), FPS, g1)
    assert np.all(np.abs(kin.sole_height) < 0.01)


def test_penetration_and_limit_violations_are_detected(g1):
    q = np.tile(g1.default_qpos(), (20, 1))
    q[10:, 2] -= 0.05  # sink 5 cm
    q[5, 7 + 3] = g1.upper[3] + 0.1  # one knee beyond its range
    kin = compute_kinematics(q, FPS, g1)
    m = quality_metrics(q, kin, g1, np.ones((20, 2), dtype=bool))
    assert m["penetration_pct"] == pytest.approx(50.0)
    assert m["penetration_deepest_mm"] > 40
    assert joint_metrics(q, FPS, g1)["joint_limit_violation_pct"] == pytest.approx(5.0)


def test_a_sliding_standing_robot_skates(g1):
    q = np.tile(g1.default_qpos(), (50, 1))
    q[:, 0] = np.arange(50) / FPS * 0.5  # slides forward at 0.5 m/s with both feet down
    kin = compute_kinematics(q, FPS, g1)
    m = quality_metrics(q, kin, g1, np.ones((50, 2), dtype=bool))
    assert m["foot_skate_cm_s"] == pytest.approx(50.0, rel=1e-3)
    assert m["foot_skate_fast_pct"] == 100.0


def test_self_collision_is_detected(g1):
    q = np.tile(g1.default_qpos(), (2, 1))
    i = g1.joint_index("left_hip_roll_joint")
    q[1, 7 + i] = g1.lower[i]  # swing the left leg inward, into the right one
    j = g1.joint_index("right_hip_roll_joint")
    q[1, 7 + j] = g1.upper[j]
    kin = compute_kinematics(q, FPS, g1)
    m = quality_metrics(q, kin, g1, np.zeros((2, 2), dtype=bool))
    assert m["self_collision_pct"] == pytest.approx(50.0)
    # the depth, and whether it is deep (legs crossed into each other) or grazing
    from runlab.pipeline.retarget.quality import SELF_COLLISION_DEEP, self_collision_depths

    depth = self_collision_depths(q)
    assert depth[0] == 0.0 and depth[1] > 0.0
    assert m["self_collision_depth_mm"] == pytest.approx(depth[1] * 1000)
    assert m["self_collision_deep_pct"] == (50.0 if depth[1] > SELF_COLLISION_DEEP else 0.0)
    # a smaller inward swing grazes: shallower than the full one
    q[1, 7 + i] = g1.lower[i] * 0.7
    q[1, 7 + j] = g1.upper[j] * 0.7
    assert self_collision_depths(q)[1] < depth[1]


def _arm_pose(g1, **angles):
    q = g1.default_qpos().copy()
    for joint, value in angles.items():
        q[7 + g1.joint_index(f"left_{joint}_joint")] = value
    return q


def test_self_contact_is_judged_on_the_meshes_not_the_fat_capsules(g1):
    """A hand swinging back past the hip meets the hip capsule 5 cm deep but not the meshes; an
    arm pressed into the torso is deep on both, and deep is what curation rejects."""
    from runlab.pipeline.retarget.quality import SELF_COLLISION_DEEP, self_collision_depths

    past_hip = _arm_pose(g1, shoulder_pitch=0.6, shoulder_roll=-0.1, elbow=0.4, wrist_yaw=0.0)
    into_torso = _arm_pose(g1, shoulder_roll=-0.4)
    q = np.stack([g1.default_qpos(), past_hip, into_torso])
    meshes = self_collision_depths(q)
    capsules = self_collision_depths(q, "g1_mjlab")
    assert capsules[1] > 2 * SELF_COLLISION_DEEP and meshes[1] < 0.01
    assert meshes[2] > 2 * SELF_COLLISION_DEEP and capsules[2] > SELF_COLLISION_DEEP
    m = quality_metrics(q, compute_kinematics(q, FPS, g1), g1, np.ones((3, 2), dtype=bool))
    assert m["self_collision_deep_pct"] == pytest.approx(100 / 3)
    assert m["self_collision_depth_mm"] == pytest.approx(meshes[2] * 1000)
