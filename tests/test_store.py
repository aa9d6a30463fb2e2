"""The clip store: commits, versions and round-trips of the frames and clips tables."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from runlab.datasets.records import clips_table, frames_table, list_column
from runlab.datasets.schema import FRAME_VECTORS
from runlab.datasets.store import ClipStore, StoreError


def _columns(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    dims = {**FRAME_VECTORS, "body_pos": 42}
    return {name: rng.normal(size=(n, d)).astype(np.float32) for name, d in dims.items()}


def _row(clip_id: str, sha: str = "a" * 64) -> dict:
    return {
        "clip_id": clip_id, "status": "ok", "source_file": f"/x/{clip_id}.npz",
        "source_sha256": sha, "source_format": "amass-smplh", "mirror": False, "accepted": True,
        "retarget_config_hash": "c" * 64, "metrics": {"keypoint_error_mm": 1.5},
        "scale_fit": {"scales": {"root": 0.8}},
    }  # fmt: skip


def test_list_column_round_trips():
    values = np.arange(12, dtype=np.float32).reshape(4, 3)
    col = list_column(values)
    assert col.to_pylist()[2] == [6.0, 7.0, 8.0]


def test_commit_then_read_is_identical(tmp_path):
    store = ClipStore(tmp_path / "store")
    cols = _columns(30, 0)
    version = store.commit(frames_table("a", cols, 50.0), clips_table([_row("a")]), [], {"k": 1})
    assert version == 0
    frames = store.frames(0)
    joint = np.stack(frames["joint_pos"].to_numpy(zero_copy_only=False))
    np.testing.assert_array_equal(joint, cols["joint_pos"])
    clips = store.clips(0)
    assert clips["q_keypoint_error_mm"].to_pylist() == [1.5]
    assert store.version_info(0).metadata["k"] == 1


def test_replacing_a_clip_keeps_old_versions(tmp_path):
    store = ClipStore(tmp_path / "store")
    store.commit(frames_table("a", _columns(10, 0), 50.0), clips_table([_row("a")]), [], {})
    store.commit(frames_table("b", _columns(12, 1), 50.0), clips_table([_row("b")]), [], {})
    new_a = _columns(8, 2)
    v = store.commit(frames_table("a", new_a, 50.0), clips_table([_row("a", "b" * 64)]), ["a"], {})
    assert v == 2
    latest = store.frames(2)
    counts = dict(zip(*np.unique(latest["clip_id"].to_numpy(zero_copy_only=False),
                                 return_counts=True), strict=True))  # fmt: skip
    assert counts == {"a": 8, "b": 12}
    assert sorted(store.clips(2)["clip_id"].to_pylist()) == ["a", "b"]
    # Version 0 still holds the original clip, bit for bit.
    old = store.frames(0)
    assert old.num_rows == 10
    assert store.clips(0)["source_sha256"].to_pylist() == ["a" * 64]


def test_unknown_version_is_a_clear_error(tmp_path):
    store = ClipStore(tmp_path / "store")
    store.commit(frames_table("a", _columns(5, 0), 50.0), clips_table([_row("a")]), [], {})
    with pytest.raises(StoreError, match="no version 7"):
        store.frames(7)


def test_frames_schema_has_joint_vectors(tmp_path):
    table = frames_table("a", _columns(3, 0), 50.0)
    assert table.schema.field("joint_pos").type == pa.list_(pa.float32())
    assert table["t"].to_pylist() == [0.0, 0.02, 0.04]
