"""Retarget throughput on the default fixtures, next to the solver's own per-iteration cost.

Runs every fixture clip in this process (one core), then times bare mink solver iterations on the
same model and tasks, so the report says how much of the per-frame cost is the QP itself.

    python benchmarks/retarget.py [--data DIR] [--clips N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import mink  # noqa: E402
import numpy as np  # noqa: E402

from runlab.paths import data_root, fixtures_dir  # noqa: E402
from runlab.pipeline.retarget.batch import aggregate, discover  # noqa: E402
from runlab.pipeline.retarget.clip import retarget_human  # noqa: E402
from runlab.pipeline.retarget.clip_job import ClipJob, _human_skeleton, clip_id_for  # noqa: E402
from runlab.pipeline.retarget.config import load_retarget_config  # noqa: E402
from runlab.pipeline.retarget.ik import ClipIK  # noqa: E402
from runlab.pipeline.retarget.stage import check_targets  # noqa: E402
from runlab.pipeline.sources.body_model import resolve_body_model_folder  # noqa: E402
from runlab.robot import load_g1  # noqa: E402

LIMIT_FPS = 300.0
GOAL_FPS = 1000.0


def solver_iteration_cost(ik: ClipIK, qpos: np.ndarray, repeats: int = 300) -> float:
    """Seconds of one bare ``mink.solve_ik`` + integrate at stored configurations."""
    cfg = ik.config.section("ik")
    tasks = [*ik.tasks, ik.posture]
    for task in ik.tasks:
        task.set_target_from_configuration(ik.configuration)
    start = time.perf_counter()
    for i in range(repeats):
        ik.configuration.update(qpos[i % len(qpos)])
        v = mink.solve_ik(ik.configuration, tasks, 0.02, cfg["solver"], damping=cfg["damping"],
                          limits=ik.limits)  # fmt: skip
        ik.configuration.integrate_inplace(v, 0.02)
    return (time.perf_counter() - start) / repeats


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="data root holding fixtures/ (default ./data)")
    parser.add_argument("--clips", type=int, default=0, help="only the first N clips")
    parser.add_argument("--json", help="write the report here")
    args = parser.parse_args()
    root = data_root(args.data).resolve()
    source = fixtures_dir(root)
    if not source.is_dir():
        print(f"no fixtures at {source}: run `python workflow.py fixtures` first")
        return 2
    models, synthetic = resolve_body_model_folder(None, root)
    config = load_retarget_config()
    g1 = load_g1()
    ik = ClipIK(config, g1)
    rows: list[dict[str, Any]] = []
    total_frames, wall = 0, 0.0
    jobs = [j for j in discover(source).jobs if j[1] == "amass"]
    if args.clips:
        jobs = jobs[: args.clips]
    if not jobs:
        print(f"no AMASS clips under {source}")
        return 2
    last_qpos = None
    for path, kind in jobs:
        job = ClipJob(path, clip_id_for(path, source), "", kind, config.raw, models, synthetic)
        human = _human_skeleton(job, 50.0)
        tic = time.perf_counter()
        result = retarget_human(human, config, g1, ik)
        wall += time.perf_counter() - tic
        total_frames += result.motion.n_frames
        rows.append({"status": "ok", "metrics": result.metrics})
        last_qpos = result.motion.qpos
    agg = aggregate(rows)
    assert last_qpos is not None  # there was a clip
    per_iter = solver_iteration_cost(ik, last_qpos)
    fps = agg["throughput_frames_per_s_per_core"]
    iters = float(np.mean([r["metrics"]["ik_iterations_mean"] for r in rows]))
    report = {
        "clips": len(rows),
        "frames": total_frames,
        "throughput_frames_per_s_per_core": fps,
        "ratio_to_limit_300": fps / LIMIT_FPS,
        "ratio_to_goal_1000": fps / GOAL_FPS,
        "wall_frames_per_s_incl_metrics": total_frames / wall,
        "solver_iteration_ms": per_iter * 1000,
        "iterations_per_frame": iters,
        "solver_share_of_frame_time": per_iter * iters * fps,
        "quality": {k: v for k, v in agg.items() if isinstance(v, dict)},
        "targets": check_targets(agg),
    }
    print(f"clips {len(rows)}, frames {total_frames}")
    print(f"throughput {fps:.0f} frames/s/core = {fps / LIMIT_FPS:.2f}x the 300 limit, "
          f"{fps / GOAL_FPS:.2f}x the 1000 goal")  # fmt: skip
    print(f"bare solver iteration {per_iter * 1000:.3f} ms x {iters:.2f} iterations/frame "
          f"= {report['solver_share_of_frame_time'] * 100:.0f}% of frame time")  # fmt: skip
    for t in report["targets"]:
        print(f"  {t['metric']:<36} {t['stat']:<5} {t['value']!s:<22} limit {t['limit']}  "
              f"{'ok' if t['ok'] else 'MISS'}")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
