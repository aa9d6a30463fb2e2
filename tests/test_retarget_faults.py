"""Retarget runs under faults: batched commits, kill -9, Ctrl-C, dead workers, unwritable stores,
and the skip key (body-model files, --retry-failed)."""

from __future__ import annotations

import os
import pickle
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from runlab.datasets.errors import StoreError
from runlab.datasets.store import ClipStore
from runlab.datasets.writable import check_store_writable
from runlab.pipeline.retarget.backends import ProcessPoolBackend
from runlab.pipeline.retarget.batch import BatchFailed, run_retarget
from runlab.pipeline.retarget.config import load_retarget_config

REPO = Path(__file__).resolve().parents[1]


def _short_clips(small_data: Path, out: Path, names: list[str], seconds: float = 1.0) -> Path:
    """Fixture clips cut to ``seconds`` (fast IK), in one subject folder."""
    out.mkdir(parents=True)
    for name in names:
        (clip,) = (small_data / "fixtures").rglob(f"{name}_poses.npz")
        with np.load(clip) as npz:
            arrays = {k: npz[k] for k in npz.files}
        n = int(float(arrays["mocap_framerate"]) * seconds)
        cut = {k: v[:n] if k in ("poses", "trans", "dmpls") else v for k, v in arrays.items()}
        np.savez(out / f"{name}_poses.npz", **cut)
    return out.parent


NAMES = ["side_step_left", "walk_1p3", "run_3p0", "turn_left_walk"]


def _ok_clips(store: ClipStore) -> set[str]:
    rows = store.clips().to_pylist()
    return {r["clip_id"] for r in rows if r["status"] == "ok"}


# -- the pool --


def _double_or_die(x: int) -> int:
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.05)
    return 2 * x


def test_a_dead_worker_fails_its_job_not_the_others():
    backend = ProcessPoolBackend(2)
    results = list(backend.map_unordered(_double_or_die, range(6), lambda j, why: ("lost", j)))
    assert sorted(r for r in results if not isinstance(r, tuple)) == [0, 2, 4, 8, 10]
    assert [r for r in results if isinstance(r, tuple)] == [("lost", 3)]


_ORPHAN_SCRIPT = """
import os, sys, time
from runlab.pipeline.retarget.backends import ProcessPoolBackend
from tests.test_retarget_faults import _record_pid_and_sleep
for _ in ProcessPoolBackend(2).map_unordered(_record_pid_and_sleep, [sys.argv[1]] * 2):
    pass
"""


def _record_pid_and_sleep(folder: str) -> None:
    Path(folder, f"{os.getpid()}.pid").write_text("")
    time.sleep(120)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "zombie" in status.read_text())


def test_workers_exit_when_the_parent_is_killed(tmp_path):
    parent = subprocess.Popen([sys.executable, "-c", _ORPHAN_SCRIPT, str(tmp_path)], cwd=REPO)
    deadline = time.monotonic() + 60
    while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    workers = [int(p.stem) for p in tmp_path.glob("*.pid")]
    assert len(workers) == 2
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers)


# -- batches, kill -9 and Ctrl-C --


def _retarget_cmd(source: Path, data: Path, store: Path) -> list[str]:
    return [
        sys.executable, "workflow.py", "retarget", "--data", str(data), "--source", str(source),
        "--store", str(store), "--commit-every", "1",
    ]  # fmt: skip


