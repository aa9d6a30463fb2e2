"""One store commit: frames, then stats, then clips, each one Delta commit, under the writer lock.

Each table's new state is computed from the state the latest *store* version references (not the
table's own latest version), so the debris of a writer killed between its table commits is undone
by the next commit: files it added are removed, files it removed are added back. Data files are
written and hashed before the commit that references them; their sha256s go into that commit.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

import runlab
from runlab.config import load_toml
from runlab.datasets import delta_log
from runlab.datasets.errors import DataContractError, StoreError
from runlab.datasets.files import DataFile, write_files
from runlab.datasets.hashing import clip_hashes, version_hash
from runlab.datasets.replace import replace_rows
from runlab.datasets.schema import (
    CLIPS_SCHEMA,
    STATS_SCHEMA,
    TABLE_KEYS,
    field_names,
    named_frames_schema,
)
from runlab.datasets.stats import (
    FEATURE_COLUMNS,
    ClipStatsInput,
    clip_row,
    clip_rows_of,
    rows_table,
    version_rows,
)
from runlab.datasets.store import ClipStore, StoreVersion, git_commit, git_dirty
from runlab.datasets.upgrade import upgrade_clips_schema
from runlab.datasets.validate import check_frames, conform, frame_widths


def _default_names(new_clips: pa.Table) -> tuple[list[str], list[str]]:
    joint = next((j for j in new_clips["joint_names"].to_pylist() if j), None)
    if joint is None:
        from runlab.robot import load_g1

        joint = list(load_g1().joint_names)
    bodies = list(load_toml("robot/g1.toml")["key_bodies"])
    return list(joint), bodies


def _matrix(table: pa.Table, column: str, width: int) -> np.ndarray:
    flat = pc.list_flatten(table[column].combine_chunks()).to_numpy(zero_copy_only=False)
    return flat.reshape(-1, width)


class _Frames:
    """Validates, sorts, hashes and summarises frames batches while they stream to disk."""

    def __init__(self, schema: pa.Schema, widths: dict[str, int], allowed: set[str], config):
        self.schema, self.widths, self.allowed, self.config = schema, widths, allowed, config
        self.hashes: dict[str, str] = {}
        self.rows: dict[str, int] = {}
        self.stats_rows: list[dict[str, object]] = []

    def batches(self, batches: Iterable[pa.Table]) -> Iterator[pa.Table]:
        for batch in batches:
            if batch.num_rows == 0:
                continue
            table = conform(batch, self.schema, "new frames")
            table, ids, offsets = check_frames(table, self.widths)
            unknown = sorted(set(ids) - self.allowed)
            if unknown:
                raise DataContractError(f"frames of clips {unknown[:5]} have no row in new_clips")
            again = sorted(set(ids) & set(self.rows))
            if again:
                raise DataContractError(f"clips {again[:5]} appear in more than one frames batch")
            self.hashes.update(clip_hashes(table))
            self.rows.update(zip(ids, np.diff(offsets).tolist(), strict=True))
            self.stats_rows.extend(clip_stats_rows(table, ids, offsets, self.widths, self.config))
            yield table


def clip_stats_rows(
    table: pa.Table, ids: list[str], offsets: np.ndarray, widths: dict[str, int], config
) -> list[dict[str, object]]:
    mats = {c: _matrix(table, c, widths[c]) for c in FEATURE_COLUMNS}
    features = np.concatenate([mats[c] for c in FEATURE_COLUMNS], axis=1)
    rows = []
    for i, clip_id in enumerate(ids):
        s, e = int(offsets[i]), int(offsets[i + 1])
        rows.append(clip_row(ClipStatsInput(clip_id, mats["command"][s:e], features[s:e]), config))
    return rows


class _Commit:
    def __init__(self, store: ClipStore, metadata: dict[str, Any]):
        self.store = store
        self.config = store.config
        self.metadata = metadata
        self.base: StoreVersion | None = store.version_info() if store.exists() else None
        self.version = 0 if self.base is None else self.base.version + 1
        self.prefix = f"v{self.version:06d}"
        self.written: list[tuple[str, DataFile]] = []

    def _base_version(self, table: str) -> int | None:
        if self.base is None:
            return None
        v = {
            "frames": self.base.frames_version,
            "stats": self.base.stats_version,
            "clips": self.base.version,
        }[table]
        return v if v >= 0 else None

    def _write(self, table: str, batches: Iterable[pa.Table]) -> list[DataFile]:
        files = write_files(Path(self.store.uri(table)), batches, self.config.write, self.prefix)
        self.written.extend((table, f) for f in files)
        return files

    def discard_unreferenced(self, committed: set[str]) -> None:
        """After a failure: delete the files this commit wrote that no commit references."""
        for table, f in self.written:
            if table not in committed:
                (Path(self.store.uri(table)) / f.path).unlink(missing_ok=True)

    def commit_table(
        self,
        table: str,
        schema: pa.Schema,
        drop: set[str],
        new_files: list[DataFile],
        metadata: dict[str, Any],
    ) -> int:
        uri = self.store.uri(table)
        base_v = self._base_version(table)
        base_files = delta_log.active_files(uri, base_v)
        key = TABLE_KEYS[table]
        if key is None:
            raise StoreError(f"table {table!r} has no clip key: its rows are never replaced")
        repl = replace_rows(Path(uri), base_files, key, drop, self.config.write, self.prefix)
        self.written.extend((table, f) for f in repl.rewritten)
        added = [*new_files, *repl.rewritten]
        target = {p for p in base_files if p not in repl.removed} | {f.path for f in added}

        def plan(latest: int | None) -> delta_log.Transaction:
            latest_files = delta_log.active_files(uri, latest)
            removes = [
                latest_files[p].remove_action() for p in sorted(latest_files) if p not in target
            ]
            readds = [
                base_files[p].add_action()
                for p in sorted(base_files)
                if p in target and p not in latest_files
            ]
            start = -1 if base_v is None else base_v
            rolled_back = list(range(start + 1, latest + 1)) if latest is not None else []
            meta = {
                **metadata,
                "store_version": self.version,
                "files": {f.path: f.sha256 for f in added},
            }
            if rolled_back:
                meta["rolled_back"] = rolled_back
            return delta_log.Transaction([f.add_action() for f in added] + readds, removes, meta)

        latest = delta_log.latest_version(uri)
        if latest is not None:
            probe = plan(latest)
            if not probe.adds and not probe.removes:
                return latest  # the table already holds exactly the target state
        config = {
            "delta.logRetentionDuration": self.config.log_retention,
            "delta.deletedFileRetentionDuration": self.config.deleted_file_retention,
        }
        return delta_log.commit(uri, schema, plan, self.config.retry, configuration=config)


def _frames_schema(store: ClipStore, new_clips: pa.Table) -> pa.Schema:
    if delta_log.is_table(store.frames_uri):
        return store.frames_schema()
    return named_frames_schema(*_default_names(new_clips))


def _body_width(schema: pa.Schema) -> int:
    """Values per frame of ``body_pos`` (3 per key body), from the table's field metadata."""
    body = field_names(schema, "body_pos")
    if not body:
        raise StoreError("the frames table carries no body names in its metadata")
    return len(body)


