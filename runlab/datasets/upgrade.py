"""Stores from an older runlab: the clips columns they lack are added in a version of its own.

The clips table's schema grows when runlab reports a new per-clip metric. A store made before
that keeps working: the next commit first adds the missing (nullable) columns in a commit of
their own, a store version whose data is its predecessor's (same frames, stats, content hash)
with the new columns null for every clip already stored; reads of older versions fill the columns
they lack with nulls. Nothing already written is rewritten.
"""

from __future__ import annotations

from deltalake import DeltaTable

from runlab.datasets import delta_log
from runlab.datasets.errors import StoreError
from runlab.datasets.schema import CLIPS_SCHEMA

# Per-commit keys that describe one commit's own writes, not the data of the version.
_OWN_KEYS = ("files", "rolled_back", "replaced", "added_or_replaced", "refreshed_stats")


def missing_clip_columns(store) -> list[str]:
    """Columns of ``CLIPS_SCHEMA`` the store's latest clips table lacks."""
    if not store.exists():
        return []
    have = set(DeltaTable(store.clips_uri).schema().to_arrow().names)
    return [n for n in CLIPS_SCHEMA.names if n not in have]


def upgrade_clips_schema(store) -> int | None:
    """Add the missing clips columns (call under the store lock). Returns the new version, or
    None when the store is current."""
    missing = missing_clip_columns(store)
    if not missing:
        return None
    fields = [CLIPS_SCHEMA.field(n) for n in missing]
    required = [f.name for f in fields if not f.nullable]
    if required:
        raise StoreError(
            f"{store.root}: written by an older runlab without the required columns {required}; "
            "retarget into a new store"
        )
    info = store.version_info()
    meta = {k: v for k, v in info.metadata.items() if k not in _OWN_KEYS}
    meta |= {
        "stage": "schema-upgrade",
        "store_version": info.version + 1,
        "base_version": info.version,
        "added_columns": missing,
        "replaced": [],
        "added_or_replaced": [],
    }
    return delta_log.add_columns(store.clips_uri, fields, meta, store.config.retry)
