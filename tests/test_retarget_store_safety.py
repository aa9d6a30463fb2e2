"""A retarget run never makes the store worse: a failure for a clip the latest version holds good
is reported and the good row stays; a run in which every clip fails commits nothing and stops."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from runlab.datasets.store import ClipStore
from runlab.paths import body_models_dir
from runlab.pipeline.retarget.batch import BatchFailed, run_retarget
from runlab.pipeline.retarget.config import load_retarget_config


def _short_clip(small_data: Path, to: Path) -> None:
    (clip,) = (small_data / "fixtures").rglob("side_step_left_poses.npz")
    with np.load(clip) as npz:
        arrays = {k: npz[k] for k in npz.files}
    n = int(arrays["mocap_framerate"])  # one second keeps the test quick
    np.savez(to, **{k: v[:n] if k in ("poses", "trans", "dmpls") else v for k, v in arrays.items()})


def _rows(store: ClipStore) -> dict[str, dict]:
    rows = store.clips().select(["clip_id", "status", "source_sha256"]).to_pylist()
    return {r["clip_id"]: r for r in rows}


def test_a_failure_never_replaces_a_good_clip_and_an_all_failed_run_commits_nothing(
    tmp_path, small_data
):
    src, store_root = tmp_path / "src", tmp_path / "store"
    src.mkdir()
    _short_clip(small_data, src / "a_poses.npz")
    models, config = body_models_dir(small_data), load_retarget_config()

    def retarget() -> dict:
        return run_retarget(src, store_root, config, models, True, progress=False)

    assert retarget()["counts"]["retargeted"] == 1
    store = ClipStore(store_root)
    good = _rows(store)["a"]
    assert good["status"] == "ok" and store.latest_version() == 0

    # The good clip's file goes bad (a new sha256: it is retargeted again) and a new clip comes.
    shutil.copy(src / "a_poses.npz", src / "b_poses.npz")
    (src / "a_poses.npz").write_bytes(b"not an archive any more")
    summary = retarget()
    assert summary["counts"]["retargeted"] == 1 and summary["counts"]["kept_good"] == 1
    assert [k["clip_id"] for k in summary["kept_good"]] == ["a"]
    assert summary["counts"]["failed"] == 0  # nothing failed that is stored as failed
    assert store.latest_version() == 1
    rows = _rows(store)
    assert rows["a"] == good  # the good row stays, as it was
    assert rows["b"]["status"] == "ok"

    # Now every clip of the run fails (b is up to date; a fails again): nothing is committed.
    with pytest.raises(BatchFailed, match=r"every clip failed \(1 of 1\).*first: a: "):
        retarget()
    assert store.latest_version() == 1
    assert _rows(store)["a"] == good


def test_a_batch_of_only_new_failing_clips_stops_without_a_commit(tmp_path, small_data):
    src, store_root = tmp_path / "src", tmp_path / "store"
    src.mkdir()
    (src / "broken_poses.npz").write_bytes(b"not an archive")
    config = load_retarget_config()
    with pytest.raises(BatchFailed, match="nothing was stored"):
        run_retarget(src, store_root, config, body_models_dir(small_data), True, progress=False)
    assert not ClipStore(store_root).exists()


def test_the_stage_exits_non_zero_with_one_line_when_every_clip_fails(tmp_path, small_data):
    import os
    import subprocess
    import sys

    src, data = tmp_path / "src", tmp_path / "data"
    src.mkdir()
    data.mkdir()
    (src / "broken_poses.npz").write_bytes(b"not an archive")
    (data / "body_models").symlink_to(small_data / "body_models")
    env = {**os.environ, "RUNLAB_DATA": str(data)}
    repo = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, str(repo / "workflow.py"), "retarget", "--source", str(src)],
        capture_output=True, text=True, env=env, cwd=data, timeout=300,
    )  # fmt: skip
    assert out.returncode != 0
    assert out.stderr.startswith("retarget: every clip failed (1 of 1), nothing was stored; ")
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    assert not (data / "store").exists() and not (data / "summaries" / "retarget.json").exists()
