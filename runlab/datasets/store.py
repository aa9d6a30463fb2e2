"""The versioned clip store: Delta Lake tables ``frames`` and ``clips`` under one folder.

A store version is a version of the ``clips`` table. Each pipeline run writes ``frames`` first and
then ``clips``, one Delta commit each; the clips commit records which frames version belongs to it,
so a run interrupted between the two leaves the previous store version intact and readable.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
from deltalake import CommitProperties, DeltaTable, write_deltalake

import runlab
from runlab.datasets.schema import CLIPS_SCHEMA, FRAMES_SCHEMA
from runlab.paths import REPO_ROOT


class StoreError(RuntimeError):
    """The store is missing, inconsistent, or asked for a version it does not have."""


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


@dataclass(frozen=True)
class StoreVersion:
    version: int
    frames_version: int
    metadata: dict[str, Any]


class ClipStore:
    def __init__(self, root: str | Path):
        self.root = Path(root)

    @property
    def frames_uri(self) -> str:
        return str(self.root / "frames")

    @property
    def clips_uri(self) -> str:
        return str(self.root / "clips")

    def exists(self) -> bool:
        return DeltaTable.is_deltatable(self.clips_uri)

    def latest_version(self) -> int | None:
        return DeltaTable(self.clips_uri).version() if self.exists() else None

    def version_info(self, version: int | None = None) -> StoreVersion:
        if not self.exists():
            raise StoreError(f"no clip store at {self.root}")
        table = DeltaTable(self.clips_uri)
        latest = table.version()
        v = latest if version is None else int(version)
        if not 0 <= v <= latest:
            raise StoreError(f"{self.root}: no version {v} (latest is {latest})")
        for entry in table.history():
            if entry.get("version") == v:
                meta = {k: entry[k] for k in entry if k.startswith("runlab.")}
                frames_v = int(meta.get("runlab.frames_version", -1))
                parsed = {k[len("runlab.") :]: _parse(val) for k, val in meta.items()}
                return StoreVersion(v, frames_v, parsed)
        raise StoreError(f"{self.root}: version {v} has no commit entry")

    def clips(self, version: int | None = None) -> pa.Table:
        if not self.exists():
            return CLIPS_SCHEMA.empty_table()
        table = DeltaTable(self.clips_uri)
        if version is not None:
            table.load_as_version(int(version))
        return table.to_pyarrow_dataset().to_table()

    def frames(self, version: int | None = None, columns: list[str] | None = None) -> pa.Table:
        info = self.version_info(version)
        if info.frames_version < 0:
            return FRAMES_SCHEMA.empty_table()
        table = DeltaTable(self.frames_uri)
        table.load_as_version(info.frames_version)
        return table.to_pyarrow_dataset().to_table(columns=columns)

    def commit(
        self,
        new_frames: pa.Table,
        new_clips: pa.Table,
        replaced_clip_ids: list[str],
        metadata: dict[str, Any],
    ) -> int:
        """Replace the rows of ``replaced_clip_ids`` and add the new ones: one commit per table.

        Returns the new store version.
        """
        self.root.mkdir(parents=True, exist_ok=True)
        # Delta's replace-where requires every new row to match the predicate, so it names the
        # new clip ids as well as the replaced ones.
        ids = set(replaced_clip_ids) | set(new_clips["clip_id"].to_pylist())
        predicate = _in_predicate(sorted(ids))
        frames_version = self._write(self.frames_uri, new_frames, predicate, metadata)
        meta = {
            **metadata,
            "frames_version": frames_version,
            "runlab_version": runlab.__version__,
            "git_commit": git_commit(),
        }
        self._write(self.clips_uri, new_clips, predicate, meta)
        return DeltaTable(self.clips_uri).version()

    @staticmethod
    def _write(uri: str, data: pa.Table, predicate: str | None, metadata: dict[str, Any]) -> int:
        props = CommitProperties(
            custom_metadata={f"runlab.{k}": _dump(v) for k, v in metadata.items()}
        )
        if not DeltaTable.is_deltatable(uri):
            write_deltalake(uri, data, mode="error", commit_properties=props)
        elif predicate:
            write_deltalake(uri, data, mode="overwrite", predicate=predicate,
                            commit_properties=props)  # fmt: skip
        else:
            write_deltalake(uri, data, mode="append", commit_properties=props)
        return DeltaTable(uri).version()


def _in_predicate(clip_ids: list[str]) -> str | None:
    if not clip_ids:
        return None
    quoted = ", ".join("'" + c.replace("'", "''") + "'" for c in sorted(set(clip_ids)))
    return f"clip_id IN ({quoted})"


def _dump(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


def _parse(value: Any) -> Any:
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def clip_ids_with(table: pa.Table, column: str, value: Any) -> list[str]:
    mask = pc.equal(table[column], value)
    return table.filter(mask)["clip_id"].to_pylist()
