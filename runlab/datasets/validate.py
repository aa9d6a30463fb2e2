"""Checks a commit's rows against the data contract before anything is written.

A bad batch fails here with the clip and column named, instead of landing in a version that every
later reader would trip over.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from runlab.datasets.errors import DataContractError
from runlab.datasets.hashing import clip_boundaries, sort_frames
from runlab.datasets.schema import FRAME_VECTORS


def conform(table: pa.Table, schema: pa.Schema, what: str) -> pa.Table:
    """``table`` with exactly ``schema``'s columns, in order, cast where the types allow it."""
    missing = [n for n in schema.names if n not in table.column_names]
    extra = [n for n in table.column_names if n not in schema.names]
    if missing or extra:
        raise DataContractError(f"{what}: missing columns {missing}, unexpected columns {extra}")
    table = table.select(schema.names)
    try:
        return table.cast(schema)
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError) as exc:
        raise DataContractError(f"{what}: does not match the store schema: {exc}") from exc


def _row_clip(ids: list[str], offsets: np.ndarray, row: int) -> str:
    return ids[int(np.searchsorted(offsets, row, side="right") - 1)]


def check_frames(table: pa.Table, widths: dict[str, int]) -> tuple[pa.Table, list[str], np.ndarray]:
    """Sort a frames batch by (clip_id, frame) and check it: frames 0..n-1 with no gaps, fixed
    vector widths, finite values. Returns the sorted table, its clip ids and row offsets."""
    table = sort_frames(table)
    ids, offsets = clip_boundaries(table["clip_id"])
    frame = table["frame"].to_numpy()
    expected = np.arange(table.num_rows) - np.repeat(offsets[:-1], np.diff(offsets))
    bad = np.flatnonzero(frame != expected)
    if bad.size:
        r = int(bad[0])
        raise DataContractError(
            f"clip {_row_clip(ids, offsets, r)!r}: frame numbers must run 0..n-1 without gaps or "
            f"repeats (found {int(frame[r])} where {int(expected[r])} belongs)"
        )
    for name, width in widths.items():
        col = table[name].combine_chunks()
        lengths = pc.list_value_length(col).to_numpy(zero_copy_only=False)
        wrong = np.flatnonzero(lengths != width)
        if wrong.size:
            r = int(wrong[0])
            raise DataContractError(
                f"clip {_row_clip(ids, offsets, r)!r}, frame {int(frame[r])}: {name} has "
                f"{int(lengths[r])} values, the store holds {width}"
            )
        values = pc.list_flatten(col).to_numpy(zero_copy_only=False)
        finite = np.isfinite(values)
        if not finite.all():
            r = int(np.flatnonzero(~finite)[0]) // max(width, 1)
            raise DataContractError(
                f"clip {_row_clip(ids, offsets, r)!r}, frame {int(frame[r])}: {name} is not "
                "finite; mark the clip failed instead of storing NaN or infinity"
            )
    return table, ids, offsets


def frame_widths(body_width: int) -> dict[str, int]:
    return {name: (body_width if width is None else width) for name, width in FRAME_VECTORS.items()}