def _fill_clips(new_clips: pa.Table, frames: _Frames) -> pa.Table:
    ids = new_clips["clip_id"].to_pylist()
    status = new_clips["status"].to_pylist()
    counts = new_clips["n_frames"].to_pylist()
    for cid, st, n in zip(ids, status, counts, strict=True):
        have = frames.rows.get(cid)
        if st == "ok" and have is None:
            raise DataContractError(
                f"clip {cid!r} has status 'ok' but no frames in this commit; a commit replaces a "
                "clip's frames together with its row"
            )
        if have is not None and n is not None and n != have:
            raise DataContractError(f"clip {cid!r}: n_frames is {n} but {have} frames were given")
    hashes = pa.array([frames.hashes.get(c) for c in ids], pa.string())
    n_frames = pa.array(
        [frames.rows.get(c, n) for c, n in zip(ids, counts, strict=True)], pa.int32()
    )
    out = new_clips.set_column(
        new_clips.schema.get_field_index("frames_sha256"),
        CLIPS_SCHEMA.field("frames_sha256"),
        hashes,
    )
    return out.set_column(
        out.schema.get_field_index("n_frames"), CLIPS_SCHEMA.field("n_frames"), n_frames
    )


def _without(table: pa.Table, drop: set[str]) -> pa.Table:
    if not drop or table.num_rows == 0:
        return table
    hit = pc.fill_null(pc.is_in(table["clip_id"], pa.array(sorted(drop), pa.string())), False)
    return table.filter(pc.invert(hit))


def store_counts(clips: pa.Table) -> dict[str, Any]:
    rows = clips.select(["status", "accepted", "mirror", "motion_class", "n_frames"]).to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    classes: dict[str, int] = {}
    for r in ok:
        classes[r["motion_class"] or "unclassified"] = (
            classes.get(r["motion_class"] or "unclassified", 0) + 1
        )
    return {
        "clips": len(rows),
        "ok": len(ok),
        "failed": len(rows) - len(ok),
        "accepted": sum(bool(r["accepted"]) for r in ok),
        "rejected": sum(not r["accepted"] for r in ok),
        "mirrored": sum(bool(r["mirror"]) for r in ok),
        "frames": int(sum(r["n_frames"] or 0 for r in ok)),
        "classes": dict(sorted(classes.items())),
    }


