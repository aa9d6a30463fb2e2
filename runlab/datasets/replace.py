"""Replacing clips in a table: which files hold them, and those files rewritten without them.

Files are pruned first by the exact clip-id min/max runlab records in each add action, then
confirmed by reading only the key column, so a commit touching a few clips reads a few files.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from runlab.datasets.delta_log import ActiveFile, file_min_max
from runlab.datasets.files import DataFile, write_files
from runlab.datasets.store_config import WriteSettings


@dataclass
class Replacement:
    """Files of the base state that lose rows, and the files that keep their other rows."""

    removed: set[str] = field(default_factory=set)
    rewritten: list[DataFile] = field(default_factory=list)


def _may_hold(active: ActiveFile, key: str, sorted_ids: list[str]) -> bool:
    lo, hi = file_min_max(active, key)
    if lo is None or hi is None:
        # Without exact bounds (all-null key, or a file another writer made) read the file.
        return True
    i = bisect.bisect_left(sorted_ids, lo)
    return i < len(sorted_ids) and sorted_ids[i] <= hi


def replace_rows(
    table_root: Path,
    base: dict[str, ActiveFile],
    key: str,
    drop_ids: Iterable[str],
    settings: WriteSettings,
    prefix: str,
) -> Replacement:
    """Remove every row whose ``key`` is in ``drop_ids`` from the files of ``base``."""
    ids = sorted(set(drop_ids))
    out = Replacement()
    if not ids:
        return out
    id_array = pa.array(ids, pa.string())
    for path, active in sorted(base.items()):
        if not _may_hold(active, key, ids):
            continue
        keys = pq.read_table(table_root / path, columns=[key])[key]
        hit = pc.fill_null(pc.is_in(keys, id_array), False)
        if not pc.any(hit).as_py():
            continue
        out.removed.add(path)
        if pc.all(hit).as_py():
            continue
        full = pq.read_table(table_root / path)
        kept = full.filter(pc.invert(hit))
        out.rewritten.extend(write_files(table_root, [kept], settings, prefix))
    return out
