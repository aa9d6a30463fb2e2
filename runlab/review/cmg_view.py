"""The CMG sweep view: generated motion under a command ramp and a command grid, with stored data
at the same commands walking beside it.

The ramp robot is one G1 moved by per-body transforms. The grid is two instanced robot sets (one
set of shapes each, drawn once per lane): the generated robots in one colour, the data robots in
another, each data robot beside its generated twin, lanes side by side.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from runlab.review import blueprint as bp
from runlab.review.cmg_sweep import CMGSweep, MotionLane, integrate_root
from runlab.review.config import ReviewConfig
from runlab.review.recording import rrd_recording
from runlab.review.robot_log import log_robot, send_body_poses, send_instance_poses
from runlab.review.robot_model import RobotGeometry, body_poses
from runlab.review.timeline import Timeline, send_scalars
from runlab.robot import G1


def lane_qpos(
    lane: MotionLane, fps: float, height: float, offset_y: float = 0.0, treadmill: bool = False
) -> np.ndarray:
    """(T, 36) configuration of a lane: its own root if stored, else one integrated from its
    command; shifted sideways by ``offset_y``; held at the origin on a ``treadmill``."""
    if lane.root_pos is not None and lane.root_quat is not None:
        pos, quat = np.asarray(lane.root_pos, np.float64), np.asarray(lane.root_quat, np.float64)
    else:
        pos, quat = integrate_root(np.asarray(lane.command, np.float64), fps, height)
    if treadmill:
        pos = pos * np.array([0.0, 0.0, 1.0])
    pos = pos + np.array([0.0, offset_y, 0.0])
    return np.concatenate([pos, quat, np.asarray(lane.joint_pos, np.float64)], axis=1)


def _poses(g1: G1, qpos: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(T, K, B, 3) and (T, K, B, 4) for K lanes of equal length."""
    out = [body_poses(g1.mj_model, q) for q in qpos]
    return np.stack([p for p, _ in out], axis=1), np.stack([q for _, q in out], axis=1)


def _labels(rec: rr.RecordingStream, timeline: Timeline, pelvis: np.ndarray, text: list[str]):
    """Lane labels floating above each generated robot's pelvis: (T, K, 3)."""
    n, k = pelvis.shape[:2]
    rec.log(
        bp.GRID_LABELS,
        rr.Points3D.from_fields(labels=text, radii=[0.001], show_labels=True),
        static=True,
    )
    above = pelvis + np.array([0.0, 0.0, 0.75])
    rec.send_columns(
        bp.GRID_LABELS,
        indexes=timeline.columns(),
        columns=rr.Points3D.columns(positions=above.reshape(n * k, 3)).partition([k] * n),
    )


def cmg_markdown(sweep: CMGSweep, config: ReviewConfig, notes: list[str]) -> str:
    c = config.section("cmg")
    src = "\n".join(f"- {k}: `{v}`" for k, v in sorted(sweep.source.items()))
    lines = [
        "# CMG sweep",
        "",
        src or "- source: arrays given directly",
        "",
        f"ramp: vx 0 → {c['ramp_peak']} → 0 m/s over {sweep.ramp.n_frames / sweep.fps:.1f} s"
        + (" (on a treadmill: the root stays at the origin)" if c["ramp_treadmill"] else ""),
        "",
        "| lane | generated | data beside it |",
        "|---|---|---|",
    ]
    for k, (g, d) in enumerate(zip(sweep.grid, sweep.data, strict=True)):
        lines.append(f"| {k} | {g.label} | {d.label if d else 'none within tolerance'} |")
    lines += [
        "",
        "Generated roots are integrated from the command (the generator makes joints "
        "only); data robots keep their stored root, re-anchored to the lane start.",
    ]
    if notes:
        lines += ["", "## Notes", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def record_cmg(
    path: Path,
    sweep: CMGSweep,
    geometry: RobotGeometry,
    g1: G1,
    config: ReviewConfig,
    notes: list[str] | None = None,
) -> dict[str, Any]:
    """Write the sweep view to ``path``; returns what it holds."""
    c = config.section("cmg")
    notes = list(notes or [])
    height = float(g1.default_qpos()[2])
    lengths = {lane.n_frames for lane in sweep.grid} | {
        d.n_frames for d in sweep.data if d is not None
    }
    if len(lengths) > 1:
        raise ValueError(f"grid lanes must have one length, got {sorted(lengths)}")
    ramp_tl = Timeline.at_rate(sweep.ramp.n_frames, sweep.fps)
    spacing, side = float(c["lane_spacing_m"]), float(c["data_offset_m"])
    ramp_q = lane_qpos(sweep.ramp, sweep.fps, height, treadmill=bool(c["ramp_treadmill"]))
    pos, quat = body_poses(g1.mj_model, ramp_q)
    offsets = [-k * spacing for k in range(len(sweep.grid))]
    gen_q = [lane_qpos(g, sweep.fps, height, y) for g, y in zip(sweep.grid, offsets, strict=True)]
    data_q = [
        lane_qpos(d, sweep.fps, height, y + side)
        for d, y in zip(sweep.data, offsets, strict=True)
        if d is not None
    ]
    grid_tl = Timeline.at_rate(sweep.grid[0].n_frames, sweep.fps) if sweep.grid else None
    roots = np.concatenate([q[:, :3] for q in gen_q + data_q]) if gen_q else ramp_q[:, :3]
    layout = bp.cmg_blueprint(bp.eye_for(ramp_q[:, :3]), bp.eye_for(roots))
    with rrd_recording(path, "cmg", "CMG sweep", layout) as rec:
        log_robot(rec, bp.RAMP_ROBOT, geometry, config.color("generated"))
        send_body_poses(rec, bp.RAMP_ROBOT, geometry, ramp_tl, pos, quat)
        send_scalars(rec, bp.RAMP_COMMAND, ramp_tl, sweep.ramp.command, ["vx", "vy", "wz"])
        idx = [g1.joint_index(j) for j in c["ramp_joints"]]
        send_scalars(rec, bp.RAMP_JOINTS, ramp_tl, sweep.ramp.joint_pos[:, idx], c["ramp_joints"])
        if gen_q and grid_tl is not None:
            gpos, gquat = _poses(g1, gen_q)
            log_robot(rec, bp.GRID_GENERATED, geometry, config.color("generated"))
            send_instance_poses(rec, bp.GRID_GENERATED, geometry, grid_tl, gpos, gquat)
            pelvis = gpos[:, :, geometry.body_names.index("pelvis")]
            _labels(rec, grid_tl, pelvis, [g.label for g in sweep.grid])
        if data_q and grid_tl is not None:
            dpos, dquat = _poses(g1, data_q)
            log_robot(rec, bp.GRID_DATA, geometry, config.color("data"))
            send_instance_poses(rec, bp.GRID_DATA, geometry, grid_tl, dpos, dquat)
        rec.log(
            bp.CMG_INFO,
            rr.TextDocument(cmg_markdown(sweep, config, notes), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
    return {
        "path": str(path),
        "ramp_frames": sweep.ramp.n_frames,
        "grid_lanes": len(sweep.grid),
        "data_lanes": len(data_q),
        "source": sweep.source,
        "notes": notes,
    }
