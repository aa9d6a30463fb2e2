"""The fast path from a store version to NumPy (and torch): columnar, no per-row Python.

List columns are flattened by Arrow (``pc.list_flatten``) and reshaped to (N, D); clip boundaries
come from run lengths of the dictionary-encoded ``clip_id``. Rows of a clip are contiguous and in
frame order (runlab's writer sorts every file); a table that is not is sorted once.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from runlab.datasets.errors import StoreError
from runlab.datasets.hashing import clip_boundaries, sort_frames
from runlab.datasets.schema import FRAME_VECTORS, FRAMES_SCHEMA, field_names
from runlab.datasets.store import ClipStore

DEFAULT_COLUMNS: tuple[str, ...] = ("joint_pos", "joint_vel", "command")


def flatten_list_column(column: pa.ChunkedArray | pa.Array, width: int | None = None) -> np.ndarray:
    """A List(Float32) column of equal-length rows as an (N, width) array (one copy at most)."""
    n = len(column)
    values = pc.list_flatten(column)
    flat = values.to_numpy() if isinstance(values, pa.Array) else _concat(values)
    if n == 0:
        return flat.reshape(0, width or 0)
    if width is None:
        width, rem = divmod(flat.size, n)
        if rem:
            raise StoreError("a vector column has rows of different lengths")
    lengths = pc.list_value_length(column)
    lo, hi = pc.min_max(lengths).values()
    if lo.as_py() != width or hi.as_py() != width:
        raise StoreError(f"a vector column has rows of {lo}..{hi} values, expected {width}")
    return flat.reshape(n, width)


def _concat(chunks: pa.ChunkedArray) -> np.ndarray:
    parts = [c.to_numpy() for c in chunks.chunks]
    if not parts:
        return np.zeros(0, dtype=chunks.type.to_pandas_dtype())
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


@dataclass(frozen=True)
class FrameArrays:
    """Columns of a version's frames, rows grouped by clip in frame order.

    ``columns[name]`` is (N, D) float32 for vectors; clip ``i`` owns rows
    ``offsets[i]:offsets[i + 1]``; ``clips`` holds the clip rows in the same order.
    """

    version: int
    clip_ids: list[str]
    offsets: np.ndarray
    columns: dict[str, np.ndarray]
    clips: pa.Table
    names: dict[str, list[str]]

    @property
    def n_frames(self) -> int:
        return int(self.offsets[-1])

    @property
    def n_clips(self) -> int:
        return len(self.clip_ids)

    def lengths(self) -> np.ndarray:
        return np.diff(self.offsets)

    def clip_index(self) -> np.ndarray:
        """(N,) index of each row's clip."""
        return np.repeat(np.arange(self.n_clips), self.lengths())

    def clip(self, key: int | str) -> dict[str, np.ndarray]:
        i = self.clip_ids.index(key) if isinstance(key, str) else int(key)
        s, e = int(self.offsets[i]), int(self.offsets[i + 1])
        return {name: values[s:e] for name, values in self.columns.items()}

    def torch(self, name: str, copy: bool = False):
        """A column as a torch tensor. Without ``copy`` it shares Arrow's read-only memory (no
        copy; never write to it in place)."""
        import warnings

        import torch

        values = self.columns[name]
        if copy:
            return torch.from_numpy(values.copy())
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
            return torch.from_numpy(values)


def _names(store: ClipStore) -> dict[str, list[str]]:
    schema = store.frames_schema()
    return {f: n for f in FRAME_VECTORS if (n := field_names(schema, f))}


def select_clips(
    clips: pa.Table,
    *,
    accepted_only: bool,
    include_mirrors: bool,
    clip_ids: Iterable[str] | None = None,
) -> pa.Table:
    mask = pc.and_(pc.equal(clips["status"], "ok"), pc.is_valid(clips["frames_sha256"]))
    if accepted_only:
        mask = pc.and_(mask, clips["accepted"])
    if not include_mirrors:
        mask = pc.and_(mask, pc.invert(clips["mirror"]))
    if clip_ids is not None:
        mask = pc.and_(
            mask, pc.is_in(clips["clip_id"], pa.array(sorted(set(clip_ids)), pa.string()))
        )
    return clips.filter(mask)


def group_rows(table: pa.Table) -> tuple[pa.Table, list[str], np.ndarray]:
    """``table`` with each clip's rows contiguous and in frame order (sorted only if needed)."""
    try:
        ids, offsets = clip_boundaries(table["clip_id"])
        frame = table["frame"].to_numpy()
        expected = np.arange(frame.size) - np.repeat(offsets[:-1], np.diff(offsets))
        if np.array_equal(frame, expected):
            return table, ids, offsets
    except ValueError:
        pass
    table = sort_frames(table)
    ids, offsets = clip_boundaries(table["clip_id"])
    return table, ids, offsets


def read_arrays(
    store: ClipStore,
    version: int | str | None = None,
    columns: Sequence[str] = DEFAULT_COLUMNS,
    *,
    accepted_only: bool = True,
    include_mirrors: bool = True,
    clip_ids: Iterable[str] | None = None,
) -> FrameArrays:
    """Frames of a version as NumPy arrays: by default the accepted clips and their mirrors."""
    unknown = [c for c in columns if c not in FRAME_VECTORS]
    if unknown:
        raise StoreError(f"unknown frame vector columns {unknown}; known: {list(FRAME_VECTORS)}")
    v = store.resolve(version)
    clips = store.clips(v)
    usable = select_clips(clips, accepted_only=False, include_mirrors=True)
    chosen = select_clips(
        clips, accepted_only=accepted_only, include_mirrors=include_mirrors, clip_ids=clip_ids
    )
    everything = chosen.num_rows == usable.num_rows
    wanted = None if everything else chosen["clip_id"].to_pylist()
    names = ["clip_id", "frame", *columns]
    data = store.dataset("frames", v, dictionary=("clip_id",))
    if data is None:
        table = FRAMES_SCHEMA.empty_table().select(names)
    else:
        filt = None if wanted is None else pc.field("clip_id").isin(pa.array(wanted, pa.string()))
        table = data.to_table(columns=names, filter=filt)
    table, ids, offsets = group_rows(table)
    vector_names = _names(store) if table.num_rows else {}
    widths = {c: len(vector_names[c]) if c in vector_names else FRAME_VECTORS[c] for c in columns}
    arrays = {c: flatten_list_column(table[c], widths[c]) for c in columns}
    order = {cid: i for i, cid in enumerate(chosen["clip_id"].to_pylist())}
    missing = [c for c in ids if c not in order]
    if missing:
        raise StoreError(f"version {v}: frames of clips {missing[:5]} have no clip row")
    ordered = chosen.take(pa.array([order[c] for c in ids], pa.int64()))
    names_of = {c: vector_names.get(c, []) for c in columns}
    return FrameArrays(v, ids, offsets, arrays, ordered, names_of)
