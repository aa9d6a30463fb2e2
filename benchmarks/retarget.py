"""Retarget throughput on locomotion and on the hard fixtures, against a limit measured in the run.

Retargets the default fixtures (locomotion) and the hard fixtures (raised arms, spins, jumps,
crouches; written to a temporary folder) in this process, one core. The limit is not a constant:
it is the frame rate if every output frame cost exactly one evaluation of what any solve needs
(forward kinematics of the configuration plus every task's error and Jacobian through mink's task
API), timed on the same model and tasks right after each clip, on that clip's own output frames,
so a machine whose speed drifts between minutes moves the limit and the throughput together.
Each clip runs --reps times in turn with its limit and the fastest of each counts. Reports
frames/s per core, solves per frame and the ratio to the limit per group, and the time of
one solver iteration as the retargeter runs it and through ``mink.solve_ik`` on the same states.

    python benchmarks/retarget.py [--data DIR] [--clips N] [--hard-clips N] [--reps 3] [--json F]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import mink  # noqa: E402
import numpy as np  # noqa: E402

from runlab.paths import data_root, fixtures_dir  # noqa: E402
from runlab.pipeline.fixtures.hard import generate_hard_fixtures  # noqa: E402
from runlab.pipeline.retarget.batch import aggregate, discover  # noqa: E402
from runlab.pipeline.retarget.clip import retarget_human  # noqa: E402
from runlab.pipeline.retarget.clip_job import ClipJob, _human_skeleton, clip_id_for  # noqa: E402
from runlab.pipeline.retarget.config import load_retarget_config  # noqa: E402
from runlab.pipeline.retarget.ik import ClipIK  # noqa: E402
from runlab.pipeline.retarget.stage import check_targets  # noqa: E402
from runlab.pipeline.sources.body_model import resolve_body_model_folder  # noqa: E402
from runlab.robot import load_g1  # noqa: E402


def solver_iteration_cost(ik: ClipIK, qpos: np.ndarray, repeats: int = 300) -> dict[str, float]:
    """Seconds of one solver iteration + integrate at stored configurations: the retargeter's
    own solve (``ClipIK.lean_solver``) and ``mink.solve_ik`` on the same problem, interleaved."""
    cfg = ik.config.section("ik")
    tasks = [*ik.tasks, ik.posture]
    for task in ik.tasks:
        task.set_target_from_configuration(ik.configuration)
    lean = ik.lean_solver(ik.limits)
    times = {"retargeter": 0.0, "mink.solve_ik": 0.0}
    # Interleaved in blocks of configurations, never the same one twice in a row: the collision
    # limit keeps the rows of the last configuration it saw.
    block = max(2, min(50, len(qpos)))
    for first in range(0, repeats, block):
        for name in times:
            for i in range(first, min(first + block, repeats)):
                ik.configuration.update(qpos[i % len(qpos)])
                start = time.perf_counter()
                if name == "retargeter" and lean is not None:
                    v = lean.solve(ik.configuration, [ik.posture], 0.02)
                else:
                    v = mink.solve_ik(ik.configuration, tasks, 0.02, cfg["solver"],
                                      damping=cfg["damping"], limits=ik.limits)  # fmt: skip
                ik.configuration.integrate_inplace(v, 0.02)
                times[name] += time.perf_counter() - start
    return {name: t / repeats for name, t in times.items()}


def evaluation_cost(ik: ClipIK, qpos: np.ndarray, repeats: int = 300) -> float:
    """Seconds of the least work any solve does: FK of a configuration plus every task's error
    and Jacobian (no QP). One of these per output frame is the limit the throughput is held to."""
    tasks = [*ik.tasks, ik.posture]
    start = time.perf_counter()
    for i in range(repeats):
        ik.configuration.update(qpos[i % len(qpos)])
        for task in tasks:
            task.compute_error(ik.configuration)
            task.compute_jacobian(ik.configuration)
    return (time.perf_counter() - start) / repeats


def retarget_group(
    jobs, source: Path, config, g1, ik: ClipIK, models, synthetic, reps: int = 1
) -> dict:
    """Retarget ``jobs`` one after another, each ``reps`` times in turn with its limit; the
    fastest retargeting and the fastest limit of each clip count (a noisy neighbour on a shared
    machine slows a run; it never speeds one up). Per-group throughput, solves and quality."""
    rows: list[dict[str, Any]] = []
    frames, wall, limit_seconds = 0, 0.0, 0.0
    qpos = None
    for path, kind in jobs:
        job = ClipJob(path, clip_id_for(path, source), "", kind, config.raw, models, synthetic)
        human = _human_skeleton(job, 50.0)
        best_fps, best_limit, best_wall = 0.0, np.inf, np.inf
        for _ in range(reps):  # the clip and its limit in turn; the fastest of each counts
            tic = time.perf_counter()
            result = retarget_human(human, config, g1, ik)
            best_wall = min(best_wall, time.perf_counter() - tic)
            best_fps = max(best_fps, result.metrics["throughput_fps"])
            n = result.motion.n_frames
            # The limit for this clip, timed now on its own frames (at most 300, evenly).
            sample = result.motion.qpos[np.linspace(0, n - 1, min(n, 300)).astype(int)]
            best_limit = min(best_limit, evaluation_cost(ik, sample, repeats=len(sample)))
        frames += n
        wall += best_wall
        limit_seconds += best_limit * n
        rows.append({"status": "ok", "metrics": {**result.metrics, "throughput_fps": best_fps},
                     "clip": job.clip_id})  # fmt: skip
        qpos = result.motion.qpos
    agg = aggregate(rows)
    solves = [r["metrics"]["ik_iterations_mean"] for r in rows]
    return {
        "clips": len(rows),
        "frames": frames,
        "limit_frames_per_s": frames / limit_seconds,
        "throughput_frames_per_s_per_core": agg["throughput_frames_per_s_per_core"],
        "wall_frames_per_s_incl_metrics": frames / wall,
        "solves_per_frame": float(
            np.average(solves, weights=[r["metrics"]["frames"] for r in rows])
        ),
        "solves_per_frame_worst_clip": float(max(solves)),
        "aggregate": agg,
        "last_qpos": qpos,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="data root holding fixtures/ (default ./data)")
    parser.add_argument("--clips", type=int, default=0, help="only the first N locomotion clips")
    parser.add_argument("--hard-clips", type=int, default=0, help="only the first N hard clips")
    parser.add_argument(
        "--reps",
        type=int,
        default=3,
        help="times each clip and its limit are timed in turn (fastest counts)",
    )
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
    loco_jobs = [j for j in discover(source).jobs if j[1] == "amass"]
    if args.clips:
        loco_jobs = loco_jobs[: args.clips]
    if not loco_jobs:
        print(f"no AMASS clips under {source}")
        return 2
    groups: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        hard_src = Path(tmp) / "hard"
        generate_hard_fixtures(hard_src / "RunlabSynthHard")
        hard_jobs = discover(hard_src).jobs
        if args.hard_clips:
            hard_jobs = hard_jobs[: args.hard_clips]
        groups["locomotion"] = retarget_group(
            loco_jobs, source, config, g1, ik, models, synthetic, args.reps
        )
        if hard_jobs:
            groups["hard"] = retarget_group(
                hard_jobs, hard_src, config, g1, ik, models, synthetic, args.reps
            )
    qpos = groups["locomotion"].pop("last_qpos")
    groups.get("hard", {}).pop("last_qpos", None)
    per_iter = solver_iteration_cost(ik, qpos)
    report: dict[str, Any] = {
        "solver_iteration_ms": {k: v * 1000 for k, v in per_iter.items()},
        "limit": "one FK + task errors and Jacobians per output frame, timed after each clip on "
                 "its own frames",
        "groups": {},
    }  # fmt: skip
    print(
        f"one solver iteration (QP included): {per_iter['retargeter'] * 1000:.3f} ms as the "
        f"retargeter runs it, {per_iter['mink.solve_ik'] * 1000:.3f} ms through mink.solve_ik"
    )
    print(f"{'group':<11} {'clips':>5} {'frames':>7} {'frames/s/core':>14} {'limit':>7} "
          f"{'x limit':>8} {'solves/frame':>13} {'worst clip':>11}")  # fmt: skip
    for name, g in groups.items():
        fps, limit_fps = g["throughput_frames_per_s_per_core"], g["limit_frames_per_s"]
        g["ratio_to_limit"] = fps / limit_fps
        g["solver_share_of_frame_time"] = per_iter["retargeter"] * g["solves_per_frame"] * fps
        solves, worst = g["solves_per_frame"], g["solves_per_frame_worst_clip"]
        print(f"{name:<11} {g['clips']:>5} {g['frames']:>7} {fps:>14.0f} {limit_fps:>7.0f} "
              f"{fps / limit_fps:>8.3f} {solves:>13.2f} {worst:>11.2f}")  # fmt: skip
        agg = g.pop("aggregate")
        g["quality"] = {k: v for k, v in agg.items() if isinstance(v, dict)}
        report["groups"][name] = g
    targets = check_targets(
        {**groups["locomotion"]["quality"], "throughput_frames_per_s_per_core":
         groups["locomotion"]["throughput_frames_per_s_per_core"]}
    )  # fmt: skip
    report["targets_locomotion"] = targets
    for t in targets:
        print(f"  {t['metric']:<36} {t['stat']:<5} {t['value']!s:<22} limit {t['limit']}  "
              f"{'ok' if t['ok'] else 'MISS'}")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
