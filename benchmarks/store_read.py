"""Read speed of a store version's joint arrays to NumPy, next to a plain Parquet read of the same
rows, measured in the same run on the same machine (docs/metrics.md, "Throughput").

    .venv/bin/python benchmarks/store_read.py [--clips 300] [--frames 1000] [--repeat 9]

The store path is what training uses: ``read_arrays`` of a version (Delta log, clips table,
integrity check of the files (hashed once per process), clip grouping, List flattening). The
baseline reads the same rows' ``joint_pos`` and ``joint_vel`` from one Parquet file written by
pyarrow with its defaults and flattens them the same way; a second baseline file uses the store's
own writer settings (row groups, dictionary only for strings), which isolates the cost of Delta
and the reader. Reported: medians, rows/s, the ratio store speed / Parquet speed (target >= 0.8),
and a first "cold" store read that pays for hashing the files.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from runlab.datasets.arrays import flatten_list_column, read_arrays
from runlab.datasets.files import parquet_options
from runlab.datasets.integrity import _CHECKED
from runlab.datasets.records import clips_table, frames_table
from runlab.datasets.store import ClipStore
from runlab.datasets.synthetic import synthetic_clip

COLUMNS = ("joint_pos", "joint_vel")
JOINTS = [f"j{i}_joint" for i in range(29)]


def build(root: Path, clips: int, frames: int) -> tuple[ClipStore, Path, Path]:
    store = ClipStore(root / "store")
    tables, rows = [], []
    rng = np.random.default_rng(0)
    for i in range(clips):
        cols, row = synthetic_clip(
            f"S{i % 40:02d}/clip{i:05d}",
            frames,
            speed=rng.uniform(0, 3),
            seed=i,
            joint_names=JOINTS,
        )
        tables.append(frames_table(row["clip_id"], cols, 50.0))
        rows.append(row)
    store.commit(iter(tables), clips_table(rows), [], {"stage": "benchmark"})
    table = store.frames(0)
    plain = root / "plain.parquet"
    pq.write_table(table, plain)  # pyarrow's defaults: what "one plain Parquet file" means
    same = root / "plain_same_settings.parquet"
    cfg = store.config.write
    pq.write_table(
        table, same, row_group_size=cfg.row_group_size, **parquet_options(table.schema, cfg)
    )
    return store, plain, same


def read_store(store: ClipStore) -> dict[str, np.ndarray]:
    return read_arrays(store, 0, COLUMNS, accepted_only=False).columns


def read_plain(path: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(path, columns=list(COLUMNS))
    return {c: flatten_list_column(table[c], 29) for c in COLUMNS}


def timed(fn, *args) -> tuple[float, dict[str, np.ndarray]]:
    t0 = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - t0, out


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clips", type=int, default=300)
    parser.add_argument("--frames", type=int, default=1000, help="frames per clip")
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--json", help="also write the result here")
    parser.add_argument("--workdir", help="where to build the store (default: a temp folder)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(dir=args.workdir) as tmp:
        t0 = time.perf_counter()
        store, plain, same = build(Path(tmp), args.clips, args.frames)
        build_s = time.perf_counter() - t0
        _CHECKED.clear()
        cold, first = timed(read_store, store)
        base = read_plain(plain)
        for c in COLUMNS:
            if not np.array_equal(first[c], base[c]):
                raise SystemExit(f"store and Parquet disagree on {c}")
        store_s, plain_s, same_s = [], [], []
        for _ in range(args.repeat):  # interleaved, so load from other processes hits all alike
            store_s.append(timed(read_store, store)[0])
            plain_s.append(timed(read_plain, plain)[0])
            same_s.append(timed(read_plain, same)[0])
        rows = args.clips * args.frames
        s_med, p_med = statistics.median(store_s), statistics.median(plain_s)
        q_med = statistics.median(same_s)
        result = {
            "rows": rows,
            "columns": list(COLUMNS),
            "values_per_row": 58,
            "mbytes": rows * 58 * 4 / 1e6,
            "repeat": args.repeat,
            "build_s": round(build_s, 2),
            "store_median_s": s_med,
            "plain_median_s": p_med,
            "store_rows_per_s": rows / s_med,
            "plain_rows_per_s": rows / p_med,
            "ratio_store_over_plain_speed": p_med / s_med,
            "ratio_of_best_runs": min(plain_s) / min(store_s),
            "plain_same_settings_median_s": q_med,
            "ratio_store_over_same_settings_parquet": q_med / s_med,
            "store_cold_s": cold,
            "ratio_cold": p_med / cold,
            "store_files": len(list((Path(tmp) / "store" / "frames").glob("*.parquet"))),
            "cpu_count": os.cpu_count(),
            "python": sys.version.split()[0],
        }
    print(f"{rows:,} rows x 58 float32 ({result['mbytes']:.0f} MB), median of {args.repeat}:")
    print(f"  store version -> NumPy   {s_med * 1e3:8.1f} ms  ({rows / s_med / 1e6:6.2f} M rows/s)")
    print(f"  plain Parquet -> NumPy   {p_med * 1e3:8.1f} ms  ({rows / p_med / 1e6:6.2f} M rows/s)")
    print(
        f"  Parquet, store's writer settings {q_med * 1e3:6.1f} ms"
        f"  (ratio {result['ratio_store_over_same_settings_parquet']:.2f}: Delta + reader overhead)"
    )
    print(
        f"  best runs: store {min(store_s) * 1e3:.1f} ms, Parquet {min(plain_s) * 1e3:.1f} ms"
        f" -> ratio {result['ratio_of_best_runs']:.2f}"
    )
    print(
        f"  ratio (store speed / Parquet speed): {result['ratio_store_over_plain_speed']:.2f}"
        f"  (target >= 0.8); first read incl. sha256 check: {cold * 1e3:.0f} ms"
        f" -> {result['ratio_cold']:.2f}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
