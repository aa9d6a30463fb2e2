"""The review stage on a tiny real store: two 2 s fixture clips retargeted and curated (one
rejected, one accepted and mirrored) and a small untrained CMG run; every recording passes
``rerun rrd verify`` and holds the entities its view promises, read back from the file."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from runlab.review import blueprint as bp
from runlab.review.verify import rrd_blueprint_count, rrd_contents

SECONDS = 2.0
CLIPS = ("walk_1p3", "run_3p0")


def _truncated_copy(src: Path, dst: Path, seconds: float) -> None:
    data = dict(np.load(src, allow_pickle=True))
    fps = float(data.get("mocap_framerate", data.get("mocap_frame_rate")))
    n = int(seconds * fps)
    for key in ("poses", "trans", "dmpls"):
        if key in data:
            data[key] = data[key][:n]
    dst.parent.mkdir(parents=True, exist_ok=True)
    np.savez(dst, **data)


def _cmg_run(runs: Path) -> None:
    """A train-cmg run folder holding an untrained CMG (the view only needs its interface)."""
    import torch

    from runlab.models.checkpoint import Generator
    from runlab.models.cmg import CMG
    from runlab.models.config import CMGModelConfig
    from runlab.models.normalization import Normalizer
    from runlab.robot import load_g1

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    norm = Normalizer.fit(rng.normal(0.0, 0.3, (200, 58)), rng.uniform(0, 2.5, (200, 3)))
    standing = torch.zeros(58)
    standing[:29] = torch.tensor(load_g1().default_qpos()[7:])
    meta = {"store_version": 0, "joint_names": list(load_g1().joint_names)}
    model = CMG(CMGModelConfig(hidden=16, experts=2, gate_hidden=8)).eval()
    Generator(model, norm, standing, meta).save(runs / "tiny" / "cmg" / "seed0" / "generator.pt")
    info = {"store_version": 0, "generators": [{"kind": "cmg", "seed": 0,
                                                "path": "cmg/seed0/generator.pt"}]}  # fmt: skip
    (runs / "tiny" / "run.json").write_text(json.dumps(info))


@pytest.fixture(scope="module")
def review(small_data, tmp_path_factory):
    """Data root with the tiny curated store, and the review stage's summary over all clips."""
    from runlab.paths import body_models_dir, fixtures_dir, runs_dir
    from runlab.pipeline.curate.config import load_curate_config
    from runlab.pipeline.curate.run import run_curate
    from runlab.pipeline.retarget.batch import run_retarget
    from runlab.pipeline.retarget.config import load_retarget_config
    from runlab.review.review_stage import run
    from runlab.stages import StageContext

    root = tmp_path_factory.mktemp("review_data")
    os.symlink(body_models_dir(small_data), body_models_dir(root))
    for name in CLIPS:
        (src,) = fixtures_dir(small_data).rglob(f"{name}_poses.npz")
        _truncated_copy(src, root / "source" / "S01" / src.name, SECONDS)
    store = root / "store"
    run_retarget(root / "source", store, load_retarget_config(), body_models_dir(root), True,
                 backend="local", progress=False)  # fmt: skip
    run_curate(store, load_curate_config({"reject.max_speed_m_s": 2.0}))
    _cmg_run(runs_dir(root, "train-cmg"))
    options = {
        "clip": ["all"],
        "set": ["cmg.ramp_s=2.0", "cmg.grid_s=1.0", "cmg.grid_vx=[0.0, 1.0, 2.0]"],
    }
    summary = run(StageContext(root, options))
    return root, summary


def _recording(summary: dict, view: str, clip_id: str | None = None) -> dict:
    for r in summary["recordings"]:
        if r["view"] == view and (clip_id is None or r.get("clip_id") == clip_id):
            return r
    raise AssertionError(f"no {view} recording {clip_id or ''} in {summary['recordings']}")


def _text(path: str, entity: str) -> str:
    from rerun.chunk import RrdReader

    for chunk in RrdReader(path).stream():
        if chunk.entity_path == f"/{entity}":
            return chunk.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    raise AssertionError(f"{path} has no text at {entity}")


def test_every_recording_is_verified_and_written_under_the_review_run(review):
    root, summary = review
    out = Path(summary["out"])
    assert out == root / "runs" / "review" / f"v{summary['store_version']}"
    views = sorted(r["view"] for r in summary["recordings"])
    assert views == ["clip", "clip", "clip", "cmg", "store"]  # walk, its mirror, run
    assert all(r["verified"] and Path(r["path"]).is_file() for r in summary["recordings"])
    assert all(rrd_blueprint_count(r["path"]) == 1 for r in summary["recordings"])
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["store_version"] == summary["store_version"]
    assert any("policy rollouts" in n for n in summary["notes"])


