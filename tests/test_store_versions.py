"""Store versions: time travel, tags, lineage metadata, content hashes, commit validation."""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest

from runlab.datasets import queries
from runlab.datasets.diff import diff_versions
from runlab.datasets.errors import DataContractError, StoreError
from runlab.datasets.records import clips_table, frames_table
from runlab.datasets.store import ClipStore
from runlab.datasets.synthetic import failed_row, synthetic_batch, synthetic_clip

JOINTS = [f"j{i}_joint" for i in range(29)]


def specs(prefix: str, k: int, n: int = 120, seed0: int = 0) -> list[dict]:
    return [
        dict(
            clip_id=f"{prefix}{i}",
            n=n + 7 * i,
            speed=0.5 + 0.4 * i,
            seed=seed0 + i,
            joint_names=JOINTS,
        )
        for i in range(k)
    ]


def _commit(store: ClipStore, prefix: str, k: int, seed0: int = 0, replaced=(), meta=None) -> int:
    frames, clips = synthetic_batch(specs(prefix, k, seed0=seed0))
    return store.commit(frames, clips, list(replaced), meta or {"stage": "test"})


@pytest.fixture
def store(tmp_path) -> ClipStore:
    return ClipStore(tmp_path / "store")


def test_version_zero_reads_back_bit_identical_after_later_commits(store):
    _commit(store, "a", 3)
    frames0 = store.frames(0)
    clips0 = store.clips(0)
    hash0 = store.version_info(0).metadata["content_hash"]
    _commit(store, "b", 2, seed0=10)
    _commit(store, "a", 2, seed0=20, replaced=["a2"])  # replaces a0, a1 and drops a2
    assert store.latest_version() == 2
    assert store.frames(0).equals(frames0)
    assert store.clips(0).equals(clips0)
    assert queries.content_hash(store, 0, recompute=True).recomputed == hash0
    assert sorted(store.clips(2)["clip_id"].to_pylist()) == ["a0", "a1", "b0", "b1"]


def test_commit_metadata_records_lineage(store):
    _commit(
        store,
        "a",
        2,
        meta={"stage": "retarget", "config_hash": "x" * 64, "input_sha256": {"a0": "1" * 64}},
    )
    meta = store.version_info(0).metadata
    for key in (
        "runlab_version",
        "git_commit",
        "frames_version",
        "stats_version",
        "content_hash",
        "store_counts",
        "manifest",
        "files",
    ):
        assert key in meta, key
    assert meta["config_hash"] == "x" * 64
    assert meta["input_sha256"] == {"a0": "1" * 64}
    assert meta["store_counts"]["clips"] == 2 and meta["store_counts"]["frames"] == 120 + 127
    assert len(meta["manifest"]["frames"]) == 1
    assert all(len(h) == 64 for h in meta["files"].values())


def test_joint_names_live_in_the_table_metadata(store):
    _commit(store, "a", 1)
    from runlab.datasets.schema import field_names

    schema = store.frames_schema()
    assert field_names(schema, "joint_pos") == JOINTS
    assert field_names(schema, "command") == ["vx", "vy", "wz"]
    assert len(field_names(schema, "body_pos")) == 42


def test_tags_resolve_move_only_with_force_and_keep_history(store):
    _commit(store, "a", 1)
    _commit(store, "b", 1, seed0=5)
    store.tag(0, "baseline", note="first")
    assert store.resolve("baseline") == 0
    assert store.frames("baseline").equals(store.frames(0))
    with pytest.raises(StoreError, match="already names version 0"):
        store.tag(1, "baseline")
    store.tag(1, "baseline", force=True)
    assert store.tags() == {"baseline": 1}
    assert [e.version for e in store.tag_history()] == [0, 1]
    store.untag("baseline")
    assert store.tags() == {}
    with pytest.raises(StoreError, match="no version or tag"):
        store.resolve("baseline")
    with pytest.raises(StoreError, match="bad tag name"):
        store.tag(0, "12")
    assert store.resolve(-1) == 1 and store.resolve("latest") == 1


