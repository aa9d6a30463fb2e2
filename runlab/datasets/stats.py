"""The ``stats`` table: velocity histograms and feature moments per clip and per version.

Clip rows are computed once, when a clip's frames are committed. Version rows are the exact merge
of a version's clip rows for three subsets, so "before and after filtering and mirroring" are
three rows of one version, and any other selection (a split, a class) merges the same way.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from runlab.datasets.histograms import Histogram
from runlab.datasets.moments import Moments
from runlab.datasets.schema import HISTOGRAMS, STATS_SCHEMA
from runlab.datasets.store_config import StoreConfig

FEATURE_COLUMNS: tuple[str, ...] = ("joint_pos", "joint_vel", "command")

# Version-row subsets: every usable original clip, the accepted originals, and the accepted clips
# plus their mirrored copies (what training sees).
SUBSETS: tuple[str, ...] = ("all", "accepted", "accepted+mirrored")


class StatsError(ValueError):
    """Statistics that cannot be merged (different bins) or are missing."""


@dataclass(frozen=True)
class ClipStatsInput:
    """One clip's frames as arrays: command (T, 3) and features (T, D)."""

    clip_id: str
    command: np.ndarray
    features: np.ndarray


def velocity_values(command: np.ndarray) -> dict[str, np.ndarray]:
    vx, vy, wz = (command[:, i].astype(np.float64) for i in range(3))
    return {"vx": vx, "vy": vy, "wz": wz, "speed": np.hypot(vx, vy)}


def clip_row(item: ClipStatsInput, config: StoreConfig) -> dict[str, object]:
    values = velocity_values(item.command)
    m = Moments.of(item.features)
    return {
        "scope": "clip",
        "clip_id": item.clip_id,
        "store_version": None,
        "subset": None,
        "n_clips": 1,
        "n_frames": int(item.command.shape[0]),
        "bins_hash": config.bins_hash,
        **{f"hist_{h}": config.bins[h].counts(values[h]).tolist() for h in HISTOGRAMS},
        "feature_count": m.count,
        "feature_mean": m.mean.tolist(),
        "feature_m2": m.m2.tolist(),
    }


def rows_table(rows: Sequence[Mapping[str, object]]) -> pa.Table:
    return pa.Table.from_pylist([dict(r) for r in rows], schema=STATS_SCHEMA)


def _matrix(table: pa.Table, column: str) -> np.ndarray:
    """A List column of equal-width rows as an (N, W) array, with no per-row Python."""
    col = table[column].combine_chunks()
    n = len(col)
    flat = pc.list_flatten(col).to_numpy(zero_copy_only=False)
    if n == 0:
        return flat.reshape(0, 0)
    if flat.size % n:
        raise StatsError(f"stats column {column} has rows of different widths")
    return flat.reshape(n, flat.size // n)


def merge_moments(table: pa.Table) -> Moments:
    """Exact merge of every row's (count, mean, M2): Chan's update in closed form."""
    counts = table["feature_count"].to_numpy().astype(np.float64)
    if counts.size == 0 or counts.sum() == 0:
        width = _matrix(table, "feature_mean").shape[1] if table.num_rows else 0
        return Moments.empty(width)
    means = _matrix(table, "feature_mean")
    m2 = _matrix(table, "feature_m2")
    n = counts.sum()
    mean = (counts[:, None] * means).sum(axis=0) / n
    total_m2 = m2.sum(axis=0) + (counts[:, None] * (means - mean) ** 2).sum(axis=0)
    return Moments(int(n), mean, total_m2)


def merge_rows(table: pa.Table, config: StoreConfig) -> dict[str, object]:
    """Counts summed and moments merged over ``table``'s rows (all with the current bins)."""
    hashes = set(table["bins_hash"].to_pylist())
    if hashes - {config.bins_hash}:
        raise StatsError(
            f"stats rows use bins {sorted(hashes - {config.bins_hash})}, not the current "
            f"{config.bins_hash[:12]}: recompute them (any commit refreshes stale clip stats)"
        )
    hists = {}
    for h in HISTOGRAMS:
        width = config.bins[h].bins + 2
        mat = _matrix(table, f"hist_{h}") if table.num_rows else np.zeros((0, width), np.int64)
        hists[f"hist_{h}"] = mat.sum(axis=0).astype(np.int64).tolist() if mat.size else [0] * width
    m = merge_moments(table)
    return {
        "n_clips": int(pc.sum(table["n_clips"]).as_py() or 0) if table.num_rows else 0,
        "n_frames": int(pc.sum(table["n_frames"]).as_py() or 0) if table.num_rows else 0,
        "bins_hash": config.bins_hash,
        **hists,
        "feature_count": m.count,
        "feature_mean": m.mean.tolist(),
        "feature_m2": m.m2.tolist(),
    }


def subset_clip_ids(clips: pa.Table) -> dict[str, set[str]]:
    """Clip ids of each version subset (only clips that have frames)."""
    rows = clips.select(["clip_id", "status", "mirror", "accepted", "frames_sha256"]).to_pylist()
    usable = [r for r in rows if r["status"] == "ok" and r["frames_sha256"]]
    return {
        "all": {r["clip_id"] for r in usable if not r["mirror"]},
        "accepted": {r["clip_id"] for r in usable if r["accepted"] and not r["mirror"]},
        "accepted+mirrored": {r["clip_id"] for r in usable if r["accepted"]},
    }


def version_rows(
    clip_stats: pa.Table, clips: pa.Table, version: int, config: StoreConfig
) -> list[dict[str, object]]:
    """The three subset rows of ``version`` from its clips' stats rows."""
    rows = []
    for subset, ids in subset_clip_ids(clips).items():
        picked = clip_stats.filter(
            pc.is_in(clip_stats["clip_id"], pa.array(sorted(ids), pa.string()))
        )
        rows.append(
            {
                "scope": "version",
                "clip_id": None,
                "store_version": version,
                "subset": subset,
                **merge_rows(picked, config),
            }
        )
    return rows


def clip_rows_of(stats: pa.Table) -> pa.Table:
    return stats.filter(pc.equal(stats["scope"], "clip"))


def version_row(stats: pa.Table, version: int, subset: str) -> dict[str, object]:
    if subset not in SUBSETS:
        raise StatsError(f"unknown subset {subset!r}; known: {', '.join(SUBSETS)}")
    mask = pc.and_(pc.equal(stats["store_version"], version), pc.equal(stats["subset"], subset))
    picked = stats.filter(pc.fill_null(mask, False)).to_pylist()
    if not picked:
        raise StatsError(f"no stats for version {version}, subset {subset!r}")
    return picked[0]


def histograms_of(row: Mapping[str, object], config: StoreConfig) -> dict[str, Histogram]:
    if row["bins_hash"] != config.bins_hash:
        raise StatsError(
            f"these stats were binned with bins {str(row['bins_hash'])[:12]}, but "
            f"assets/store.toml now defines {config.bins_hash[:12]}"
        )
    return {
        h: Histogram.from_stored(h, config.bins[h], np.asarray(row[f"hist_{h}"]))
        for h in HISTOGRAMS
    }


def moments_of(row: Mapping[str, Any]) -> Moments:  # a stats row, as pyarrow gives it
    return Moments(
        int(row["feature_count"]),
        np.asarray(row["feature_mean"], np.float64),
        np.asarray(row["feature_m2"], np.float64),
    )


def feature_names(joint_names: Sequence[str]) -> list[str]:
    return (
        [f"joint_pos/{n}" for n in joint_names]
        + [f"joint_vel/{n}" for n in joint_names]
        + ["command/vx", "command/vy", "command/wz"]
    )
