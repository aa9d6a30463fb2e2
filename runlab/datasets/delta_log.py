"""Low-level Delta table access: active files at a version, commit metadata, commits with retries.

runlab writes its own data files (``files.py``) and commits them with
``DeltaTable.create_write_transaction``, so every commit is a plain Delta commit that any Delta
reader understands, and it carries the sha256 of each file it adds under ``runlab.files``.
"""

from __future__ import annotations

import json
import random
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
from deltalake import CommitProperties, DeltaTable
from deltalake.exceptions import CommitFailedError, DeltaError
from deltalake.schema import Schema as DeltaSchema
from deltalake.transaction import AddAction, RemoveAction, create_table_with_add_actions

from runlab.datasets.store_config import RetryPolicy

META_PREFIX = "runlab."


class CommitConflictError(RuntimeError):
    """A commit kept conflicting with concurrent commits after every retry."""


@dataclass(frozen=True)
class ActiveFile:
    path: str
    size: int
    modification_time: int
    stats: str

    def add_action(self) -> AddAction:
        return AddAction(self.path, self.size, {}, self.modification_time, True, self.stats)

    def remove_action(self) -> RemoveAction:
        return RemoveAction(self.path, True, int(time.time() * 1000), self.size, {})


@dataclass
class Transaction:
    """What one commit does to one table: files added and removed, and the commit metadata."""

    adds: list[AddAction] = field(default_factory=list)
    removes: list[RemoveAction] = field(default_factory=list)
    metadata: dict[str, Any] = field(default_factory=dict)


def is_table(uri: str | Path) -> bool:
    return DeltaTable.is_deltatable(str(uri))


def latest_version(uri: str | Path) -> int | None:
    return DeltaTable(str(uri)).version() if is_table(uri) else None


def _stats_json(row: Mapping[str, Any]) -> str:
    mins = {k[4:]: v for k, v in row.items() if k.startswith("min.") and v is not None}
    maxs = {k[4:]: v for k, v in row.items() if k.startswith("max.") and v is not None}
    nulls = {k[11:]: v for k, v in row.items() if k.startswith("null_count.") and v is not None}
    out = {
        "numRecords": row["num_records"],
        "minValues": mins,
        "maxValues": maxs,
        "nullCount": nulls,
    }
    return json.dumps(out, sort_keys=True, default=str)


def active_files(
    uri: str | Path, version: int | None, table: DeltaTable | None = None
) -> dict[str, ActiveFile]:
    """The data files of ``uri`` at ``version`` (empty when the table or version is absent);
    ``table`` is that version already loaded, if the caller has it."""
    if table is None:
        if version is None or version < 0 or not is_table(uri):
            return {}
        table = DeltaTable(str(uri), version=version)
    rows = pa.table(table.get_add_actions(flatten=True)).to_pylist()
    return {
        r["path"]: ActiveFile(
            r["path"], int(r["size_bytes"]), int(r["modification_time"]), _stats_json(r)
        )
        for r in rows
    }


def file_min_max(active: ActiveFile, column: str) -> tuple[Any, Any]:
    stats = json.loads(active.stats) if active.stats else {}
    return stats.get("minValues", {}).get(column), stats.get("maxValues", {}).get(column)


def _parse(value: Any) -> Any:
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def commit_info(uri: str | Path, version: int) -> dict[str, Any]:
    """The commitInfo of one version, read from its log entry (O(1) in the number of versions)."""
    log = Path(uri) / "_delta_log" / f"{version:020d}.json"
    if log.is_file():
        for line in log.read_text().splitlines():
            entry = json.loads(line)
            if "commitInfo" in entry:
                return {**entry["commitInfo"], "version": version}
    table = DeltaTable(str(uri))
    for entry in table.history(limit=max(table.version() - version + 1, 1)):
        if entry.get("version") == version:
            return dict(entry)
    raise KeyError(f"{uri}: no commit entry for version {version}")


def runlab_metadata(info: Mapping[str, Any]) -> dict[str, Any]:
    """The ``runlab.*`` keys of a commitInfo, prefix stripped and JSON values parsed."""
    return {k[len(META_PREFIX) :]: _parse(v) for k, v in info.items() if k.startswith(META_PREFIX)}


