"""Reliability of the store: writers killed with SIGKILL mid-commit (real subprocesses), four
concurrent writers (spawned processes), and corrupted data files caught by their sha256."""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import subprocess
import sys
import textwrap
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from runlab.datasets import queries
from runlab.datasets.errors import IntegrityError
from runlab.datasets.store import ClipStore
from runlab.datasets.synthetic import synthetic_batch

JOINTS = [f"j{i}_joint" for i in range(29)]


def specs(prefix: str, k: int, n: int, seed0: int = 0) -> list[dict]:
    return [
        dict(
            clip_id=f"{prefix}{i:03d}",
            n=n,
            speed=0.3 + 0.1 * (i % 20),
            seed=seed0 + i,
            joint_names=JOINTS,
        )
        for i in range(k)
    ]


def commit(root: Path, prefix: str, k: int, n: int, seed0: int = 0, meta=None) -> int:
    frames, clips = synthetic_batch(specs(prefix, k, n, seed0))
    return ClipStore(root).commit(frames, clips, [], meta or {"stage": "test"})


CHILD = textwrap.dedent(
    """
    import os, signal, sys
    from pathlib import Path
    sys.path.insert(0, {tests!r})
    import test_store_reliability as t
    from runlab.datasets import commit, files

    mode = {mode!r}
    if mode == "after_frames":
        original = commit._Commit.commit_table
        def commit_table(self, table, *args, **kwargs):
            version = original(self, table, *args, **kwargs)
            if table == "frames":
                os.kill(os.getpid(), signal.SIGKILL)
            return version
        commit._Commit.commit_table = commit_table
    elif mode == "during_write":
        class Dying(files.pq.ParquetWriter):
            def write_table(self, table, row_group_size=None):
                super().write_table(table.slice(0, row_group_size), row_group_size=row_group_size)
                os.kill(os.getpid(), signal.SIGKILL)
        files.pq.ParquetWriter = Dying
    t.commit(Path({root!r}), "big", 40, 2_000, seed0=100)
    """
)


def run_child(root: Path, mode: str) -> int:
    script = CHILD.format(tests=str(Path(__file__).parent), mode=mode, root=str(root))
    proc = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ},
    )
    return proc.returncode


def assert_no_duplicates(store: ClipStore) -> None:
    clips = store.clips()
    ids = clips["clip_id"].to_pylist()
    assert len(ids) == len(set(ids))
    counts = Counter(store.frames(columns=["clip_id"])["clip_id"].to_pylist())
    expected = dict(zip(ids, clips["n_frames"].to_pylist(), strict=True))
    assert counts == expected


@pytest.mark.parametrize("mode", ["after_frames", "during_write"])
def test_sigkill_mid_commit_keeps_previous_version_and_next_run_completes(tmp_path, mode):
    root = tmp_path / "store"
    commit(root, "small", 3, 100)
    before = ClipStore(root).frames(0)
    assert run_child(root, mode) == -signal.SIGKILL
    store = ClipStore(root)
    assert store.latest_version() == 0
    assert store.frames(0).equals(before)
    assert queries.content_hash(store, 0, recompute=True).ok
    # The next run (the same work again) completes, with no duplicated clips or frames.
    assert commit(root, "big", 40, 2_000, seed0=100) == 1
    assert_no_duplicates(store)
    assert store.clips(1).num_rows == 43
    assert queries.verify(store).ok
    if mode == "after_frames":
        frames_meta = store.version_info(1).frames_version
        from runlab.datasets.delta_log import commit_info, runlab_metadata

        meta = runlab_metadata(commit_info(store.frames_uri, frames_meta))
        assert meta["rolled_back"] == [1]  # the killed writer's frames commit was undone
    else:
        debris = queries.verify(store).untracked["frames"]  # its half-written file is reported
        assert debris
        hash_before = queries.content_hash(store, 1, recompute=True)
        dry = _store_cli(root, "clean", "--dry-run", "--json")
        assert dry["files"] == len(debris) and (root / "frames" / debris[0]).exists()
        done = _store_cli(root, "clean", "--json")
        assert done["removed"] == {"frames": debris} and not (root / "frames" / debris[0]).exists()
        assert not queries.verify(store).untracked and queries.verify(store).ok
        assert queries.content_hash(store, 1, recompute=True) == hash_before


