"""Every supported source format through the same retarget stage into one store."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from runlab.datasets.store import ClipStore
from runlab.paths import body_models_dir, fixtures_dir
from runlab.pipeline.retarget.batch import run_retarget
from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.sources.amass import read_amass
from runlab.pipeline.sources.formats import read_robot_motion, write_robot_motion


def _smplx_stageii(src: Path, out: Path, frames: int = 240) -> None:
    """An SMPL-H fixture rewritten in AMASS's SMPL-X layout (separate parts, 10 betas)."""
    m = read_amass(src)
    rot = m.rotations[:frames].reshape(frames, -1)
    body = rot[:, 3:66]
    np.savez(
        out,
        root_orient=rot[:, :3], pose_body=body, pose_hand=np.zeros((frames, 90)),
        pose_jaw=np.zeros((frames, 3)), pose_eye=np.zeros((frames, 6)),
        poses=np.concatenate([rot[:, :66], np.zeros((frames, 99))], axis=1),
        trans=m.trans[:frames], betas=m.betas[:10], num_betas=np.array(10),
        gender=np.array(m.gender), surface_model_type=np.array("smplx"),
        mocap_frame_rate=np.array(m.fps),
    )  # fmt: skip


@pytest.fixture(scope="module")
def mixed_store(tmp_path_factory, small_data):
    """AMASS SMPL-H and SMPL-X clips, then their G1 results re-imported as CSV and mjlab npz."""
    root = tmp_path_factory.mktemp("mixed")
    src = root / "src" / "S01"
    src.mkdir(parents=True)
    (walk,) = fixtures_dir(small_data).rglob("side_step_left_poses.npz")
    shutil.copy(walk, src / "side_step_left_poses.npz")
    _smplx_stageii(walk, src / "side_step_smplx_stageii.npz")
    config = load_retarget_config()
    models = body_models_dir(small_data)
    human = run_retarget(src.parent, root / "store", config, models, True, progress=False)
    store = ClipStore(root / "store")
    g1_src = root / "g1"
    g1_src.mkdir()
    from runlab.pipeline.sources.robot_motion import RobotMotion
    from runlab.robot import load_g1

    frames = store.frames().to_pydict()
    ids = np.array(frames["clip_id"])
    sel = ids == "S01/side_step_left"
    motion = RobotMotion(
        Path("side_step_left"), "amass-smplh", 50.0,
        np.array(frames["root_pos"])[sel], np.array(frames["root_quat"])[sel],
        np.array(frames["joint_pos"])[sel], load_g1().joint_names,
    )  # fmt: skip
    write_robot_motion(motion, g1_src / "walk_g1.csv")
    write_robot_motion(motion, g1_src / "walk_g1.npz")
    robot = run_retarget(g1_src, root / "store", config, models, True, progress=False)
    return human, robot, store, motion


def test_smplh_and_smplx_sources_are_retargeted_with_the_synthetic_model(mixed_store):
    human, _, store, _ = mixed_store
    assert human["counts"]["retargeted"] == 2, human["failed"]
    assert human["body_models"] == "synthetic"
    rows = {r["clip_id"]: r for r in store.clips().to_pylist()}
    assert rows["S01/side_step_smplx"]["source_format"] == "amass-smplx"
    assert rows["S01/side_step_smplx"]["body_model"].startswith("synthetic#")
    assert rows["S01/side_step_smplx"]["q_penetration_pct"] == 0.0


def test_retargeted_g1_files_skip_ik_but_get_metrics(mixed_store):
    _, robot, store, _motion = mixed_store
    assert robot["counts"]["retargeted"] == 2, robot["failed"]
    rows = {r["clip_id"]: r for r in store.clips().to_pylist()}
    assert {"walk_g1_csv", "walk_g1_npz"} <= set(rows)
    formats = sorted(
        r["source_format"] for r in rows.values() if r["clip_id"].startswith("walk_g1")
    )
    assert formats == ["lafan1-csv", "mjlab-npz"]
    for r in rows.values():
        if r["clip_id"].startswith("walk_g1"):
            assert r["q_keypoint_error_mm"] is None  # no human targets to compare with
            assert r["q_foot_skate_cm_s"] < 2.0 and r["q_joint_limit_violation_pct"] == 0.0


