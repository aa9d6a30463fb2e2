"""Retargeting on real (small) fixture clips: targets met, foot locks, resumability, bad files."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from runlab.config import ConfigError
from runlab.datasets.store import ClipStore
from runlab.paths import body_models_dir, fixtures_dir
from runlab.pipeline.retarget.batch import run_retarget
from runlab.pipeline.retarget.clip import retarget_human
from runlab.pipeline.retarget.clip_job import ClipJob, _human_skeleton
from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.retarget.ik import ClipIK
from runlab.robot import load_g1


@pytest.fixture(scope="module")
def config():
    return load_retarget_config()


@pytest.fixture(scope="module")
def g1():
    return load_g1()


@pytest.fixture(scope="module")
def ik(config, g1):
    return ClipIK(config, g1)


def _clip(small_data: Path, name: str) -> Path:
    (path,) = fixtures_dir(small_data).rglob(f"{name}_poses.npz")
    return path


def _human(small_data: Path, name: str, config, seconds: float | None = None):
    job = ClipJob(_clip(small_data, name), name, "", "amass", config.raw,
                  body_models_dir(small_data), True)  # fmt: skip
    human = _human_skeleton(job, 50.0)
    if seconds:
        from dataclasses import replace

        n = int(seconds * 50)
        human = replace(human, positions=human.positions[:n], rotations=human.rotations[:n])
    return human


@pytest.fixture(scope="module")
def walk(small_data, config, g1, ik):
    return retarget_human(_human(small_data, "walk_1p3", config, 6.0), config, g1, ik)


@pytest.fixture(scope="module")
def run(small_data, config, g1, ik):
    return retarget_human(_human(small_data, "run_3p0", config, 6.0), config, g1, ik)


@pytest.mark.parametrize("name", ["walk", "run"])
def test_quality_targets_hold_on_walking_and_running(name, request):
    m = request.getfixturevalue(name).metrics
    assert m["keypoint_error_feet_pelvis_mm"] <= 30
    assert m["foot_skate_cm_s"] <= 2.0
    assert m["foot_skate_fast_pct"] <= 1.0
    assert m["penetration_pct"] == 0.0
    assert m["joint_limit_violation_pct"] == 0.0
    assert m["self_collision_pct"] <= 1.0
    assert m["joint_jump_rad"] <= 0.3
    assert m["ik_converged_pct"] > 90


def test_stored_motion_is_g1_motion_at_50hz(walk, g1):
    motion = walk.motion
    assert motion.fps == 50.0 and motion.joint_names == g1.joint_names
    np.testing.assert_allclose(np.linalg.norm(motion.root_quat, axis=1), 1.0, atol=1e-9)
    assert np.all(motion.joint_pos >= g1.lower - 1e-9) and np.all(
        motion.joint_pos <= g1.upper + 1e-9
    )


def test_robot_moves_forward_at_the_scaled_human_speed(walk):
    """1.3 m/s human walking becomes the G1 walking at the root scale times that speed."""
    vx = walk.kinematics.base_vel_heading[50:-50, 0].mean()
    expected = 1.3 * walk.scale.scale("root")
    assert abs(vx - expected) < 0.1 * expected


def test_scale_fit_is_plausible_and_reported(walk):
    fit = walk.scale.as_dict()
    assert 0.6 < fit["scales"]["thigh"] < 1.0 and 0.6 < fit["scales"]["shank"] < 1.0
    assert 0.6 < fit["scales"]["root"] < 1.0
    assert fit["rms_residual_mm"] < 60


def test_contacts_alternate_and_running_has_flight(walk, run):
    for result in (walk, run):
        c = result.contacts
        assert c[:, 0].any() and c[:, 1].any()
    assert (~walk.contacts.any(axis=1)).mean() < 0.05  # walking: always a foot down
    assert (~run.contacts.any(axis=1)).mean() > 0.1  # running: flight phases


def test_foot_locking_removes_the_skate_of_naive_ik(small_data, config, g1, ik):
    human = _human(small_data, "walk_1p3", config, 4.0)
    locked = retarget_human(human, config, g1, ik).metrics
    naive = retarget_human(human, config, g1, ik, lock_feet=False).metrics
    assert naive["foot_skate_cm_s"] > 3 * locked["foot_skate_cm_s"]
    assert locked["foot_skate_cm_s"] < 1.0


def _source(tmp_path: Path, small_data: Path, names: list[str]) -> Path:
    src = tmp_path / "src" / "S01"
    src.mkdir(parents=True)
    for name in names:
        shutil.copy(_clip(small_data, name), src / f"{name}_poses.npz")
    return src.parent


def test_batch_is_resumable_and_reports_bad_files(tmp_path, small_data, config):
    src = _source(tmp_path, small_data, ["side_step_left"])
    (src / "S01" / "broken_poses.npz").write_bytes(b"PK\x03\x04 truncated")
    (src / "S01" / "shape.npz").write_bytes(b"")
    store = tmp_path / "store"
    models = body_models_dir(small_data)
    first = run_retarget(src, store, config, models, True, progress=False)
    assert first["counts"]["retargeted"] == 1
    assert first["counts"]["failed"] == 1
    (failure,) = first["failed"]
    assert "broken_poses.npz" in failure["error"]
    assert any("shape.npz" in s["file"] for s in first["skipped_files"])
    rows = {r["clip_id"]: r for r in ClipStore(store).clips().to_pylist()}
    assert rows["S01/broken"]["status"] == "failed" and rows["S01/side_step_left"]["status"] == "ok"

    second = run_retarget(src, store, config, models, True, progress=False)
    assert second["counts"]["retargeted"] == 0 and second["counts"]["up_to_date"] == 2
    assert second["store_version"] == first["store_version"]  # nothing new: no commit


def test_config_change_retargets_again_and_keeps_old_version(tmp_path, small_data):
    src = _source(tmp_path, small_data, ["side_step_left"])
    store = tmp_path / "store"
    models = body_models_dir(small_data)
    run_retarget(src, store, load_retarget_config(), models, True, progress=False)
    changed = load_retarget_config(overrides={"ik.posture_cost": 0.05})
    summary = run_retarget(src, store, changed, models, True, progress=False)
    assert summary["counts"]["retargeted"] == 1
    s = ClipStore(store)
    assert s.latest_version() == 1
    assert (
        s.clips(0)["retarget_config_hash"][0].as_py()
        != s.clips(1)["retarget_config_hash"][0].as_py()
    )
    assert s.frames(1).num_rows == s.frames(0).num_rows  # replaced, not duplicated


def _wrist_speed_p99(result, g1) -> float:
    wrists = [i for i, n in enumerate(g1.joint_names) if "wrist" in n]
    return float(
        np.percentile(np.abs(np.diff(result.motion.joint_pos[:, wrists], axis=0)), 99) * 50
    )


def test_wrist_posture_cost_keeps_the_wrists_from_jittering(small_data, walk, g1):
    """The default per-joint posture cost holds the weakly determined wrists; without it they
    jump back and forth against the arm-torso collision limit."""
    loose = load_retarget_config(overrides={"ik.posture_joint_costs": {}})
    free = retarget_human(_human(small_data, "walk_1p3", loose, 6.0), loose, g1, ClipIK(loose, g1))
    assert _wrist_speed_p99(walk, g1) < 0.5
    assert _wrist_speed_p99(free, g1) > 1.5
    assert walk.metrics["keypoint_error_mm"] < free.metrics["keypoint_error_mm"] + 2.0


@pytest.mark.parametrize(
    ("costs", "message"),
    [
        ({"*_wrist_typo*": 1.0}, "'\\*_wrist_typo\\*' matches no G1 joint"),
        ({"*_wrist_*": -1.0}, ">= 0"),
        ("wrists=1", "expected a table"),  # refused by the override check itself
        ({"*_wrist_*": True}, "expected a number"),
    ],
)
def test_bad_posture_joint_costs_are_refused(g1, costs, message):
    with pytest.raises(ConfigError, match=message):
        ClipIK(load_retarget_config(overrides={"ik.posture_joint_costs": costs}), g1)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("ik.frame_step_max_rad", 0.0, "frame_step_max_rad must be > 0"),
        ("ik.frame_velocity_scale", -1.0, "frame_velocity_scale must be > 0"),
        ("ik.arm_branch_cost", -0.1, "arm_branch_cost must be >= 0"),
    ],
)
def test_bad_continuity_and_arm_settings_are_refused(g1, key, value, message):
    with pytest.raises(ConfigError, match=message):
        ClipIK(load_retarget_config(overrides={key: value}), g1)


def test_a_bad_ik_setting_stops_the_batch_once_and_leaves_the_store_as_it_was(tmp_path, small_data):
    src = _source(tmp_path, small_data, ["side_step_left"])
    store = tmp_path / "store"
    models = body_models_dir(small_data)
    run_retarget(src, store, load_retarget_config(), models, True, progress=False)
    bad = load_retarget_config(
        overrides={"ik.posture_cost": 0.05, "ik.posture_joint_costs": {"*_wrist_typo*": 1.0}}
    )
    with pytest.raises(ConfigError, match="matches no G1 joint"):  # before any clip is solved
        run_retarget(src, store, bad, models, True, progress=False)
    assert ClipStore(store).latest_version() == 0


def _com_margins(result, g1, hull_shrink: float) -> np.ndarray:
    """Pinocchio CoM against the shrunk double-support polygon of the soles, per double-support
    frame (m, positive inside): the check is independent of the IK's MuJoCo CoM."""
    import pinocchio as pin

    from runlab.pipeline.retarget.support import convex_hull, shrink, signed_distance
    from runlab.robot import qpos_to_pinocchio

    model = g1.pin_model
    data = model.createData()
    qpos = np.c_[result.motion.root_pos, result.motion.root_quat, result.motion.joint_pos]
    out = []
    for t in np.flatnonzero(result.contacts.all(axis=1)):
        com = pin.centerOfMass(model, data, qpos_to_pinocchio(qpos[t]))
        soles = result.kinematics.sole_points[t].reshape(-1, 3)[:, :2]
        out.append(signed_distance(com[:2], shrink(convex_hull(soles), hull_shrink)))
    return np.array(out)


def test_com_task_keeps_the_standing_com_over_the_support(small_data, config, g1):
    """In double support the CoM task moves the retargeted CoM (Pinocchio's, independent of the
    IK's MuJoCo CoM) toward the centre of the support polygon; without it the standing CoM sits
    4.8 cm from the heel edge, which is where a PD-held G1 tips over."""
    human = _human(small_data, "stand_walk_stand", config, 2.0)
    with_com = retarget_human(human, config, g1, ClipIK(config, g1))
    off = load_retarget_config(overrides={"ik.com": {"cost": 0.0, "support_shrink": 0.3}})
    without = retarget_human(human, off, g1, ClipIK(off, g1))
    on, free = _com_margins(with_com, g1, 1.0), _com_margins(without, g1, 1.0)
    assert len(on) > 50
    assert np.percentile(on, 5) > 0.055  # at least 5.5 cm inside the support polygon
    assert np.median(on) > np.median(free) + 0.01
    assert with_com.metrics["keypoint_error_feet_pelvis_mm"] < 10.0
