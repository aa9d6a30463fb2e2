"""Retarget one human clip to the G1: scale fit, targets, mink IK, smoothing, kinematics, metrics.

``retarget_human`` is the pure per-clip function every backend (in-process, process pool, Ray)
calls; it reads no files and writes none.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from runlab.pipeline.retarget.config import RetargetConfig
from runlab.pipeline.retarget.ik import ClipIK, IKDivergedError
from runlab.pipeline.retarget.kinematics import MotionKinematics, compute_kinematics
from runlab.pipeline.retarget.quality import quality_metrics
from runlab.pipeline.retarget.scale_fit import ScaleFit, fit_scale
from runlab.pipeline.retarget.smoothing import smooth_qpos
from runlab.pipeline.retarget.targets import IKTargets, build_targets
from runlab.pipeline.sources.human_skeleton import HumanSkeletonMotion
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import G1


@dataclass(frozen=True)
class RetargetResult:
    motion: RobotMotion
    kinematics: MotionKinematics
    contacts: np.ndarray  # (T, 2) human foot contacts at the output rate
    targets: IKTargets
    scale: ScaleFit
    metrics: dict[str, Any]


def retarget_human(
    human: HumanSkeletonMotion,
    config: RetargetConfig,
    g1: G1,
    ik: ClipIK | None = None,
    *,
    lock_feet: bool = True,
) -> RetargetResult:
    """Retarget a human skeleton clip already sampled at the output rate."""
    fps = float(config.raw["output_fps"])
    if abs(human.fps - fps) > 1e-6:
        raise ValueError(f"{human.source}: expected {fps} Hz input, got {human.fps}")
    ik = ik or ClipIK(config, g1)
    fit = fit_scale(human, g1, config)
    targets = build_targets(human, fit, config, g1)
    if not lock_feet:
        targets = _unlocked(targets)
    result = ik.solve(targets, fps)
    tic = time.perf_counter()
    sm = config.section("smoothing")
    qpos = result.qpos
    if sm.get("joints_cutoff_hz", 0.0) > 0:
        qpos = smooth_qpos(qpos, fps, sm["joints_cutoff_hz"], sm["order"], g1.lower, g1.upper)
    compute_seconds = result.solve_seconds + time.perf_counter() - tic
    kin = compute_kinematics(qpos, fps, g1)
    metrics = quality_metrics(qpos, kin, g1, targets.contacts, targets.body_names, targets.position)
    divergence = config.section("ik")["divergence_error_m"] * 1000
    if metrics["keypoint_error_mm"] > divergence:
        raise IKDivergedError(
            f"mean keypoint error {metrics['keypoint_error_mm']:.0f} mm exceeds {divergence:.0f} mm"
        )
    metrics |= {
        "throughput_fps": float(qpos.shape[0] / compute_seconds),
        "ik_iterations_mean": float(result.iterations.mean()),
        "ik_converged_pct": float(result.converged.mean() * 100),
        "ik_iteration_ms": float(result.iteration_seconds * 1000),
        "ground_offset_m": float(targets.ground_offset),
    }
    if result.step_limited is not None:  # the continuity check: where the frame limit engaged
        limited = result.step_limited
        metrics["continuity_limited_pct"] = float(limited.mean() * 100)
        metrics["continuity_first_s"] = float(np.argmax(limited) / fps) if limited.any() else -1.0
    motion = RobotMotion(
        source=human.source,
        source_format=human.source_format,
        fps=fps,
        root_pos=qpos[:, :3],
        root_quat=qpos[:, 3:7],
        joint_pos=qpos[:, 7:],
        joint_names=g1.joint_names,
        meta={"subject": human.subject, **human.meta},
    )
    return RetargetResult(motion, kin, targets.contacts, targets, fit, metrics)


def _unlocked(targets: IKTargets) -> IKTargets:
    """The same targets without foot locking (the naive per-frame baseline)."""
    from dataclasses import replace

    return replace(targets, position=targets.scaled_position.copy())
