"""Retarget throughput at scale: the same clips with 1 worker, a 2-worker process pool and Ray.

Each backend retargets the same fixture clips into a fresh store through ``run_retarget`` (IK,
metrics and the batched store commits, everything a real run does), timed end to end. From the
measured rates it projects the wall time for all of AMASS (about 40 hours of motion, 7.2 M
frames at 50 Hz) on one 16-core machine and on a Ray cluster of such machines. The projection
uses the per-core rate measured with every core busy (the parallel runs: frames over the summed
per-clip processing time, so worker start-up, a one-off cost, is left out) and assumes clips are
independent (they are: one clip, one job; the batched commits are the only serial part). The
end-to-end efficiency of the short run (start-up included) is reported next to it.

    python benchmarks/retarget_scale.py [--data DIR] [--clips N] [--nodes 1,4,16] [--json F]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from runlab.paths import data_root, fixtures_dir  # noqa: E402
from runlab.pipeline.retarget.batch import discover, run_retarget  # noqa: E402
from runlab.pipeline.retarget.config import load_retarget_config  # noqa: E402
from runlab.pipeline.sources.body_model import resolve_body_model_folder  # noqa: E402

AMASS_HOURS = 40.0
STORE_FPS = 50.0
CORES_PER_MACHINE = 16


def _subset(source: Path, n: int, out: Path) -> Path:
    """The first ``n`` AMASS clips of ``source`` copied (same relative paths) under ``out``."""
    jobs = [p for p, kind in discover(source).jobs if kind == "amass"][:n]
    for path in jobs:
        target = out / path.relative_to(source)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, target)
    return out


def _run(source: Path, models: Path, synthetic: bool, backend: str, workers: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="runlab-scale-") as tmp:
        tic = time.perf_counter()
        summary = run_retarget(source, Path(tmp) / "store", load_retarget_config(), models,
                               synthetic, workers=workers, backend=backend,
                               progress=False)  # fmt: skip
        wall = time.perf_counter() - tic
    frames = sum(c["frames"] for c in summary["clips"])
    return {
        "backend": backend,
        "workers": workers,
        "clips": summary["counts"]["retargeted"],
        "failed": summary["counts"]["failed"],
        "frames": frames,
        "wall_s": wall,
        "frames_per_s": frames / wall,
        "frames_per_s_per_worker": frames / wall / workers,
        "frames_per_s_per_busy_core": summary["aggregate"]["throughput_frames_per_s_per_core"],
        "commits": summary["counts"]["commits"],
    }


def project(one: dict, many: dict, nodes: list[int]) -> dict[str, Any]:
    """AMASS wall time at the per-core rate measured with every core busy."""
    total = AMASS_HOURS * 3600 * STORE_FPS
    rate_16 = many["frames_per_s_per_busy_core"] * CORES_PER_MACHINE
    return {
        "amass_frames": total,
        "end_to_end_efficiency": many["frames_per_s"] / (many["workers"] * one["frames_per_s"]),
        "busy_core_vs_single": many["frames_per_s_per_busy_core"]
        / one["frames_per_s_per_busy_core"],
        "hours_one_core": total / one["frames_per_s_per_busy_core"] / 3600,
        "hours_per_cluster": {n: total / (rate_16 * n) / 3600 for n in nodes},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="data root holding fixtures/ (default ./data)")
    parser.add_argument("--clips", type=int, default=12, help="clips per backend (default 12)")
    parser.add_argument("--nodes", default="1,4,16", help="cluster sizes to project for")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray backend")
    parser.add_argument("--json", help="write the report here")
    args = parser.parse_args()
    root = data_root(args.data).resolve()
    source = fixtures_dir(root)
    if not source.is_dir():
        print(f"no fixtures at {source}: run `python workflow.py fixtures` first")
        return 2
    models, synthetic = resolve_body_model_folder(None, root)
    nodes = [int(n) for n in args.nodes.split(",")]
    with tempfile.TemporaryDirectory(prefix="runlab-scale-src-") as tmp:
        src = _subset(source, args.clips, Path(tmp))
        runs = [
            _run(src, models, synthetic, "local", 1),
            _run(src, models, synthetic, "process", 2),
        ]
        if not args.no_ray:
            runs.append(_run(src, models, synthetic, "ray", 2))
    report: dict[str, Any] = {"runs": runs}
    print(f"{'backend':<8} {'workers':>7} {'clips':>5} {'frames':>7} {'wall s':>7} "
          f"{'frames/s':>8} {'per worker':>10} {'per busy core':>13}")  # fmt: skip
    for r in runs:
        per_worker, busy = r["frames_per_s_per_worker"], r["frames_per_s_per_busy_core"]
        print(f"{r['backend']:<8} {r['workers']:>7} {r['clips']:>5} {r['frames']:>7} "
              f"{r['wall_s']:>7.1f} {r['frames_per_s']:>8.0f} {per_worker:>10.0f} "
              f"{busy:>13.0f}")  # fmt: skip
    for r in runs[1:]:
        p = project(runs[0], r, nodes)
        report[f"projection_{r['backend']}"] = p
        cluster = ", ".join(
            f"{n} x 16 cores {h * 60:.0f} min" for n, h in p["hours_per_cluster"].items()
        )
        print(f"AMASS ({AMASS_HOURS:.0f} h of motion) with {r['backend']}: end-to-end "
              f"efficiency {p['end_to_end_efficiency']:.2f} at {r['workers']} workers, busy core "
              f"{p['busy_core_vs_single']:.2f}x a lone one; one core {p['hours_one_core']:.1f} h; "
              f"{cluster}")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