def test_same_inputs_give_the_same_content_hash(tmp_path):
    hashes = []
    for name in ("one", "two"):
        s = ClipStore(tmp_path / name)
        # Same clips, committed in a different order and batching.
        if name == "one":
            _commit(s, "a", 3)
        else:
            frames, clips = synthetic_batch(specs("a", 3))
            order = [2, 0, 1]
            parts = [frames.filter(pa.compute.equal(frames["clip_id"], f"a{i}")) for i in order]
            s.commit(iter(parts), clips.take(order), [], {"stage": "test"})
        hashes.append(s.version_info().metadata["content_hash"])
        report = queries.content_hash(s, recompute=True)
        assert report.ok and report.clips_checked == 3
    assert hashes[0] == hashes[1]
    other = ClipStore(tmp_path / "three")
    _commit(other, "a", 3, seed0=1)
    assert other.version_info().metadata["content_hash"] != hashes[0]


def test_commit_refuses_rows_that_break_the_contract(store):
    cols, row = synthetic_clip("a", 50, joint_names=JOINTS)
    bad = dict(cols)
    bad["joint_pos"] = cols["joint_pos"].copy()
    bad["joint_pos"][7, 3] = np.nan
    with pytest.raises(DataContractError, match="clip 'a', frame 7: joint_pos is not finite"):
        store.commit(frames_table("a", bad, 50.0), clips_table([row]), [], {})
    short = dict(cols, joint_pos=cols["joint_pos"][:, :28])
    with pytest.raises(DataContractError, match="joint_pos has 28 values"):
        store.commit(frames_table("a", short, 50.0), clips_table([row]), [], {})
    with pytest.raises(DataContractError, match="no frames in this commit"):
        store.commit(frames_table("b", cols, 50.0).slice(0, 0), clips_table([row]), [], {})
    gap = frames_table("a", cols, 50.0)
    gap = pa.concat_tables([gap.slice(0, 10), gap.slice(11)])
    with pytest.raises(DataContractError, match="without gaps"):
        store.commit(gap, clips_table([row]), [], {})
    with pytest.raises(DataContractError, match="n_frames is 50 but 40"):
        store.commit(
            frames_table("a", {k: v[:40] for k, v in cols.items()}, 50.0),
            clips_table([row]),
            [],
            {},
        )
    # Nothing was committed and no data file was left behind.
    assert not store.exists()
    assert list((store.root / "frames").glob("*.parquet")) == []


def test_failed_clips_are_stored_without_frames(store):
    frames, clips = synthetic_batch(specs("a", 1))
    clips = pa.concat_tables([clips, clips_table([failed_row("bad")])])
    store.commit(frames, clips, [], {})
    rows = {r["clip_id"]: r for r in store.clips().to_pylist()}
    assert rows["bad"]["frames_sha256"] is None and rows["bad"]["error"] == "IK diverged"
    assert set(store.frames()["clip_id"].to_pylist()) == {"a0"}


def test_diff_explains_added_removed_and_changed(store):
    _commit(store, "a", 3)
    frames, rows = [], []
    for spec in [*specs("a", 2, seed0=50), dict(clip_id="z", n=60, joint_names=JOINTS)]:
        cols, row = synthetic_clip(spec.pop("clip_id"), spec.pop("n"), **spec)
        row["retarget_config_hash"] = "d" * 64  # a0, a1: new data under a new config
        frames.append(frames_table(row["clip_id"], cols, 50.0))
        rows.append(row)
    store.commit(
        pa.concat_tables(frames),
        clips_table(rows),
        ["a2"],
        {"stage": "retarget", "config_hash": "d" * 64},
    )
    d = diff_versions(store, 0, 1)
    assert d["added"] == ["z"] and d["removed"] == ["a2"]
    assert [c["clip_id"] for c in d["changed"]] == ["a0", "a1"]
    assert {"frames", "retarget_config_hash", "source_sha256"} <= set(d["changed"][0]["fields"])
    text = "\n".join(d["explanation"])
    assert "+1 clips added" in text and "-1 clips removed" in text and "~2 clips changed" in text
    json.dumps(d)  # plain data for --json


def test_unknown_version_and_missing_store_are_clear(tmp_path):
    empty = ClipStore(tmp_path / "nothing")
    with pytest.raises(StoreError, match="no clip store"):
        empty.version_info()
    assert empty.clips().num_rows == 0


def test_polars_scan_reads_a_version(store):
    import polars as pl

    _commit(store, "a", 3)
    _commit(store, "b", 1, seed0=9)
    per_clip = (
        store.scan("frames", 0).group_by("clip_id").agg(pl.len().alias("n")).sort("clip_id")
    ).collect()
    assert per_clip["clip_id"].to_list() == ["a0", "a1", "a2"]
    assert per_clip["n"].to_list() == [120, 127, 134]
    assert store.scan("clips").collect().height == 4
