"""Data files of the store: written by runlab (not by the Delta writer) so each one's sha256 is
known before the commit that references it, and the commit can record it.

A file is complete and fsynced before any commit mentions it; a writer killed while writing leaves
only an unreferenced file, which no version ever reads.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from deltalake.transaction import AddAction

from runlab.datasets.store_config import WriteSettings


@dataclass(frozen=True)
class DataFile:
    """A data file of a table (``path`` relative to the table root) and its content hash."""

    path: str
    size: int
    rows: int
    sha256: str
    stats: str  # Delta add-action statistics (JSON)
    modification_time: int  # ms since the epoch

    def add_action(self) -> AddAction:
        return AddAction(self.path, self.size, {}, self.modification_time, True, self.stats)


def file_sha256(path: str | Path, chunk: int = 1 << 22) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _scalar(value: pa.Scalar) -> object:
    out = value.as_py()
    return out if isinstance(out, str | int | float | bool) or out is None else str(out)


def delta_stats(table: pa.Table) -> str:
    """numRecords, nullCount and exact min/max of the primitive columns (Delta file skipping)."""
    mins: dict[str, object] = {}
    maxs: dict[str, object] = {}
    nulls: dict[str, int] = {}
    for name in table.column_names:
        col = table[name]
        nulls[name] = int(col.null_count)
        typ = col.type
        primitive = pa.types.is_string(typ) or pa.types.is_integer(typ) or pa.types.is_floating(typ)
        if primitive and col.null_count < len(col):
            mm = pc.min_max(col)
            mins[name], maxs[name] = _scalar(mm["min"]), _scalar(mm["max"])
    return json.dumps(
        {"numRecords": table.num_rows, "minValues": mins, "maxValues": maxs, "nullCount": nulls},
        sort_keys=True,
    )


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def parquet_options(schema: pa.Schema, settings: WriteSettings) -> dict[str, object]:
    """Writer options: dictionary-encode only strings (float vectors never repeat, and trying a
    dictionary on them costs write and read time)."""
    strings = [f.name for f in schema if pa.types.is_string(f.type)]
    return {"compression": settings.compression, "use_dictionary": strings or False}


def write_file(table_root: Path, table: pa.Table, settings: WriteSettings, prefix: str) -> DataFile:
    """Write ``table`` as one Parquet file under ``table_root``, fsync it, and hash it."""
    name = f"part-{prefix}-{uuid.uuid4().hex}.parquet"
    path = table_root / name
    with pq.ParquetWriter(path, table.schema, **parquet_options(table.schema, settings)) as writer:
        writer.write_table(table, row_group_size=settings.row_group_size)
    if settings.fsync:
        _fsync(path)
    stat = path.stat()
    return DataFile(
        path=name,
        size=stat.st_size,
        rows=table.num_rows,
        sha256=file_sha256(path),
        stats=delta_stats(table),
        modification_time=int(stat.st_mtime * 1000) or int(time.time() * 1000),
    )


def write_files(
    table_root: Path, batches: Iterable[pa.Table], settings: WriteSettings, prefix: str
) -> list[DataFile]:
    """Write batches into files of at most ``max_rows_per_file`` rows (a batch is never split
    across files unless it alone exceeds the limit)."""
    table_root.mkdir(parents=True, exist_ok=True)
    out: list[DataFile] = []
    pending: list[pa.Table] = []
    rows = 0
    for batch in batches:
        if batch.num_rows == 0:
            continue
        if pending and rows + batch.num_rows > settings.max_rows_per_file:
            out.append(write_file(table_root, pa.concat_tables(pending), settings, prefix))
            pending, rows = [], 0
        pending.append(batch)
        rows += batch.num_rows
    if pending:
        out.append(write_file(table_root, pa.concat_tables(pending), settings, prefix))
    return out
