"""The hard fixtures (raised arms, reaching, dance arms, spins, jumps, crouches) through
retargeting and the locomotion classes: what real mocap holds beyond walking and running."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.datasets.store import ClipStore
from runlab.pipeline.fixtures.hard import generate_hard_fixtures
from runlab.pipeline.retarget.batch import run_retarget
from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.sources.amass import read_amass
from runlab.robot import load_g1


@pytest.fixture(scope="module")
def hard(tmp_path_factory, small_data) -> tuple[dict, ClipStore]:
    root = tmp_path_factory.mktemp("hard")
    clips = generate_hard_fixtures(root / "src" / "RunlabSynthHard")
    assert {c.name for c in clips} >= {"arms_overhead_walk", "dance_arms_stand", "spin_in_place",
                                       "jump_in_place", "crouch_stand", "pivot_turn"}  # fmt: skip
    summary = run_retarget(root / "src", root / "store", load_retarget_config(),
                           small_data / "body_models", True, progress=False)  # fmt: skip
    return summary, ClipStore(root / "store")


def test_hard_clips_are_amass_files_with_the_motion_they_name(tmp_path):
    (walk,) = [c for c in generate_hard_fixtures(tmp_path) if c.name == "arms_overhead_walk"]
    motion = read_amass(walk.path)
    # left shoulder (SMPL joint 16): the arm points near straight up mid-clip, down at the start
    rot = motion.rotations.reshape(motion.n_frames, -1, 3)
    from scipy.spatial.transform import Rotation

    hanging = Rotation.from_rotvec(rot[0, 16])
    raised = Rotation.from_rotvec(rot[int(4.5 * motion.fps), 16])
    assert (hanging.inv() * raised).magnitude() > np.deg2rad(120)


def test_jumps_leave_the_floor_and_crouches_bend_the_knees(tmp_path, hard):
    by_name = {c.name: c for c in generate_hard_fixtures(tmp_path)}
    jump = read_amass(by_name["jump_in_place"].path)
    crouch = read_amass(by_name["crouch_stand"].path)
    assert jump.trans[:, 2].max() - np.median(jump.trans[:, 2]) > 0.15  # the 0.2 m jump
    assert crouch.trans[0, 2] - crouch.trans[:, 2].min() > 0.25  # the 0.3 m squat from standing
    summary, store = hard
    (jump_id,) = [c["clip_id"] for c in summary["clips"] if c["clip_id"].endswith("jump_in_place")]
    frames = store.frames(columns=["clip_id", "contact"]).to_pydict()
    contact = np.array([c for i, c in zip(frames["clip_id"], frames["contact"], strict=True)
                        if i == jump_id])  # fmt: skip
    airborne = ~contact.astype(bool).any(axis=1)
    assert 0.4 * 50 <= airborne.sum() <= 1.0 * 50  # two flights, 0.31 s and 0.40 s


def test_arms_raised_overhead_follow_the_human_elbows(hard):
    """Raised sideways past the G1's shoulder-roll range, the arms go up through flexion (the
    planned branch) instead of parking on the roll limit 5-10 cm off the elbow target."""
    summary, _ = hard
    clips = {c["clip_id"].rsplit("/", 1)[-1]: c for c in summary["clips"]}
    assert clips["arms_overhead_walk"]["keypoint_error_elbows_mm"] < 25.0  # 49 when parked
    assert clips["arms_overhead_turn"]["keypoint_error_elbows_mm"] < 40.0  # 65 when parked
    for c in clips.values():
        assert c["keypoint_error_wrists_mm"] < 30.0


def test_the_pivot_fixture_turns_on_a_pinned_toe_ball_with_the_other_foot_up(tmp_path):
    from runlab.pipeline.fixtures import gait_stats

    (pivot,) = [c for c in generate_hard_fixtures(tmp_path) if c.name == "pivot_turn"]
    feet = gait_stats._contacts(gait_stats.load_clip(pivot.path), gait_stats._config(None))
    turning = slice(int(2.5 * pivot.fps), int(4.5 * pivot.fps))
    left, right = feet["left"], feet["right"]
    assert left["contact"][turning].all() and not right["contact"][turning].any()
    assert np.ptp(left["xy"][turning, 1], axis=0).max() < 0.005  # the toe ball stays put
    assert np.ptp(left["xy"][turning, 0], axis=0).max() > 0.1  # the ankle goes round it
    assert right["height"][turning].min() > 0.05


def test_skate_has_two_definitions_and_a_pivot_moves_the_ankle_more(hard):
    summary, _ = hard
    for clip in summary["clips"]:
        assert clip["ankle_skate_cm_s"] >= 0.0 and clip["foot_skate_cm_s"] >= 0.0
    (spin,) = [c for c in summary["clips"] if c["clip_id"].endswith("spin_in_place")]
    assert spin["ankle_skate_cm_s"] > spin["foot_skate_cm_s"]
    # turning on the ball of one foot: the contact point stays pinned, the ankle circles it
    (pivot,) = [c for c in summary["clips"] if c["clip_id"].endswith("pivot_turn")]
    assert pivot["foot_skate_cm_s"] < 1.0
    assert pivot["ankle_skate_cm_s"] > 5 * pivot["foot_skate_cm_s"]


def test_hard_clips_retarget_onto_the_floor_within_the_g1_speed_limits(hard):
    summary, store = hard
    assert summary["counts"]["failed"] == 0, summary["failed"]
    g1 = load_g1()
    frames = store.frames(columns=["clip_id", "joint_pos"]).to_pydict()
    ids = np.array(frames["clip_id"])
    q_all = np.array(frames["joint_pos"])
    for clip in summary["clips"]:
        assert clip["penetration_pct"] == 0.0, clip["clip_id"]  # no sole > 1 cm under the floor
        q = q_all[ids == clip["clip_id"]]
        speed = np.abs(np.gradient(q, 1 / 50.0, axis=0))
        assert (speed <= g1.velocity_limit).all(), clip["clip_id"]
        assert clip["joint_speed_over_limit_pct"] == 0.0
        for part in ("elbows", "wrists", "shoulders", "torso", "knees"):  # reported per clip
            assert np.isfinite(clip[f"keypoint_error_{part}_mm"])
        assert 0.0 <= clip["shoulder_at_limit_pct"] <= 100.0
        # the continuity check says where the IK's frame-to-frame limit engaged (or -1: never)
        engaged = clip["continuity_limited_pct"] > 0
        assert (clip["continuity_first_s"] >= 0) == engaged
        assert clip["joint_jump_rad"] <= 0.28 + 1e-6  # [ik] frame_step_max_rad


def test_no_hard_clip_without_periodic_gait_is_called_walking_or_running(hard):
    summary, _ = hard
    looks = {c["clip_id"].rsplit("/", 1)[-1]: c["looks_like"] for c in summary["clips"]}
    assert looks["arms_overhead_walk"] == "walk"  # walking with raised arms is still walking
    assert looks["spin_in_place"] not in ("walk", "run")  # stepping on the spot: stand + walk
    for name in ("reach_up_stand", "dance_arms_stand", "arms_overhead_turn", "jump_in_place",
                 "crouch_stand", "pivot_turn"):  # fmt: skip
        assert looks[name] == "other", (name, looks[name])


def test_the_frame_step_limit_bounds_the_change_from_the_previous_frame_not_each_step():
    import mink

    from runlab.pipeline.retarget.ik_limits import FrameStepLimit

    g1 = load_g1()
    model = g1.mj_model
    q0 = g1.default_qpos()
    limit = FrameStepLimit(model, np.full(29, 10.0), 1 / 50.0)  # 0.2 rad per frame
    config = mink.Configuration(model)
    config.update(q0)
    assert limit.compute_qp_inequalities(config, 0.02).G is None  # no previous frame: free
    limit.set_previous(q0)
    j = g1.joint_index("left_knee_joint")
    q = q0.copy()
    q[7 + j] += 0.15  # earlier solver steps of this frame already moved the knee 0.15 rad
    config.update(q)
    c = limit.compute_qp_inequalities(config, 0.02)
    dq = np.zeros(model.nv)
    dq[6 + j] = 0.06  # one more step of 0.06 would exceed 0.2 in total
    assert (c.G @ dq > c.h).any()
    dq[6 + j] = 0.04
    assert (c.G @ dq <= c.h + 1e-12).all()
    q[7 + j] += 1.0  # a warm start far outside the band is pulled back into it
    assert limit.band(q)[7 + j] == pytest.approx(q0[7 + j] + 0.2)
