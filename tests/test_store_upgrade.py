"""A store written before a clips column existed: read with the column as null, upgraded at the
next commit in a version of its own, nothing already written changed."""

from __future__ import annotations

import pyarrow as pa
import pytest

import runlab.datasets.commit as commit_mod
import runlab.datasets.store as store_mod
import runlab.datasets.upgrade as upgrade_mod
from runlab.datasets import queries
from runlab.datasets.schema import CLIPS_SCHEMA
from runlab.datasets.store import ClipStore
from runlab.datasets.synthetic import synthetic_batch

JOINTS = [f"j{i}_joint" for i in range(29)]
NEW = ["q_zmp_inside_pct", "q_ankle_skate_cm_s"]  # columns the "older runlab" did not have
OLD_SCHEMA = pa.schema([f for f in CLIPS_SCHEMA if f.name not in NEW])


def _batch(prefix: str, k: int):
    specs = [dict(clip_id=f"{prefix}{i}", n=60, speed=0.5 + 0.1 * i, seed=i, joint_names=JOINTS)
             for i in range(k)]  # fmt: skip
    return synthetic_batch(specs)


@pytest.fixture
def old_store(tmp_path, monkeypatch) -> ClipStore:
    """A store committed by a runlab whose clips schema lacked ``NEW``."""
    with monkeypatch.context() as m:
        for mod in (commit_mod, store_mod, upgrade_mod):
            m.setattr(mod, "CLIPS_SCHEMA", OLD_SCHEMA)
        store = ClipStore(tmp_path / "store")
        frames, clips = _batch("old", 3)
        store.commit(frames, clips.select(OLD_SCHEMA.names), [], {"stage": "retarget"})
    return ClipStore(tmp_path / "store")


def test_an_old_version_reads_the_new_columns_as_null(old_store):
    clips = old_store.clips(0)
    assert clips.schema.names == CLIPS_SCHEMA.names
    assert all(clips[c].null_count == clips.num_rows for c in NEW)
    assert old_store.clips(0, columns=["clip_id", NEW[0]]).num_rows == 3


def test_the_next_commit_adds_the_columns_in_a_version_of_its_own(old_store):
    hash_before = queries.content_hash(old_store, 0)
    frames_before = old_store.frames(0).sort_by([("clip_id", "ascending"), ("frame", "ascending")])
    frames, clips = _batch("new", 2)
    clips = clips.set_column(
        clips.schema.get_field_index(NEW[0]), NEW[0], pa.array([55.0, 66.0], pa.float64())
    )
    version = old_store.commit(frames, clips, [], {"stage": "retarget"})
    assert version == 2  # 1 is the upgrade
    upgrade = old_store.version_info(1)
    assert upgrade.metadata["stage"] == "schema-upgrade"
    assert set(upgrade.metadata["added_columns"]) == set(NEW)
    assert upgrade.frames_version == old_store.version_info(0).frames_version
    assert queries.content_hash(old_store, 1) == hash_before  # the same data
    after = old_store.clips(2).to_pydict()
    by_id = dict(zip(after["clip_id"], after[NEW[0]], strict=True))
    assert by_id["new0"] == 55.0 and by_id["new1"] == 66.0
    assert by_id["old0"] is None  # stored before the column existed
    # nothing already written changed: version 0 still reads the same frames, and verifies
    same = old_store.frames(0).sort_by([("clip_id", "ascending"), ("frame", "ascending")])
    assert same.equals(frames_before)
    assert queries.content_hash(old_store, 0, recompute=True).ok
    assert queries.content_hash(old_store, 2, recompute=True).ok
    # and a current store is not upgraded again
    frames, clips = _batch("more", 1)
    assert old_store.commit(frames, clips, [], {"stage": "retarget"}) == 3
