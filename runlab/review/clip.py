"""The clip view: one stored clip with the human it came from, its labels and its quality.

3D: the G1 (from the MJCF) moving as stored, the scaled human's mapped joints and bones, the IK
targets, and a marker under each foot in contact. Plots: the command labels (vx, vy, ωz), the
foot contacts, and per-frame quality signals. Text: the clip's row (class, acceptance and reasons,
stored metrics, scale fit) and its motion-class segments on the timeline.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from runlab.review import blueprint as bp
from runlab.review import clip_metrics
from runlab.review.clip_data import StoredClip
from runlab.review.config import ReviewConfig
from runlab.review.human import HumanOverlay
from runlab.review.recording import rrd_recording
from runlab.review.robot_log import log_robot, send_body_poses
from runlab.review.robot_model import RobotGeometry, body_poses
from runlab.review.timeline import Timeline, send_scalars
from runlab.robot import G1

FEET = ("left_ankle_roll_link", "right_ankle_roll_link")


def _points(
    rec: rr.RecordingStream, path: str, timeline: Timeline, pos: np.ndarray, color, radius: float
) -> None:
    """(T, K, 3) points, K per frame, in one column send; style logged once."""
    n, k = pos.shape[:2]
    rec.log(path, rr.Points3D.from_fields(colors=[color], radii=[radius]), static=True)
    columns = rr.Points3D.columns(positions=pos.reshape(n * k, 3)).partition([k] * n)
    rec.send_columns(path, indexes=timeline.columns(), columns=columns)


def log_human(
    rec: rr.RecordingStream, timeline: Timeline, overlay: HumanOverlay, config: ReviewConfig
) -> None:
    scaled = overlay.scaled[: len(timeline)]
    _points(rec, bp.HUMAN_SCALED, timeline, scaled, config.color("human_scaled"), 0.025)
    _points(
        rec,
        bp.HUMAN_TARGETS,
        timeline,
        overlay.targets[: len(timeline)],
        config.color("human_targets"),
        0.015,
    )
    n, e = scaled.shape[0], overlay.bones.shape[0]
    if e:
        strips = scaled[:, overlay.bones].reshape(n * e, 2, 3)
        rec.log(
            bp.HUMAN_BONES,
            rr.LineStrips3D.from_fields(colors=[config.color("human_scaled")], radii=[0.008]),
            static=True,
        )
        rec.send_columns(
            bp.HUMAN_BONES,
            indexes=timeline.columns(),
            columns=rr.LineStrips3D.columns(strips=strips).partition([e] * n),
        )


def log_contacts(
    rec: rr.RecordingStream,
    timeline: Timeline,
    contact: np.ndarray,
    feet_pos: np.ndarray,
    config: ReviewConfig,
) -> None:
    """Foot contacts as 0/1 series and, in 3D, a marker on the floor under each foot in contact."""
    on = contact > 0.5
    send_scalars(rec, bp.CONTACT, timeline, contact, ["left", "right"])
    ground = feet_pos.copy()
    ground[..., 2] = 0.0
    rec.log(
        bp.CONTACTS,
        rr.Points3D.from_fields(colors=[config.color("contact")], radii=[0.04]),
        static=True,
    )
    rec.send_columns(
        bp.CONTACTS,
        indexes=timeline.columns(),
        columns=rr.Points3D.columns(positions=ground[on].reshape(-1, 3)).partition(on.sum(axis=1)),
    )


def log_quality(
    rec: rr.RecordingStream,
    timeline: Timeline,
    clip: StoredClip,
    g1: G1,
    pos: np.ndarray,
    body_names: tuple[str, ...],
    overlay: HumanOverlay | None,
    config: ReviewConfig,
) -> list[str]:
    """Per-frame quality series; returns their names."""
    q = clip.columns["joint_pos"]
    series = {
        "sole_height_mm": (clip.columns["sole_height"] * 1000.0, ["left", "right"]),
        "joint_limit_violations": (clip_metrics.joint_limit_violations(q, g1), None),
        "joint_step_rad": (clip_metrics.joint_step_rad(q), None),
    }
    if overlay is not None:
        err = clip_metrics.keypoint_error_mm(pos, body_names, overlay)
        series["keypoint_error_mm"] = (err, ["all mapped bodies", "feet + pelvis"])
    if config.section("clips")["self_collision"]:
        series["self_collision"] = (clip_metrics.self_collision(clip), None)
    for name, (values, names) in series.items():
        send_scalars(rec, f"{bp.QUALITY}/{name}", timeline, values, names)
    return sorted(series)


def log_segments(rec: rr.RecordingStream, timeline: Timeline, segments: list[dict]) -> None:
    """Motion-class segments as log lines at their first frame (e.g. ``walk 1.28 m/s``)."""
    segments = [s for s in segments or [] if 0 <= int(s["start"]) < len(timeline)]
    if not segments:
        return
    starts = np.array([int(s["start"]) for s in segments])
    text = [
        f"{s['motion_class']}: frames {s['start']}-{s['stop']}, "
        f"{s.get('speed_mean') or 0.0:.2f} m/s, duty {s.get('duty_factor') or 0.0:.2f}"
        for s in segments
    ]
    rec.send_columns(
        bp.SEGMENTS,
        indexes=timeline.subset(starts).columns(),
        columns=rr.TextLog.columns(text=text, level=["INFO"] * len(text)),
    )


def clip_markdown(clip: StoredClip, notes: list[str]) -> str:
    row = clip.row
    lines = [
        f"# {clip.clip_id}",
        "",
        f"store version **{clip.version}** · {clip.n_frames} frames at {clip.fps:g} Hz · "
        f"class **{row.get('motion_class')}** · "
        + ("accepted" if row.get("accepted") else "**rejected**")
        + (f" · mirror of `{row.get('mirror_of')}`" if row.get("mirror") else ""),
        "",
        f"source: `{row.get('source_file')}` ({row.get('source_format')}, subject "
        f"{row.get('subject')})",
    ]
    if row.get("reject_reasons"):
        lines += ["", "## Rejected because", *[f"- {r}" for r in row["reject_reasons"]]]
    metrics = {k[2:]: v for k, v in sorted(row.items()) if k.startswith("q_") and v is not None}
    if metrics:
        lines += ["", "## Quality (stored)", "", "| metric | value |", "|---|---|"]
        lines += [f"| {k} | {v:.4g} |" for k, v in metrics.items()]
    if row.get("scale_fit"):
        fit = (
            json.loads(row["scale_fit"]) if isinstance(row["scale_fit"], str) else row["scale_fit"]
        )
        scales = ", ".join(f"{g} {s:.3f}" for g, s in (fit.get("scales") or {}).items())
        lines += ["", f"scale fit: {scales} (rms residual {fit.get('rms_residual_mm')} mm)"]
    if notes:
        lines += ["", "## Notes", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def record_clip(
    path: Path,
    clip: StoredClip,
    geometry: RobotGeometry,
    g1: G1,
    config: ReviewConfig,
    overlay: HumanOverlay | None = None,
    notes: list[str] | None = None,
) -> dict[str, Any]:
    """Write the clip view of ``clip`` to ``path``; returns what it holds."""
    notes = list(notes or [])
    timeline = Timeline.at_rate(clip.n_frames, clip.fps)
    if overlay is not None:
        notes += list(overlay.notes)
        if overlay.n_frames != clip.n_frames:
            notes.append(
                f"the recomputed human has {overlay.n_frames} frames, the clip "
                f"{clip.n_frames}: the overlay is trimmed"
            )
            n = min(overlay.n_frames, clip.n_frames)
            timeline = Timeline.at_rate(n, clip.fps)
            overlay = overlay.trimmed(n)
    n = len(timeline)
    qpos = clip.qpos[:n]
    pos, quat = body_poses(g1.mj_model, qpos)
    names = geometry.body_names
    layout = bp.clip_blueprint(bp.eye_for(qpos[:, :3]))
    with rrd_recording(path, "clip", f"clip {clip.clip_id} (v{clip.version})", layout) as rec:
        log_robot(rec, bp.ROBOT, geometry)
        send_body_poses(rec, bp.ROBOT, geometry, timeline, pos, quat)
        if overlay is not None:
            log_human(rec, timeline, overlay, config)
        feet = pos[:, [names.index(f) for f in FEET]]
        log_contacts(rec, timeline, clip.columns["contact"][:n], feet, config)
        send_scalars(rec, bp.COMMAND, timeline, clip.columns["command"][:n], ["vx", "vy", "wz"])
        sub = _trimmed(clip, n)
        quality = log_quality(rec, timeline, sub, g1, pos, names, overlay, config)
        log_segments(rec, timeline, clip.row.get("segments") or [])
        rec.log(
            bp.CLIP_INFO,
            rr.TextDocument(clip_markdown(clip, notes), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
    return {
        "clip_id": clip.clip_id,
        "path": str(path),
        "frames": n,
        "human": overlay is not None,
        "quality_series": quality,
        "notes": notes,
    }


def _trimmed(clip: StoredClip, n: int) -> StoredClip:
    if n == clip.n_frames:
        return clip
    from dataclasses import replace

    return replace(clip, columns={k: v[:n] for k, v in clip.columns.items()})
