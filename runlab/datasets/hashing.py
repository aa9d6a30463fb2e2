"""Content hashes of frames: the same data gives the same hash, whatever files or commits hold it.

A clip's hash covers its frames sorted by frame number, column by column (schema order), as raw
little-endian value bytes plus each vector's width. A version's content hash is the hash of the
sorted ``(clip_id, clip hash)`` list, so it equals a hash over all of the version's sorted frames'
column bytes while being cheap to update: a commit hashes only the clips it writes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from runlab.datasets.schema import FRAMES_SCHEMA

_CLIP_TAG = b"runlab-frames-v1\0"
_VERSION_TAG = b"runlab-version-v1\n"


def sort_frames(table: pa.Table) -> pa.Table:
    return table.sort_by([("clip_id", "ascending"), ("frame", "ascending")])


def clip_boundaries(clip_ids: pa.ChunkedArray | pa.Array) -> tuple[list[str], np.ndarray]:
    """For rows grouped by clip: the clip ids in row order and the (n_clips + 1,) row offsets.

    Raises ValueError when a clip's rows are not contiguous.
    """
    encoded = pc.dictionary_encode(clip_ids)
    if isinstance(encoded, pa.ChunkedArray):
        encoded = encoded.unify_dictionaries().combine_chunks()
    codes = np.asarray(encoded.indices.to_numpy(zero_copy_only=False), dtype=np.int64)
    dictionary = encoded.dictionary.to_pylist()
    if codes.size == 0:
        return [], np.zeros(1, dtype=np.int64)
    starts = np.flatnonzero(np.diff(codes)) + 1
    offsets = np.concatenate([[0], starts, [codes.size]]).astype(np.int64)
    order = codes[offsets[:-1]]
    if np.unique(order).size != order.size:
        raise ValueError("frames of a clip are not contiguous; sort by (clip_id, frame) first")
    return [dictionary[i] for i in order], offsets


def _flat(column: pa.ChunkedArray) -> tuple[np.ndarray, int]:
    """Values of a column as one array and the per-row width (1 for primitive columns)."""
    col = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if pa.types.is_list(col.type):
        lengths = pc.list_value_length(col).to_numpy(zero_copy_only=False)
        width = int(lengths[0]) if lengths.size else 0
        if lengths.size and (lengths != width).any():
            raise ValueError("vector column has rows of different widths")
        values = pc.list_flatten(col).to_numpy(zero_copy_only=False)
        return np.ascontiguousarray(values), width
    return np.ascontiguousarray(col.to_numpy(zero_copy_only=False)), 1


def clip_hashes(sorted_frames: pa.Table) -> dict[str, str]:
    """sha256 of each clip's frames; ``sorted_frames`` is sorted by (clip_id, frame)."""
    ids, offsets = clip_boundaries(sorted_frames["clip_id"])
    names = [f.name for f in FRAMES_SCHEMA if f.name != "clip_id"]
    flats = {name: _flat(sorted_frames[name]) for name in names}
    out: dict[str, str] = {}
    for i, clip_id in enumerate(ids):
        start, stop = int(offsets[i]), int(offsets[i + 1])
        h = hashlib.sha256(_CLIP_TAG + clip_id.encode() + b"\0")
        for name in names:
            values, width = flats[name]
            chunk = values[start * width : stop * width]
            h.update(f"{name}:{width}:{chunk.dtype.str}\0".encode())
            h.update(chunk.astype(chunk.dtype.newbyteorder("<"), copy=False).tobytes())
        out[clip_id] = h.hexdigest()
    return out


def version_hash(clip_frame_hashes: Mapping[str, str | None] | Iterable[tuple[str, str]]) -> str:
    """Content hash of a version from its clips' frame hashes (clips without frames skipped)."""
    items = (
        clip_frame_hashes.items() if isinstance(clip_frame_hashes, Mapping) else clip_frame_hashes
    )
    h = hashlib.sha256(_VERSION_TAG)
    for clip_id, digest in sorted((c, d) for c, d in items if d):
        h.update(f"{clip_id}\t{digest}\n".encode())
    return h.hexdigest()
