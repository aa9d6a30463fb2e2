"""The versioned clip store: Delta Lake tables ``frames``, ``stats``, ``clips`` (+ ``tags``).

A store version is a version of the ``clips`` table. One store commit writes ``frames``, then
``stats``, then ``clips`` (one Delta commit each, under the store's writer lock); the clips commit
records which frames and stats versions belong to it, so a writer killed between the three leaves
the previous store version intact and readable, and the next commit undoes the debris.
Old versions are never rewritten: reading version N gives the same bytes forever.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
from deltalake import DeltaTable

from runlab.datasets import delta_log, integrity, tags
from runlab.datasets.errors import DataContractError, IntegrityError, StoreError
from runlab.datasets.lock import StoreLock
from runlab.datasets.schema import CLIPS_SCHEMA, FRAMES_SCHEMA, STATS_SCHEMA
from runlab.datasets.store_config import StoreConfig, load_store_config
from runlab.datasets.tags import TagEvent  # by name: the method ``tags`` hides the module here
from runlab.paths import REPO_ROOT

__all__ = ["ClipStore", "DataContractError", "IntegrityError", "StoreError", "StoreVersion"]

EMPTY = {"frames": FRAMES_SCHEMA, "stats": STATS_SCHEMA, "clips": CLIPS_SCHEMA}


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(REPO_ROOT), *args],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def git_commit() -> str | None:
    return _git("rev-parse", "HEAD") or None


def git_dirty() -> bool | None:
    status = _git("status", "--porcelain", "--untracked-files=no")
    return None if status is None else bool(status)


@dataclass(frozen=True)
class StoreVersion:
    version: int
    frames_version: int
    metadata: dict[str, Any]
    stats_version: int = -1
    timestamp_ms: int = 0

    @property
    def created_at(self) -> str:
        return datetime.fromtimestamp(self.timestamp_ms / 1000, UTC).isoformat(timespec="seconds")


class ClipStore:
    """A clip store folder. Reads never lock; writes take the store's writer lock."""

    def __init__(
        self, root: str | Path, config: StoreConfig | None = None, verify: bool | None = None
    ):
        self.root = Path(root)
        self.config = config or load_store_config()
        self.verify_on_read = self.config.verify_on_read if verify is None else verify
        self._recorded: dict[str, dict[str, str]] = {}
        self._known_latest = -1  # versions never change, so numbers up to this need no lookup
        self._frames_schema: pa.Schema | None = None

    # --- locations -------------------------------------------------------------------------------

    def uri(self, table: str) -> str:
        return str(self.root / table)

    @property
    def frames_uri(self) -> str:
        return self.uri("frames")

    @property
    def clips_uri(self) -> str:
        return self.uri("clips")

    @property
    def stats_uri(self) -> str:
        return self.uri("stats")

    @property
    def tags_uri(self) -> str:
        return self.uri("tags")

    def lock(self) -> StoreLock:
        return StoreLock(self.root, self.config.retry.lock_timeout_s)

    # --- versions --------------------------------------------------------------------------------

    def exists(self) -> bool:
        return delta_log.is_table(self.clips_uri)

    def latest_version(self) -> int | None:
        latest = delta_log.latest_version(self.clips_uri) if self.exists() else None
        if latest is not None:
            self._known_latest = max(self._known_latest, latest)
        return latest

    def _require(self) -> int:
        latest = self.latest_version()
        if latest is None:
            raise StoreError(
                f"no clip store at {self.root} (run `python workflow.py retarget` to make one)"
            )
        return latest

    def resolve(self, version: int | str | None = None) -> int:
        """A version number from a number (negative counts back from the latest: -1 is the
        latest), ``"latest"``, ``None`` (latest) or a tag name."""
        text = "latest" if version is None else str(version).strip()
        if text.isdigit() and int(text) <= self._known_latest:
            return int(text)
        latest = self._require()
        if text == "latest":
            return latest
        if text.lstrip("-").isdigit():
            v = int(text)
            v = latest + 1 + v if v < 0 else v
            if not 0 <= v <= latest:
                raise StoreError(f"{self.root}: no version {text} (latest is {latest})")
            return v
        named = self.tags()
        if text in named:
            return named[text]
        known = ", ".join(sorted(named)) or "none"
        raise StoreError(f"{self.root}: no version or tag {text!r} (tags: {known})")

    def version_info(self, version: int | str | None = None) -> StoreVersion:
        v = self.resolve(version)
        info = delta_log.commit_info(self.clips_uri, v)
        meta = delta_log.runlab_metadata(info)
        return StoreVersion(
            version=v,
            frames_version=int(meta.get("frames_version", -1)),
            metadata=meta,
            stats_version=int(meta.get("stats_version", -1)),
            timestamp_ms=int(info.get("timestamp", 0)),
        )

    def versions(self) -> list[StoreVersion]:
        latest = self.latest_version()
        return [] if latest is None else [self.version_info(v) for v in range(latest + 1)]

    # --- reads -----------------------------------------------------------------------------------

    def _table_version(self, table: str, info: StoreVersion) -> int:
        return {"clips": info.version, "frames": info.frames_version, "stats": info.stats_version}[
            table
        ]

    def recorded_hashes(self, table: str, needed: Iterable[str] | None = None) -> dict[str, str]:
        """path -> sha256 of every file the table's commits recorded; re-read from the log only
        when a ``needed`` path is not known yet (recorded hashes never change)."""
        cached = self._recorded.get(table)
        if cached is None or needed is None or any(p not in cached for p in needed):
            cached = self._recorded[table] = delta_log.recorded_hashes(self.uri(table))
        return cached

    def dataset(
        self, table: str, version: int | str | None = None, dictionary: Iterable[str] = ()
    ) -> ds.Dataset | None:
        """The pyarrow dataset of one table as of a store version (None if it has no data yet),
        its files checked against their recorded sha256 when ``verify_on_read``. Columns named
        in ``dictionary`` are read dictionary-encoded (cheap grouping by clip)."""
        info = self.version_info(version)
        tv = self._table_version(table, info)
        if tv < 0:
            return None
        uri = self.uri(table)
        delta = DeltaTable(uri, version=tv)
        if self.verify_on_read:
            files = delta_log.active_files(uri, tv, delta)
            recorded = self.recorded_hashes(table, files)
            checks = integrity.check_files(table, uri, files, recorded)
            integrity.raise_on_failure(checks, f"{self.root} version {info.version}, table {table}")
        options = ds.ParquetReadOptions(dictionary_columns=set(dictionary)) if dictionary else None
        return delta.to_pyarrow_dataset(parquet_read_options=options)

    def _read(
        self,
        table: str,
        version: int | str | None,
        columns: list[str] | None,
        clip_ids: Iterable[str] | None,
    ) -> pa.Table:
        data = self.dataset(table, version)
        if data is None:
            empty = EMPTY[table].empty_table()
            return empty.select(columns) if columns else empty
        return self._to_table(data, columns, clip_ids)

    @staticmethod
    def _to_table(
        data: ds.Dataset, columns: list[str] | None, clip_ids: Iterable[str] | None
    ) -> pa.Table:
        filt = None
        if clip_ids is not None:
            filt = pc.field("clip_id").isin(pa.array(sorted(set(clip_ids)), pa.string()))
        return data.to_table(columns=columns, filter=filt)

    def clips(
        self,
        version: int | str | None = None,
        columns: list[str] | None = None,
        clip_ids: Iterable[str] | None = None,
    ) -> pa.Table:
        """The clips rows of a version, with every column of ``CLIPS_SCHEMA`` (or ``columns``):
        a version written before a column existed reads it as null."""
        want = list(columns) if columns is not None else CLIPS_SCHEMA.names
        unknown = [c for c in want if c not in CLIPS_SCHEMA.names]
        if unknown:
            raise StoreError(f"unknown clips columns {unknown}")
        if not self.exists():
            return CLIPS_SCHEMA.empty_table().select(want)
        data = self.dataset("clips", version)
        if data is None:
            return CLIPS_SCHEMA.empty_table().select(want)
        present = set(data.schema.names)
        table = self._to_table(data, [c for c in want if c in present], clip_ids)
        for name in want:
            if name not in present:
                field = CLIPS_SCHEMA.field(name)
                table = table.append_column(field, pa.nulls(table.num_rows, field.type))
        return table.select(want)

    def frames(
        self,
        version: int | str | None = None,
        columns: list[str] | None = None,
        clip_ids: Iterable[str] | None = None,
    ) -> pa.Table:
        return self._read("frames", version, columns, clip_ids)

    def stats(self, version: int | str | None = None) -> pa.Table:
        return self._read("stats", version, None, None)

    def scan(self, table: str = "frames", version: int | str | None = None):
        """A polars LazyFrame over one table as of a store version (files integrity-checked
        like every read), for analysis that should not load whole columns."""
        import polars as pl

        data = self.dataset(table, version)
        if data is None:
            return pl.DataFrame(EMPTY[table].empty_table()).lazy()
        return pl.scan_pyarrow_dataset(data)

    def frames_schema(self) -> pa.Schema:
        """The frames table's schema, with joint and body names in its field metadata."""
        if self._frames_schema is None:
            if not delta_log.is_table(self.frames_uri):
                raise StoreError(f"{self.root}: no frames table yet")
            self._frames_schema = pa.schema(DeltaTable(self.frames_uri).schema().to_arrow())
        return self._frames_schema

    # --- writes ----------------------------------------------------------------------------------

    def commit(
        self,
        new_frames: pa.Table | Iterable[pa.Table],
        new_clips: pa.Table,
        replaced_clip_ids: Iterable[str],
        metadata: dict[str, Any],
    ) -> int:
        """Replace the rows of ``replaced_clip_ids`` (and of every clip in ``new_clips``) and add
        the new ones, as one store version. ``new_frames`` is a table or an iterable of tables
        (each holding whole clips) so that large commits stream. Returns the new version."""
        from runlab.datasets.commit import commit_version

        return commit_version(self, new_frames, new_clips, replaced_clip_ids, metadata)

    # --- tags ------------------------------------------------------------------------------------

    def tags(self) -> dict[str, int]:
        return tags.current(self.tags_uri)

    def tag_history(self) -> list[TagEvent]:
        return tags.history(self.tags_uri)

    def tag(
        self, version: int | str, name: str, *, force: bool = False, note: str | None = None
    ) -> TagEvent:
        """Name a version. An existing tag moves only with ``force`` (the move is recorded)."""
        tags.check_name(name)
        with self.lock():
            v = self.resolve(version)
            current = self.tags().get(name)
            if current is not None and current != v and not force:
                raise StoreError(
                    f"tag {name!r} already names version {current}; use force to move it"
                )
            if current == v:
                return next(e for e in reversed(self.tag_history()) if e.name == name)
            return tags.write_event(self.tags_uri, name, v, note, self.config)

    def untag(self, name: str) -> TagEvent:
        with self.lock():
            if name not in self.tags():
                raise StoreError(f"no tag {name!r}")
            return tags.write_event(self.tags_uri, name, None, "deleted", self.config)


def clip_ids_with(table: pa.Table, column: str, value: Any) -> list[str]:
    mask = pc.equal(table[column], value)
    return table.filter(mask)["clip_id"].to_pylist()
