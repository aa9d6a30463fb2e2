"""Human names for store versions, kept in a small append-only Delta table ``tags``.

Why a Delta table rather than a JSON file: tag events get the same atomic, durable commits as the
data (no read-modify-write of a shared file, works where rename is not atomic), and the table keeps
the full history of every tag (who pointed which name where, when), which a JSON file would
overwrite. A tag is immutable unless moved with ``force``; moving and deleting are new events.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
from deltalake import DeltaTable

from runlab.datasets import delta_log
from runlab.datasets.errors import StoreError
from runlab.datasets.files import write_files
from runlab.datasets.schema import TAGS_SCHEMA
from runlab.datasets.store_config import StoreConfig

NAME = re.compile(r"^[A-Za-z][A-Za-z0-9._-]{0,99}$")
RESERVED = {"latest", "head"}


@dataclass(frozen=True)
class TagEvent:
    name: str
    version: int | None
    seq: int
    created_at: str
    note: str | None


def check_name(name: str) -> str:
    if not NAME.match(name) or name.lower() in RESERVED:
        raise StoreError(
            f"bad tag name {name!r}: start with a letter, then letters, digits, '.', '_' or '-' "
            f"(at most 100 characters); {sorted(RESERVED)} are reserved"
        )
    return name


def history(uri: str | Path) -> list[TagEvent]:
    if not delta_log.is_table(uri):
        return []
    table = DeltaTable(str(uri)).to_pyarrow_dataset().to_table()
    order = pc.sort_indices(table, [("seq", "ascending")])
    return [TagEvent(**row) for row in table.take(order).to_pylist()]


def current(uri: str | Path) -> dict[str, int]:
    """Tag name -> version, the last event of each name winning (deleted tags left out)."""
    out: dict[str, int] = {}
    for event in history(uri):
        if event.version is None:
            out.pop(event.name, None)
        else:
            out[event.name] = event.version
    return out


def write_event(
    uri: str | Path, name: str, version: int | None, note: str | None, config: StoreConfig
) -> TagEvent:
    """Append one tag event (the caller holds the store lock and has checked the rules)."""
    root = Path(uri)
    latest = delta_log.latest_version(root)
    seq = 0 if latest is None else latest + 1
    event = TagEvent(check_name(name), version, seq, datetime.now(UTC).isoformat(), note)
    table = pa.Table.from_pylist([event.__dict__], schema=TAGS_SCHEMA)
    files = write_files(root, [table], config.write, f"tag-{seq:06d}")

    def plan(latest: int | None) -> delta_log.Transaction:
        return delta_log.Transaction(
            adds=[f.add_action() for f in files],
            metadata={
                "files": {f.path: f.sha256 for f in files},
                "tag": name,
                "tag_version": version,
            },
        )

    delta_log.commit(root, TAGS_SCHEMA, plan, config.retry)
    return event
