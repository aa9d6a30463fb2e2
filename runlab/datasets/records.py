"""Rows of the clip store from in-memory results: columnar, no per-row Python."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pyarrow as pa

from runlab.datasets.schema import CLIPS_SCHEMA, FRAMES_SCHEMA, QUALITY_METRICS


def list_column(values: np.ndarray) -> pa.ListArray:
    """(T, D) array -> List(Float32) column without a Python loop."""
    values = np.ascontiguousarray(values, dtype=np.float32).reshape(values.shape[0], -1)
    n, d = values.shape
    offsets = pa.array(np.arange(0, (n + 1) * d, d, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, pa.array(values.reshape(-1)))


def frames_table(clip_id: str, columns: dict[str, np.ndarray], fps: float) -> pa.Table:
    """One clip's frames; ``columns`` holds every vector column of the frames schema."""
    n = columns["joint_pos"].shape[0]
    data: dict[str, Any] = {
        "clip_id": pa.array([clip_id] * n, pa.string()),
        "frame": pa.array(np.arange(n, dtype=np.int32)),
        "t": pa.array(np.arange(n) / fps),
    }
    for field in FRAMES_SCHEMA:
        if field.name not in data:
            data[field.name] = list_column(columns[field.name])
    return pa.Table.from_pydict(data, schema=FRAMES_SCHEMA)


def clips_table(rows: list[dict[str, Any]]) -> pa.Table:
    """Clip rows -> the clips schema. Quality metrics come from ``row["metrics"]`` (names as
    in docs/metrics.md) when present, else from ``q_<name>`` keys (rows read back from the
    store)."""
    full = []
    for row in rows:
        row = dict(row)
        metrics = row.pop("metrics", None)
        if metrics is not None:
            for name in QUALITY_METRICS:
                row[f"q_{name}"] = float(metrics[name]) if name in metrics else None
        if isinstance(row.get("scale_fit"), dict):
            row["scale_fit"] = json.dumps(row["scale_fit"], sort_keys=True)
        full.append({f.name: row.get(f.name) for f in CLIPS_SCHEMA})
    return pa.Table.from_pylist(full, schema=CLIPS_SCHEMA)
