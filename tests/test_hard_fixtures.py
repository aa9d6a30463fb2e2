"""The hard fixtures (raised arms, reaching, dance arms, spins) through retargeting and the
locomotion classes: what real mocap holds beyond walking and running."""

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
    assert {c.name for c in clips} >= {"arms_overhead_walk", "dance_arms_stand", "spin_in_place"}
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


def test_no_hard_clip_without_periodic_gait_is_called_walking_or_running(hard):
    summary, _ = hard
    looks = {c["clip_id"].rsplit("/", 1)[-1]: c["looks_like"] for c in summary["clips"]}
    assert looks["arms_overhead_walk"] == "walk"
    for name in ("reach_up_stand", "dance_arms_stand", "spin_in_place", "arms_overhead_turn"):
        assert looks[name] not in ("walk", "run"), (name, looks[name])
