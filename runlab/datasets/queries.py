"""Questions asked of one store version: its histograms, its feature statistics (of any subset or
split, merged exactly from per-clip rows), its content hash, and whether its files are intact."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, overload

import pyarrow as pa
import pyarrow.compute as pc

from runlab.datasets import delta_log, integrity
from runlab.datasets.arrays import select_clips
from runlab.datasets.hashing import clip_hashes, sort_frames, version_hash
from runlab.datasets.histograms import Histogram
from runlab.datasets.moments import Moments
from runlab.datasets.splits import check_split, splits_of
from runlab.datasets.stats import (
    SUBSETS,
    clip_rows_of,
    feature_names,
    histograms_of,
    merge_moments,
    version_row,
)
from runlab.datasets.store import ClipStore


def histograms(
    store: ClipStore, version: int | str | None = None, subset: str = "accepted+mirrored"
) -> dict[str, Histogram]:
    v = store.resolve(version)
    return histograms_of(version_row(store.stats(v), v, subset), store.config)


def all_histograms(
    store: ClipStore, version: int | str | None = None
) -> dict[str, dict[str, Histogram]]:
    """subset -> histogram name -> Histogram, for the three subsets of a version."""
    v = store.resolve(version)
    stats = store.stats(v)
    return {s: histograms_of(version_row(stats, v, s), store.config) for s in SUBSETS}


def moments(
    store: ClipStore,
    version: int | str | None = None,
    *,
    split: str | Iterable[str] | None = None,
    clip_ids: Iterable[str] | None = None,
    accepted_only: bool = True,
    include_mirrors: bool = True,
) -> Moments:
    """Exact mean and variance of the features (``feature_names``) over the chosen clips."""
    v = store.resolve(version)
    clips = select_clips(store.clips(v), accepted_only=accepted_only, include_mirrors=True)
    names = check_split(split if split is None or isinstance(split, str) else tuple(split))
    if names is not None:  # membership over the whole population, as the readers decide it
        clips = clips.filter(pa.array([s in names for s in splits_of(clips, store.config.split)]))
    clips = select_clips(
        clips, accepted_only=accepted_only, include_mirrors=include_mirrors, clip_ids=clip_ids
    )
    rows = clip_rows_of(store.stats(v))
    picked = rows.filter(pc.is_in(rows["clip_id"], clips["clip_id"].combine_chunks()))
    return merge_moments(picked)


def names_of_features(store: ClipStore) -> list[str]:
    from runlab.datasets.schema import field_names

    return feature_names(field_names(store.frames_schema(), "joint_pos") or [])


@dataclass
class HashReport:
    version: int
    recorded: str | None
    recomputed: str
    clips_checked: int
    mismatched_clips: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.recorded == self.recomputed and not self.mismatched_clips


@overload
def content_hash(
    store: ClipStore, version: int | str | None = None, recompute: Literal[False] = False
) -> str | None: ...


@overload
def content_hash(
    store: ClipStore, version: int | str | None = None, *, recompute: Literal[True]
) -> HashReport: ...


def content_hash(
    store: ClipStore, version: int | str | None = None, recompute: bool = False
) -> HashReport | str | None:
    """The recorded content hash of a version (None if none was recorded), or (``recompute``) a
    report comparing it with one recomputed from the frames themselves."""
    info = store.version_info(version)
    recorded = info.metadata.get("content_hash")
    if not recompute:
        return recorded
    clips = store.clips(info.version).select(["clip_id", "frames_sha256"]).to_pylist()
    stored = {r["clip_id"]: r["frames_sha256"] for r in clips}
    frames = sort_frames(store.frames(info.version))
    actual = clip_hashes(frames) if frames.num_rows else {}
    bad = sorted(c for c in set(stored) | set(actual) if (stored.get(c) or None) != actual.get(c))
    return HashReport(info.version, recorded, version_hash(actual), len(actual), bad)


@dataclass
class VerifyReport:
    versions: list[int]
    checks: list[integrity.FileCheck]
    untracked: dict[str, list[str]]

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def failures(self) -> list[integrity.FileCheck]:
        return [c for c in self.checks if not c.ok]

    def as_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "versions": self.versions,
            "files_checked": len(self.checks),
            "failures": [c.describe() for c in self.failures()],
            "unrecorded": [f"{c.table}/{c.path}" for c in self.checks if c.status == "unrecorded"],
            "untracked": self.untracked,
        }


def verify(store: ClipStore, versions: Iterable[int | str] | None = None) -> VerifyReport:
    """Re-hash every file the given versions (default: all) read, with no cache."""
    latest = store._require()
    chosen = sorted({store.resolve(v) for v in versions} if versions else range(latest + 1))
    seen: dict[tuple[str, str], integrity.FileCheck] = {}
    for v in chosen:
        info = store.version_info(v)
        for table, tv in (
            ("frames", info.frames_version),
            ("stats", info.stats_version),
            ("clips", info.version),
        ):
            if tv < 0:
                continue
            uri = store.uri(table)
            recorded = store.recorded_hashes(table)
            for path, active in delta_log.active_files(uri, tv).items():
                if (table, path) not in seen:
                    seen[(table, path)] = integrity.check_file(
                        table,
                        Path(uri),
                        active,
                        recorded.get(path),
                        use_cache=False,
                    )
    return VerifyReport(
        chosen, sorted(seen.values(), key=lambda c: (c.table, c.path)), untracked_files(store)
    )


def untracked_files(store: ClipStore) -> dict[str, list[str]]:
    """Per table, the data files no commit references or recorded: what a writer killed
    between writing its files and committing them leaves behind."""
    out = {}
    for table in ("frames", "stats", "clips", "tags"):
        uri = store.uri(table)
        latest_t = delta_log.latest_version(uri)
        referenced = set(delta_log.active_files(uri, latest_t)) if latest_t is not None else set()
        found = integrity.untracked_files(uri, store.recorded_hashes(table), referenced)
        if found:
            out[table] = found
    return out


def clean(store: ClipStore, dry_run: bool = False) -> dict[str, Any]:
    """Delete the untracked files (under the store's writer lock, so no commit is in flight);
    no version reads them, so every version stays as it was."""
    store._require()
    with store.lock():
        found = untracked_files(store)
        paths = [Path(store.uri(t)) / name for t, names in found.items() for name in names]
        size = sum(p.stat().st_size for p in paths)
        if not dry_run:
            for path in paths:
                path.unlink()
    return {"removed": found, "files": len(paths), "bytes": size, "dry_run": dry_run}