def _wait_for_commits(store: Path, proc: subprocess.Popen, count: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if store.exists() and (ClipStore(store).latest_version() or -1) + 1 >= count:
            return
        time.sleep(0.2)
    raise AssertionError(f"no {count} commits within {timeout} s (rc {proc.poll()})")


@pytest.mark.parametrize("how", ["kill -9", "Ctrl-C"])
def test_an_interrupted_run_keeps_its_committed_batches_and_the_rerun_finishes(
    tmp_path, small_data, how
):
    source = _short_clips(small_data, tmp_path / "src" / "S01", NAMES)
    data = tmp_path / "data"
    data.mkdir()
    (data / "body_models").symlink_to(small_data / "body_models")
    store = tmp_path / "store"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    # A shell runs background jobs with SIGINT ignored, and Python keeps an ignored SIGINT: give
    # the run the default disposition a terminal's Ctrl-C meets, wherever the tests were started.
    proc = subprocess.Popen(
        _retarget_cmd(source, data, store), cwd=REPO, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    _wait_for_commits(store, proc, 1, timeout=240)
    proc.send_signal(signal.SIGKILL if how == "kill -9" else signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    kept = _ok_clips(ClipStore(store))
    assert kept and proc.returncode != 0
    if how == "Ctrl-C":
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1 and "interrupted:" in lines[0] and "run the same command" in lines[0]
    rerun = subprocess.run(
        [*_retarget_cmd(source, data, store), "--json", str(tmp_path / "s.json")],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert rerun.returncode == 0, rerun.stderr
    import json

    counts = json.loads((tmp_path / "s.json").read_text())["counts"]
    assert counts["up_to_date"] >= len(kept)
    assert counts["retargeted"] + counts["up_to_date"] == len(NAMES)
    assert _ok_clips(ClipStore(store)) == {f"S01/{n}" for n in NAMES}


def test_a_run_commits_in_batches(tmp_path, small_data):
    source = _short_clips(small_data, tmp_path / "src" / "S01", NAMES[:3], seconds=0.6)
    store = tmp_path / "store"
    config = load_retarget_config()
    models = small_data / "body_models"
    summary = run_retarget(source, store, config, models, True, progress=False, commit_every=2)
    assert summary["counts"]["commits"] == 2 and summary["counts"]["retargeted"] == 3
    assert ClipStore(store).latest_version() == 1  # versions 0 and 1, one per batch


# -- before any work --


def test_a_store_that_cannot_be_written_is_refused_before_any_work(tmp_path):
    data = tmp_path / "data"
    blocker = tmp_path / "store"
    blocker.write_text("not a folder")
    started = time.monotonic()
    run = subprocess.run(
        [sys.executable, "workflow.py", "retarget", "--data", str(data), "--store", str(blocker)],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode != 0
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "is a file, not a folder" in lines[0], run.stderr
    assert not (data / "fixtures").exists()  # refused before the fixtures stage ran
    assert time.monotonic() - started < 60
    with pytest.raises(StoreError, match=r"MiB free on its disk"):
        check_store_writable(tmp_path / "new_store", min_free_mb=1e15)


# -- the skip key --


def _standing_csv(path: Path) -> None:
    from runlab.pipeline.sources.formats import write_robot_motion
    from runlab.pipeline.sources.robot_motion import RobotMotion
    from runlab.robot import load_g1

    g1 = load_g1()
    q = g1.default_qpos("default")
    n = 40
    motion = RobotMotion(
        Path("standing"), "test", 50.0, np.tile(q[:3], (n, 1)), np.tile(q[3:7], (n, 1)),
        np.tile(q[7:], (n, 1)), g1.joint_names,
    )  # fmt: skip
    write_robot_motion(motion, path)


def test_a_failed_clip_is_retried_when_the_body_models_change_or_when_asked(tmp_path, small_data):
    source = tmp_path / "source"
    _short_clips(small_data, source / "S01", ["walk_1p3"], seconds=0.6)
    with (source / "broken.pkl").open("wb") as f:  # an implausible rate: fails on every try
        pickle.dump({"fps": 1e6, "root_pos": np.zeros((4, 3)), "root_rot": np.tile(
            [0.0, 0.0, 0.0, 1.0], (4, 1)), "dof_pos": np.zeros((4, 29))}, f)  # fmt: skip
    _standing_csv(source / "standing.csv")
    models = tmp_path / "models"
    (models / "smplh").mkdir(parents=True)  # no model files yet
    config = load_retarget_config()
    store = tmp_path / "store"

    def retarget(**kw):
        return run_retarget(source, store, config, models, False, progress=False, **kw)

    first = retarget()
    errors = {f["clip_id"]: f["error"] for f in first["failed"]}
    assert set(errors) == {"S01/walk_1p3", "broken"} and "no SMPLH" in errors["S01/walk_1p3"]
    assert first["counts"]["retargeted"] == 1  # standing.csv
    assert retarget()["counts"]["up_to_date"] == 3  # failed clips are not retried by default

    for f in (small_data / "body_models" / "smplh").iterdir():
        shutil.copy(f, models / "smplh" / f.name)
    third = retarget()  # the model files are part of the human clip's skip key
    assert third["counts"]["retargeted"] == 1 and third["counts"]["up_to_date"] == 2
    assert "S01/walk_1p3" in _ok_clips(ClipStore(store))

    before = ClipStore(store).latest_version()
    with pytest.raises(BatchFailed, match=r"every clip failed \(1 of 1\).*broken"):
        retarget(retry_failed=True)  # tried again; it fails again, so nothing is committed
    assert ClipStore(store).latest_version() == before
