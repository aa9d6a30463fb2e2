"""The same per-clip function through every backend: in-process, spawn pool, local Ray."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from runlab.config import config_hash, file_sha256
from runlab.paths import body_models_dir, fixtures_dir
from runlab.pipeline.retarget.backends import LocalBackend, ProcessPoolBackend, make_backend
from runlab.pipeline.retarget.clip_job import ClipJob, process_clip
from runlab.pipeline.retarget.config import load_retarget_config


def _jobs(small_data: Path, tmp_path: Path) -> list[ClipJob]:
    raw = load_retarget_config().raw
    (full,) = fixtures_dir(small_data).rglob("side_step_left_poses.npz")
    good = tmp_path / "side_step_left_poses.npz"
    with np.load(full) as npz:  # two seconds keep the test quick
        arrays = {k: npz[k] for k in npz.files}
    n = int(2 * arrays["mocap_framerate"])
    np.savez(
        good, **{k: v[:n] if k in ("poses", "trans", "dmpls") else v for k, v in arrays.items()}
    )
    bad = tmp_path / "bad_poses.npz"
    bad.write_bytes(b"not an archive")
    return [
        ClipJob(p, p.stem, file_sha256(p), "amass", raw, body_models_dir(small_data), True)
        for p in (good, bad)
    ]


def _check(outcomes) -> None:
    by_id = {o.clip_id: o for o in outcomes}
    assert by_id["side_step_left_poses"].error is None
    assert by_id["side_step_left_poses"].frames["joint_pos"].shape[1] == 29
    assert "bad_poses.npz" in by_id["bad_poses"].error
    assert by_id["bad_poses"].row["status"] == "failed"


def test_backends_agree_in_process_and_in_a_spawn_pool(small_data, tmp_path):
    jobs = _jobs(small_data, tmp_path)
    local = list(LocalBackend().map_unordered(process_clip, jobs))
    pooled = list(ProcessPoolBackend(2).map_unordered(process_clip, jobs))
    _check(local)
    _check(pooled)
    a = {o.clip_id: o for o in local}["side_step_left_poses"].frames["joint_pos"]
    b = {o.clip_id: o for o in pooled}["side_step_left_poses"].frames["joint_pos"]
    # The same function gives the same motion wherever it runs. Not bit for bit: CI once saw the
    # parent and a spawned worker differ by 1e-10 rad in the first frame, growing to 1e-8 rad by
    # the 100th (rounding in a different code path per process), so agreement is checked to
    # 1e-5 rad, far below any IK tolerance.
    np.testing.assert_allclose(a, b, rtol=0.0, atol=1e-5)


def test_retarget_config_hash_is_recorded(small_data, tmp_path):
    job = _jobs(small_data, tmp_path)[1]
    assert process_clip(job).row["retarget_config_hash"] == config_hash(job.config_raw)


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="runlab[ray] not installed")
def test_ray_backend_on_a_local_two_cpu_instance(small_data, tmp_path):
    import ray

    backend = make_backend("ray", workers=2)
    try:
        _check(list(backend.map_unordered(process_clip, _jobs(small_data, tmp_path))))
    finally:
        ray.shutdown()


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown backend"):
        make_backend("slurm")