def _store_cli(root: Path, *args: str) -> dict:
    import json
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "runlab", "--store", str(root), "store", *args],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _writer(root: str, writer: int, commits: int) -> None:
    for i in range(commits):
        commit(
            Path(root),
            f"w{writer}c{i}-",
            2,
            60,
            seed0=1000 * writer + 10 * i,
            meta={"stage": "test", "writer": writer, "index": i},
        )


def test_four_concurrent_writers_lose_no_commit(tmp_path):
    root = tmp_path / "store"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(str(root), w, 2)) for w in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    store = ClipStore(root)
    assert store.latest_version() == 7
    seen = {(v.metadata["writer"], v.metadata["index"]) for v in store.versions()}
    assert seen == {(w, i) for w in range(4) for i in range(2)}
    assert store.clips().num_rows == 16
    assert_no_duplicates(store)
    assert queries.content_hash(store, recompute=True).ok


def _flip_byte(path: Path) -> None:
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    return st


def test_a_corrupted_data_file_is_detected_by_its_hash(tmp_path):
    root = tmp_path / "store"
    commit(root, "a", 3, 200)
    store = ClipStore(root)
    store.frames(0)  # verified once and cached for this process
    victim = next((root / "frames").glob("*.parquet"))
    st = _flip_byte(victim)
    with pytest.raises(IntegrityError, match=r"sha256 .* does not match the recorded"):
        ClipStore(root).frames(0)
    # Bit rot that keeps size and mtime escapes this process's read cache, never `verify`.
    os.utime(victim, ns=(st.st_atime_ns, st.st_mtime_ns))
    report = queries.verify(store)
    assert not report.ok
    assert [f.path for f in report.failures()] == [victim.name]
    assert ClipStore(root, verify=False).clips(0).num_rows == 3  # clips files are intact


def test_a_missing_data_file_is_reported(tmp_path):
    root = tmp_path / "store"
    commit(root, "a", 2, 50)
    next((root / "frames").glob("*.parquet")).unlink()
    with pytest.raises(IntegrityError, match="file missing"):
        ClipStore(root).frames(0)


def test_reads_do_not_wait_for_a_writer(tmp_path):
    root = tmp_path / "store"
    commit(root, "a", 2, 50)
    store = ClipStore(root)
    with store.lock():  # a writer holding the lock
        assert store.frames(0).num_rows == 100
        np.testing.assert_array_equal(store.clips(0)["n_frames"].to_numpy(), [50, 50])


def test_a_conflicting_concurrent_commit_is_replanned_and_retried(tmp_path):
    import pyarrow as pa
    from deltalake import DeltaTable

    from runlab.datasets import delta_log
    from runlab.datasets.files import write_files
    from runlab.datasets.store_config import load_store_config

    cfg = load_store_config()
    uri = tmp_path / "table"
    data = pa.table({"clip_id": ["a"]})
    files = write_files(uri, [data], cfg.write, "t")
    delta_log.commit(
        uri,
        data.schema,
        lambda _: delta_log.Transaction([f.add_action() for f in files]),
        cfg.retry,
    )
    victim = delta_log.active_files(uri, 0)[files[0].path]
    planned: list[int | None] = []

    def plan(latest: int | None) -> delta_log.Transaction:
        planned.append(latest)
        if len(planned) == 1:  # another writer removes the same file after we planned
            other = DeltaTable(str(uri))
            other.create_write_transaction(
                [victim.remove_action()], mode="append", schema=other.schema()
            )
        live = delta_log.active_files(uri, latest)
        return delta_log.Transaction(
            removes=[f.remove_action() for f in live.values()], metadata={"attempt": len(planned)}
        )

    version = delta_log.commit(uri, data.schema, plan, cfg.retry)
    assert planned == [0, 1] and version == 2
    assert delta_log.runlab_metadata(delta_log.commit_info(uri, 2))["attempt"] == 2
