"""Mergeable statistics: Chan's moments equal the global computation, histograms add exactly, and
the stats table's version rows are the merge of their clips' rows."""

from __future__ import annotations

import numpy as np
import pyarrow.compute as pc
import pytest

from runlab.datasets import queries
from runlab.datasets.arrays import read_arrays
from runlab.datasets.histograms import BinSpec
from runlab.datasets.moments import Moments, merge_all
from runlab.datasets.stats import StatsError, clip_rows_of, merge_moments, version_row
from runlab.datasets.store import ClipStore
from runlab.datasets.store_config import load_store_config, store_config_from_raw
from runlab.datasets.synthetic import synthetic_batch

JOINTS = [f"j{i}_joint" for i in range(29)]


def test_chan_merge_equals_the_global_computation():
    rng = np.random.default_rng(0)
    parts = [
        rng.normal(loc=rng.normal(size=5) * 10, scale=rng.uniform(0.1, 5), size=(n, 5))
        for n in (1, 2, 17, 300, 4000, 3)
    ]
    merged = merge_all((Moments.of(p) for p in parts), 5)
    whole = np.concatenate(parts)
    assert merged.count == whole.shape[0]
    np.testing.assert_allclose(merged.mean, whole.mean(axis=0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(merged.variance, whole.var(axis=0), rtol=1e-10)
    # Order of merging does not matter beyond rounding; merging with an empty part is exact.
    other = merge_all((Moments.of(p) for p in reversed(parts)), 5)
    np.testing.assert_allclose(other.m2, merged.m2, rtol=1e-12)
    assert merged.merge(Moments.empty(5)) is merged


def test_histogram_counts_keep_out_of_range_values():
    spec = BinSpec(0.0, 1.0, 4)
    counts = spec.counts(np.array([-0.5, 0.0, 0.24, 0.25, 0.99, 1.0, 7.0]))
    assert counts.tolist() == [1, 2, 1, 0, 1, 2]  # [under, 4 bins, over]
    with pytest.raises(ValueError, match="finite"):
        spec.counts(np.array([np.nan]))


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> ClipStore:
    s = ClipStore(tmp_path_factory.mktemp("stats") / "store")
    specs = [
        dict(
            clip_id=f"c{i}",
            n=80 + 13 * i,
            speed=0.2 * i,
            yaw_rate=0.1 * (i - 3),
            seed=i,
            joint_names=JOINTS,
        )
        for i in range(8)
    ]
    frames, clips = synthetic_batch(specs)
    s.commit(frames, clips, [], {"stage": "test"})
    return s


def test_version_rows_are_exact_merges_of_clip_rows(store):
    stats = store.stats()
    clip_rows = clip_rows_of(stats)
    assert clip_rows.num_rows == 8
    row = version_row(stats, 0, "all")
    merged = merge_moments(clip_rows)
    np.testing.assert_allclose(row["feature_mean"], merged.mean, rtol=1e-12)
    arrays = read_arrays(store, 0, accepted_only=False)
    features = np.concatenate(
        [arrays.columns[c] for c in ("joint_pos", "joint_vel", "command")], axis=1
    ).astype(np.float64)
    np.testing.assert_allclose(row["feature_mean"], features.mean(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(row["feature_m2"]) / row["feature_count"],
        features.var(axis=0),
        rtol=1e-9,
        atol=1e-12,
    )
    cfg = load_store_config()
    cmd = arrays.columns["command"].astype(np.float64)
    assert row["hist_vx"] == cfg.bins["vx"].counts(cmd[:, 0]).tolist()
    speed = np.hypot(cmd[:, 0], cmd[:, 1])
    assert queries.histograms(store, 0, "all")["speed"].total == speed.size


def test_split_moments_merge_exactly(store):
    train = queries.moments(store, 0, split="train", accepted_only=False)
    arrays = read_arrays(store, 0, accepted_only=False)
    from runlab.datasets.splits import splits_of

    keep = splits_of(arrays.clips) == "train"
    rows = np.concatenate(
        [np.arange(arrays.offsets[i], arrays.offsets[i + 1]) for i in np.flatnonzero(keep)]
    )
    features = np.concatenate(
        [arrays.columns[c][rows] for c in ("joint_pos", "joint_vel", "command")], axis=1
    )
    assert train.count == rows.size
    np.testing.assert_allclose(
        train.mean, features.astype(np.float64).mean(axis=0), rtol=1e-9, atol=1e-12
    )
    assert len(queries.names_of_features(store)) == train.mean.size == 61


def test_other_bins_are_refused_not_mixed(store):
    raw = dict(load_store_config().raw)
    raw["histogram"] = {**raw["histogram"], "speed": {"lo": 0.0, "hi": 2.0, "bins": 8}}
    other = ClipStore(store.root, config=store_config_from_raw(raw))
    with pytest.raises(StatsError, match="bins"):
        queries.histograms(other, 0)


def test_a_bins_change_refreshes_clip_stats_on_the_next_commit(tmp_path):
    s = ClipStore(tmp_path / "store")
    frames, clips = synthetic_batch(
        [dict(clip_id=f"c{i}", n=60, seed=i, joint_names=JOINTS) for i in range(3)]
    )
    s.commit(frames, clips, [], {})
    raw = dict(load_store_config().raw)
    raw["histogram"] = {**raw["histogram"], "speed": {"lo": 0.0, "hi": 2.0, "bins": 8}}
    rebinned = ClipStore(s.root, config=store_config_from_raw(raw))
    f2, c2 = synthetic_batch([dict(clip_id="new", n=60, seed=9, joint_names=JOINTS)])
    rebinned.commit(f2, c2, [], {})
    from runlab.datasets.delta_log import commit_info, runlab_metadata

    stats_v = rebinned.version_info(1).stats_version
    meta = runlab_metadata(commit_info(rebinned.stats_uri, stats_v))
    assert meta["refreshed_stats"] == ["c0", "c1", "c2"]
    rows = clip_rows_of(rebinned.stats(1))
    assert set(rows["bins_hash"].to_pylist()) == {rebinned.config.bins_hash}
    assert len(queries.histograms(rebinned, 1, "all")["speed"].counts) == 8
    assert pc.sum(rows["n_frames"]).as_py() == 240