def test_imported_motion_matches_what_was_exported(mixed_store, tmp_path):
    _, _, _, motion = mixed_store
    for suffix in ("csv", "npz"):
        path = tmp_path / f"m.{suffix}"
        write_robot_motion(motion, path)
        back = read_robot_motion(path)
        np.testing.assert_allclose(back.joint_pos, motion.joint_pos, atol=1e-5)
        np.testing.assert_allclose(np.abs(np.sum(back.root_quat * motion.root_quat, axis=1)), 1.0,
                                   atol=1e-5)  # fmt: skip


def test_frame_rate_and_length_are_checked_the_same_way_for_every_importer(mixed_store, tmp_path):
    """A GMR pickle at 1e6 fps and one that lasts less than two store frames are failed with a
    one-line reason naming the file; a good clip of the same batch is stored."""
    import pickle

    _, _, _, motion = mixed_store
    src = tmp_path / "g1"
    src.mkdir()
    write_robot_motion(motion, src / "good.csv")

    def gmr(name: str, fps: float, frames: int) -> None:
        content = {
            "fps": fps,
            "root_pos": motion.root_pos[:frames],
            "root_rot": motion.root_quat[:frames][:, [1, 2, 3, 0]],
            "dof_pos": motion.joint_pos[:frames],
        }
        with (src / name).open("wb") as f:
            pickle.dump(content, f)

    gmr("megahertz.pkl", 1e6, 40)
    gmr("blink.pkl", 1000.0, 10)  # 9 ms: one frame at 50 Hz
    config = load_retarget_config()
    summary = run_retarget(src, tmp_path / "store", config, None, True, progress=False)
    assert summary["counts"]["retargeted"] == 1, summary["failed"]
    errors = {f["clip_id"]: f["error"] for f in summary["failed"]}
    assert set(errors) == {"megahertz", "blink"}
    assert "megahertz.pkl" in errors["megahertz"]
    assert "implausible frame rate" in errors["megahertz"]
    assert "blink.pkl" in errors["blink"] and "fewer than 2 frames" in errors["blink"]
    assert all("\n" not in e for e in errors.values())


def test_an_imported_clip_off_the_floor_is_repaired_and_the_repair_recorded(mixed_store, tmp_path):
    """The same G1 clip exported 3 cm up and 2 cm down comes back on the floor, with the shift in
    `repairs`; 12 cm up is beyond the repair and left for the quality limits."""
    import dataclasses
    import json

    _, _, _, motion = mixed_store
    src = tmp_path / "g1"
    src.mkdir()
    for name, dz in (("up3", 0.03), ("down2", -0.02), ("up12", 0.12), ("same", 0.0)):
        moved = dataclasses.replace(motion, root_pos=motion.root_pos + np.array([0.0, 0.0, dz]))
        write_robot_motion(moved, src / f"{name}.npz")
    config = load_retarget_config()
    run_retarget(src, tmp_path / "store", config, None, True, progress=False)
    store = ClipStore(tmp_path / "store")
    rows = {r["clip_id"]: r for r in store.clips().to_pylist()}
    frames = store.frames(columns=["clip_id", "frame", "root_pos"]).to_pydict()
    ids = np.array(frames["clip_id"])
    z = np.array(frames["root_pos"])[:, 2]
    base = z[ids == "same"]
    assert rows["same"]["repairs"] is None
    for name, dz in (("up3", 0.03), ("down2", -0.02)):
        shift = json.loads(rows[name]["repairs"])["ground_offset_m"]
        assert shift == pytest.approx(-dz, abs=0.004)
        np.testing.assert_allclose(z[ids == name], base, atol=0.005)
        assert rows[name]["q_penetration_pct"] == 0.0
    assert rows["up12"]["repairs"] is None
    assert rows["up12"]["q_floating_p95_mm"] > 100
