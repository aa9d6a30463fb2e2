"""Readers for training: columnar arrays, fixed-length windows, splits by clip, speed-balanced
sampling (the rarest/commonest bin ratio must rise measurably)."""

from __future__ import annotations

import numpy as np
import pyarrow.compute as pc
import pytest
import torch
from torch.utils.data import DataLoader

from runlab.datasets.arrays import flatten_list_column, read_arrays
from runlab.datasets.sampler import SpeedBalancedSampler, sampler_for
from runlab.datasets.splits import SPLITS, split_of, unit_hash
from runlab.datasets.store import ClipStore
from runlab.datasets.store_config import load_store_config
from runlab.datasets.synthetic import synthetic_batch
from runlab.datasets.torch_dataset import WindowDataset, window_starts
from runlab.pipeline.curate.config import load_curate_config
from runlab.pipeline.curate.run import run_curate

JOINTS = [f"j{i}_joint" for i in range(29)]


def _specs() -> list[dict]:
    # Most clips walk at 0.8-1.4 m/s; few run fast: the imbalance RuN's sampler addresses.
    rng = np.random.default_rng(7)
    speeds = [*rng.uniform(0.8, 1.4, 24), 2.0, 2.4, 0.1]
    return [
        dict(
            clip_id=f"S{i % 5}/clip{i:02d}",
            n=int(rng.integers(60, 160)),
            speed=float(v),
            duty=0.38 if v > 1.9 else 0.62,
            cadence_spm=160 if v > 1.9 else 110,
            seed=i,
            joint_names=JOINTS,
        )
        for i, v in enumerate(speeds)
    ]


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> ClipStore:
    s = ClipStore(tmp_path_factory.mktemp("dataset") / "store")
    frames, clips = synthetic_batch(_specs())
    s.commit(frames, clips, [], {"stage": "retarget"})
    run_curate(s.root, load_curate_config())  # version 1: curated + mirrored
    return s


def test_read_arrays_matches_the_frames_table(store):
    arrays = read_arrays(store, 1, ("joint_pos", "command"))
    assert arrays.columns["joint_pos"].shape == (arrays.n_frames, 29)
    assert arrays.columns["joint_pos"].dtype == np.float32
    assert arrays.names["joint_pos"] == JOINTS and arrays.names["command"] == ["vx", "vy", "wz"]
    # Clips shorter than three steps are class "other" and rejected: take an accepted one.
    clip = next(c for c in arrays.clip_ids if not c.endswith("mirror"))
    i = arrays.clip_ids.index(clip)
    table = store.frames(1, clip_ids=[clip]).sort_by("frame")
    expected = np.stack(table["joint_pos"].to_numpy(zero_copy_only=False))
    np.testing.assert_array_equal(arrays.clip(i)["joint_pos"], expected)
    assert arrays.clips["clip_id"].to_pylist() == arrays.clip_ids
    assert arrays.lengths().tolist() == arrays.clips["n_frames"].to_pylist()
    assert arrays.torch("joint_pos").data_ptr() == arrays.columns["joint_pos"].ctypes.data
    only = read_arrays(store, 1, ("command",), include_mirrors=False)
    assert not any(cid.endswith("#mirror") for cid in only.clip_ids)
    assert only.n_clips * 2 == arrays.n_clips


def test_flatten_rejects_ragged_rows():
    import pyarrow as pa

    col = pa.array([[1.0, 2.0], [3.0]], pa.list_(pa.float32()))
    with pytest.raises(Exception, match=r"expected 2|different lengths"):
        flatten_list_column(col, 2)


def test_windows_never_cross_clips():
    starts, clips = window_starts(np.array([5, 2, 4]), np.array([0, 5, 7, 11]), 3, 1)
    assert starts.tolist() == [0, 1, 2, 7, 8] and clips.tolist() == [0, 0, 0, 2, 2]
    starts, _ = window_starts(np.array([10]), np.array([0, 10]), 4, 3)
    assert starts.tolist() == [0, 3, 6]