def recorded_hashes(uri: str | Path) -> dict[str, str]:
    """path -> sha256 for every file any commit of the table recorded (all versions)."""
    if not is_table(uri):
        return {}
    out: dict[str, str] = {}
    for entry in DeltaTable(str(uri)).history():
        files = _parse(entry.get(f"{META_PREFIX}files"))
        if isinstance(files, dict):
            out.update(files)
    return out


def _dump(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


def _properties(metadata: Mapping[str, Any], attempts: int) -> CommitProperties:
    custom = {f"{META_PREFIX}{k}": _dump(v) for k, v in metadata.items()}
    return CommitProperties(custom_metadata=custom, max_commit_retries=attempts)


def _retryable(exc: Exception) -> bool:
    if isinstance(exc, CommitFailedError):
        return True
    text = str(exc).lower()
    return isinstance(exc, DeltaError) and any(
        s in text for s in ("conflict", "already exists", "version mismatch", "concurrent")
    )


def commit(
    uri: str | Path,
    schema: pa.Schema,
    plan: Callable[[int | None], Transaction],
    policy: RetryPolicy,
    configuration: Mapping[str, str] | None = None,
) -> int:
    """Commit ``plan(latest_version)`` to ``uri`` (creating the table if needed); on a conflict
    with a concurrent commit, re-plan against the new latest version and retry with exponential
    backoff and full jitter. Returns the version committed."""
    uri = str(uri)
    Path(uri).mkdir(parents=True, exist_ok=True)
    last: Exception | None = None
    for attempt in range(policy.commit_attempts):
        latest = latest_version(uri)
        tx = plan(latest)
        commit_id = uuid.uuid4().hex
        props = _properties({**tx.metadata, "commit_id": commit_id}, policy.commit_attempts)
        try:
            if latest is None:
                create_table_with_add_actions(
                    uri,
                    DeltaSchema.from_arrow(schema),
                    tx.adds,
                    mode="error",
                    configuration=dict(configuration or {}),
                    commit_properties=props,
                )
            else:
                # The transaction is based on the version it was planned against, so Delta's
                # conflict checker sees every commit that landed since.
                table = DeltaTable(uri, version=latest)
                table.create_write_transaction(
                    [*tx.adds, *tx.removes],
                    mode="append",
                    schema=table.schema(),
                    commit_properties=props,
                )
            return _find_commit(uri, commit_id, latest)
        except (CommitFailedError, DeltaError) as exc:
            if not _retryable(exc) and not (latest is None and is_table(uri)):
                raise
            last = exc
            cap = min(policy.backoff_max_s, policy.backoff_base_s * 2**attempt)
            time.sleep(random.uniform(0, cap))
    raise CommitConflictError(
        f"{uri}: commit still conflicting after {policy.commit_attempts} attempts: {last}"
    )


def add_columns(
    uri: str | Path, fields: list[pa.Field], metadata: Mapping[str, Any], policy: RetryPolicy
) -> int:
    """Add nullable ``fields`` to an existing table in a commit of its own, carrying
    ``metadata``; files written before it read the new columns as null. Returns its version."""
    from deltalake.schema import Field

    not_null = [f.name for f in fields if not f.nullable]
    if not_null:
        raise ValueError(f"{uri}: columns {not_null} are not nullable; old rows cannot hold them")
    table = DeltaTable(str(uri))
    table.alter.add_columns(
        [Field.from_arrow(f) for f in fields],
        commit_properties=_properties(metadata, policy.commit_attempts),
    )
    return DeltaTable(str(uri)).version()


def _find_commit(uri: str, commit_id: str, before: int | None) -> int:
    """The version holding our commit (the latest one, unless a writer without the store lock
    committed right after us)."""
    newest = DeltaTable(uri).version()
    for v in range(newest, (before if before is not None else -1), -1):
        if commit_info(uri, v).get(f"{META_PREFIX}commit_id") == commit_id:
            return v
    raise CommitConflictError(f"{uri}: committed, but commit {commit_id} is not in the log")