def test_clip_recording_shows_robot_human_contacts_labels_and_quality(review):
    _, summary = review
    rec = _recording(summary, "clip", "S01/walk_1p3")
    assert rec["human"] and rec["frames"] == int(SECONDS * 50)
    contents = rrd_contents(rec["path"])
    n = rec["frames"]
    # The robot: shapes static, one transform column per body with a row per frame.
    bodies = [p for p in contents if p.count("/") == 3 and p.startswith(f"/{bp.ROBOT}/")]
    assert len(bodies) == 30 and all(contents[b].rows == n for b in bodies)
    shapes = [p for p in contents if p.startswith(f"/{bp.ROBOT}/") and p.count("/") == 4]
    assert shapes and all(contents[s].static and contents[s].rows == 0 for s in shapes)
    assert any("Mesh3D:vertex_positions" in contents[s].components for s in shapes)
    for path in (bp.HUMAN_SCALED, bp.HUMAN_BONES, bp.HUMAN_TARGETS, bp.CONTACTS, bp.COMMAND,
                 bp.CONTACT, bp.SEGMENTS):  # fmt: skip
        assert contents[f"/{path}"].rows > 0, path
    for q in bp.QUALITY_SERIES:
        assert contents[f"/{bp.QUALITY}/{q}"].rows == n, q
    assert "SeriesLines:names" in contents[f"/{bp.COMMAND}"].components
    doc = _text(rec["path"], bp.CLIP_INFO)
    assert "S01/walk_1p3" in doc and "accepted" in doc and "keypoint_error_mm" in doc


def test_clip_robot_poses_are_mujoco_forward_kinematics(review):
    from rerun.chunk import RrdReader

    from runlab.datasets.store import ClipStore
    from runlab.review.clip_data import read_clip
    from runlab.robot import load_g1

    root, summary = review
    rec = _recording(summary, "clip", "S01/walk_1p3")
    clip = read_clip(ClipStore(root / "store"), summary["store_version"], "S01/walk_1p3")
    model = load_g1().mj_model
    data = mujoco.MjData(model)
    data.qpos[:] = clip.qpos[37]
    mujoco.mj_kinematics(model, data)
    knee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "left_knee_link")
    for chunk in RrdReader(rec["path"]).stream():
        if chunk.entity_path == f"/{bp.ROBOT}/left_knee_link" and not chunk.is_static:
            batch = chunk.to_record_batch()
            frames = batch.column("frame").to_pylist()
            row = frames.index(37)
            t = batch.column("Transform3D:translation").to_pylist()[row][0]
            q = batch.column("Transform3D:quaternion").to_pylist()[row][0]
            np.testing.assert_allclose(t, data.xpos[knee], atol=1e-5)
            np.testing.assert_allclose(q, data.xquat[knee][[1, 2, 3, 0]], atol=1e-5)
            return
    raise AssertionError("no knee transforms")


def test_mirrored_and_rejected_clips(review):
    _, summary = review
    mirror = next(r for r in summary["recordings"] if "mirror" in r.get("clip_id", ""))
    assert mirror["human"] and any("mirrored" in n for n in mirror["notes"])
    rejected = _recording(summary, "clip", "S01/run_3p0")
    doc = _text(rejected["path"], bp.CLIP_INFO)
    assert "rejected" in doc and "speed_max_m_s" in doc


def test_store_recording_shows_histograms_classes_and_rejections(review):
    _, summary = review
    rec = _recording(summary, "store")
    contents = rrd_contents(rec["path"])
    for subset in ("all", "accepted", "accepted+mirrored"):
        for name in ("vx", "vy", "wz", "speed"):
            path = f"/{bp.HISTOGRAMS}/{bp.subset_path(subset)}/{name}"
            assert "BarChart:values" in contents[path].components, path
    classes = {p.rsplit("/", 1)[1] for p in contents if p.startswith(f"/{bp.CLASSES}/")}
    assert {"walk", "walk__mirrored_"} <= classes and len(classes) == 3
    assert f"/{bp.REASONS}/speed_max_m_s" in contents
    assert rec["rejected"] == 1
    rejected = _text(rec["path"], bp.REJECTED)
    assert "S01/run_3p0" in rejected and "speed_max_m_s" in rejected


def test_cmg_recording_from_a_run_beside_stored_data(review):
    _, summary = review
    rec = _recording(summary, "cmg")
    assert rec["ramp_frames"] == 100 and rec["grid_lanes"] == 3
    assert rec["data_lanes"] >= 1  # the walking clip has 1 s windows near 1 m/s
    contents = rrd_contents(rec["path"])
    assert contents[f"/{bp.RAMP_ROBOT}/pelvis"].rows == 100
    assert any(p.startswith(f"/{bp.GRID_DATA}/") for p in contents)
    assert rec["source"]["run_dir"].endswith("tiny")


def test_missing_source_gives_a_clip_without_human(review, tmp_path):
    from runlab.datasets.store import ClipStore
    from runlab.review.clip_data import read_clip
    from runlab.review.human import HumanSourceError, recompute_human
    from runlab.robot import load_g1

    root, summary = review
    clip = read_clip(ClipStore(root / "store"), summary["store_version"], "S01/walk_1p3")
    moved = dict(clip.row, source_file=str(tmp_path / "gone_poses.npz"))
    with pytest.raises(HumanSourceError, match="not there"):
        recompute_human(moved, root, load_g1())
    changed = tmp_path / "changed_poses.npz"
    shutil.copy(clip.row["source_file"], changed)
    changed.write_bytes(changed.read_bytes() + b"\0")
    with pytest.raises(HumanSourceError, match="changed"):
        recompute_human(dict(clip.row, source_file=str(changed)), root, load_g1())