def _stale_stats(
    clips_after: pa.Table, clip_stats: pa.Table, bins_hash: str, exclude: set[str]
) -> list[str]:
    """Clips of the new version whose stats row is missing or binned differently."""
    have = dict(
        zip(clip_stats["clip_id"].to_pylist(), clip_stats["bins_hash"].to_pylist(), strict=True)
    )
    rows = clips_after.select(["clip_id", "frames_sha256"]).to_pylist()
    return sorted(
        r["clip_id"]
        for r in rows
        if r["frames_sha256"]
        and r["clip_id"] not in exclude
        and have.get(r["clip_id"]) != bins_hash
    )


def commit_version(
    store: ClipStore,
    new_frames: pa.Table | Iterable[pa.Table],
    new_clips: pa.Table,
    replaced_clip_ids: Iterable[str],
    metadata: dict[str, Any],
) -> int:
    new_clips = conform(new_clips, CLIPS_SCHEMA, "new clips")
    ids = new_clips["clip_id"].to_pylist()
    if len(set(ids)) != len(ids):
        dupes = sorted({c for c in ids if ids.count(c) > 1})
        raise DataContractError(f"new clips repeat clip ids {dupes[:5]}")
    drop = set(replaced_clip_ids) | set(ids)
    if not drop:
        raise StoreError("nothing to commit: no new clips and no clips to replace")
    batches = [new_frames] if isinstance(new_frames, pa.Table) else new_frames
    store.root.mkdir(parents=True, exist_ok=True)
    with store.lock():
        upgrade_clips_schema(store)  # a store from an older runlab gains the new columns first
        job = _Commit(store, metadata)
        committed: set[str] = set()
        try:
            return _run(job, store, batches, new_clips, set(ids), drop, committed)
        except BaseException:
            job.discard_unreferenced(committed)
            raise


def _run(
    job: _Commit,
    store: ClipStore,
    batches: Iterable[pa.Table],
    new_clips: pa.Table,
    ids: set[str],
    drop: set[str],
    committed: set[str],
) -> int:
    cfg = store.config
    schema = _frames_schema(store, new_clips)
    frames = _Frames(schema, frame_widths(_body_width(schema)), ids, cfg)
    frame_files = job._write("frames", frames.batches(batches))
    new_clips = _fill_clips(new_clips, frames)

    base_clips = store.clips(job.base.version) if job.base else CLIPS_SCHEMA.empty_table()
    clips_after = pa.concat_tables(
        [conform(_without(base_clips, drop), CLIPS_SCHEMA, "clips"), new_clips]
    )
    common = {"runlab_version": runlab.__version__, "base_version": job.base and job.base.version}
    frames_v = job.commit_table("frames", schema, drop, frame_files, common)
    committed.add("frames")

    base_stats = store.stats(job.base.version) if job.base else STATS_SCHEMA.empty_table()
    kept = _without(conform(clip_rows_of(base_stats), STATS_SCHEMA, "stats"), drop)
    stale = _stale_stats(clips_after, kept, cfg.bins_hash, ids)
    stats_rows = list(frames.stats_rows)
    if stale:
        stats_rows += _recompute_stats(store, job, stale, schema)
        kept = _without(kept, set(stale))
    clip_stats = pa.concat_tables([kept, rows_table(stats_rows)])
    stats_files = job._write(
        "stats", [rows_table(stats_rows + version_rows(clip_stats, clips_after, job.version, cfg))]
    )
    stats_v = job.commit_table(
        "stats", STATS_SCHEMA, drop | set(stale), stats_files, {**common, "refreshed_stats": stale}
    )
    committed.add("stats")

    clip_files = job._write("clips", [new_clips])
    meta = {
        **job.metadata,
        **common,
        "frames_version": frames_v,
        "stats_version": stats_v,
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),
        "content_hash": version_hash(
            zip(
                clips_after["clip_id"].to_pylist(),
                clips_after["frames_sha256"].to_pylist(),
                strict=True,
            )
        ),
        "store_counts": store_counts(clips_after),
        "replaced": sorted(drop - ids),
        "added_or_replaced": sorted(ids),
        "manifest": {
            "frames": {f.path: f.sha256 for f in frame_files},
            "stats": {f.path: f.sha256 for f in stats_files},
        },
    }
    version = job.commit_table("clips", CLIPS_SCHEMA, drop, clip_files, meta)
    committed.add("clips")
    return version


def _recompute_stats(
    store: ClipStore, job: _Commit, clip_ids: list[str], schema: pa.Schema
) -> list[dict[str, object]]:
    """Stats rows of kept clips whose rows are missing or use other bins (read their frames)."""
    from runlab.datasets.hashing import clip_boundaries, sort_frames

    if job.base is None:
        return []
    cols = ["clip_id", "frame", *FEATURE_COLUMNS]
    table = sort_frames(store.frames(job.base.version, columns=cols, clip_ids=clip_ids))
    ids, offsets = clip_boundaries(table["clip_id"])
    widths = frame_widths(_body_width(schema))
    return clip_stats_rows(table, ids, offsets, widths, store.config)