def test_window_dataset_items_batches_and_loader(store):
    ds = WindowDataset.from_store(store, 1, 16, stride=4)
    item = ds[5]
    assert item["motion"].shape == (16, 58) and item["command"].shape == (16, 3)
    s = int(item["start"])
    clip = int(item["clip"])
    assert ds.arrays.offsets[clip] <= s and s + 16 <= ds.arrays.offsets[clip + 1]
    batch = ds.batch([5, 0, len(ds) - 1])
    torch.testing.assert_close(batch["motion"][0], item["motion"])
    loader = DataLoader(ds, batch_size=8, shuffle=False)
    first = next(iter(loader))
    torch.testing.assert_close(first["motion"], ds.batch(range(8))["motion"])
    assert (
        ds.motion_names[0] == "joint_pos/j0_joint" and ds.motion_names[29] == "joint_vel/j0_joint"
    )


def test_splits_are_by_original_clip_and_cover_everything(store):
    parts = {name: WindowDataset.from_store(store, 1, 16, split=name) for name in SPLITS}
    whole = WindowDataset.from_store(store, 1, 16)
    assert sum(len(p) for p in parts.values()) == len(whole)
    seen: dict[str, str] = {}
    for name, part in parts.items():
        for c in np.unique(part.clips):
            cid = part.arrays.clip_ids[c]
            original = cid.removesuffix("#mirror")
            assert seen.setdefault(original, name) == name, f"{cid} split from its original"
    assert split_of("a#mirror", "a") == split_of("a")
    cfg = load_store_config().split
    u = np.array([unit_hash(f"clip{i}", cfg.salt) for i in range(20_000)])
    assert abs((u < 0.8).mean() - 0.8) < 0.01 and abs(((u >= 0.8) & (u < 0.9)).mean() - 0.1) < 0.01


def test_weighted_sampler_flattens_the_speed_histogram(store):
    ds = WindowDataset.from_store(store, 1, 16, split="train")
    sampler = sampler_for(ds, seed=3)
    report = sampler.report(n_draws=100_000)
    assert report.ratio_before < 0.1
    assert report.ratio_after_sampled > 5 * report.ratio_before
    # Flat, except where the weight cap (max_weight_ratio) binds.
    capped = min(1.0, report.ratio_before * report.max_weight_ratio)
    assert report.ratio_after_expected == pytest.approx(capped)
    assert report.ratio_after_sampled > 0.7 * capped
    # Rare bins get the larger weights.
    counts = np.array(report.item_counts)
    w = np.array(report.bin_weights)
    nz = counts > 0
    assert w[nz][np.argmin(counts[nz])] > w[nz][np.argmax(counts[nz])]
    assert report.as_dict()["n_draws"] == 100_000


def test_sampler_is_deterministic_and_resumes_exactly():
    values = np.concatenate([np.full(900, 1.0), np.full(100, 2.5)])
    spec = load_store_config().bins["speed"]
    a = SpeedBalancedSampler(values, spec, seed=11, num_samples=64)
    first = list(a)
    state = a.state_dict()
    second = list(a)
    b = SpeedBalancedSampler(values, spec, seed=11, num_samples=64)
    assert list(b) == first
    c = SpeedBalancedSampler(values, spec, seed=0, num_samples=64)
    c.load_state_dict(state)
    assert list(c) == second
    capped = SpeedBalancedSampler(values, spec, max_weight_ratio=3.0).report(10_000)
    assert capped.ratio_after_expected == pytest.approx(300 / 900)


def test_sampled_windows_feed_a_loader(store):
    ds = WindowDataset.from_store(store, 1, 8)
    sampler = sampler_for(ds, num_samples=32)
    batch = next(iter(DataLoader(ds, batch_size=32, sampler=sampler)))
    assert batch["motion"].shape == (32, 8, 58)
    assert pc.sum(store.clips(1)["n_frames"]).as_py() >= ds.arrays.n_frames
