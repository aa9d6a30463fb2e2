"""The per-clip unit of work shared by every backend: read, retarget (or import), measure.

``process_clip`` takes and returns plain picklable data, so it runs unchanged in-process, in a
spawn process pool or as a Ray task. It never touches the clip store.
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from runlab.pipeline.errors import MotionFileError, SkippedFile
from runlab.pipeline.sources.formats import _checks

_IK_CACHE: dict[str, Any] = {}


@dataclass(frozen=True)
class ClipJob:
    path: Path
    clip_id: str
    sha256: str
    kind: str  # "amass" | "bvh" | "robot"
    config_raw: dict[str, Any]
    body_models: Path | None
    body_models_synthetic: bool
    # AMASS clips: "<folder or synthetic>#<fingerprint of the model files>", part of the skip key
    body_model_key: str | None = None
    bvh_map: Any = None  # a bvh_rig.RigMapping (retarget --bvh-map), for BVH clips


@dataclass
class ClipOutcome:
    clip_id: str
    row: dict[str, Any]
    frames: dict[str, np.ndarray] | None = None
    fps: float = 50.0
    seconds: float = 0.0
    error: str | None = None


def clip_id_for(path: Path, root: Path) -> str:
    rel = path.relative_to(root) if path.is_relative_to(root) else Path(path.name)
    stem = rel.with_suffix("").as_posix()
    for suffix in ("_poses", "_stageii"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    return stem


def _config(raw: dict[str, Any]):
    from runlab.pipeline.retarget.config import config_from_raw

    return config_from_raw(raw)


def _human_skeleton(job: ClipJob, fps: float):
    if job.kind == "amass":
        from runlab.pipeline.sources.amass import read_amass
        from runlab.pipeline.sources.body_model import BodyModel
        from runlab.pipeline.sources.human_amass import skeleton_motion
        from runlab.pipeline.sources.resample import resample

        if job.body_models is None:
            raise ValueError(f"{job.path}: an AMASS clip needs a body-model folder, none was given")
        raw = read_amass(job.path)
        motion = resample(raw, fps)
        _checks.require_resampled_frames(job.path, raw.n_frames, raw.fps, motion.n_frames, fps)
        model = BodyModel.load(job.body_models, motion.model_type, motion.gender,
                               motion.betas.shape[0])  # fmt: skip
        return skeleton_motion(motion, model)
    from runlab.pipeline.sources.formats.bvh import read_bvh
    from runlab.pipeline.sources.human_skeleton import resample_skeleton

    raw_bvh = read_bvh(job.path, job.bvh_map)
    _require_body_joints(job, raw_bvh)
    skeleton = resample_skeleton(raw_bvh, fps)
    _checks.require_resampled_frames(
        job.path, raw_bvh.n_frames, raw_bvh.fps, skeleton.n_frames, fps
    )
    return skeleton


def _require_body_joints(job: ClipJob, human) -> None:
    """Every human joint the body map and the foot contacts use, before any IK: one line."""
    from runlab.pipeline.retarget.config import config_from_raw
    from runlab.pipeline.sources.formats.bvh_rig import not_mapped

    config = config_from_raw(job.config_raw)
    needed = [b.human for b in config.bodies] + [f"{s}_{j}" for s in ("left", "right")
                                                  for j in ("ankle", "foot")]  # fmt: skip
    missing = [n for n in dict.fromkeys(needed) if n not in human.joint_names]
    if missing:
        raise not_mapped(job.path, list(human.meta.get("bvh_joint_names", [])), missing)


def _robot_columns(result_motion, kin, contact) -> dict[str, np.ndarray]:
    return {
        "root_pos": result_motion.root_pos,
        "root_quat": result_motion.root_quat,
        "joint_pos": result_motion.joint_pos,
        "joint_vel": kin.joint_vel,
        "command": kin.command,
        "contact": contact.astype(np.float32),
        "sole_height": kin.sole_height,
        "body_pos": kin.body_pos.reshape(kin.body_pos.shape[0], -1),
    }


def _base_row(job: ClipJob) -> dict[str, Any]:
    return {
        "clip_id": job.clip_id,
        "status": "failed",
        "source_file": str(job.path),
        "source_sha256": job.sha256,
        "source_format": job.kind,
        "mirror": False,
        "accepted": True,
        "reject_reasons": [],
        "motion_class": "unclassified",
        "body_model": job.body_model_key,
    }


def lost_outcome(job: ClipJob, reason: str) -> ClipOutcome:
    """The failed outcome of a clip whose worker process died."""
    row = _base_row(job)
    row["retarget_config_hash"] = _config_hash(job.config_raw)
    row["error"] = f"{job.path}: {reason}"
    return ClipOutcome(job.clip_id, row, None, error=row["error"])


def _config_hash(raw: dict[str, Any]) -> str:
    from runlab.config import config_hash

    return config_hash(raw)


def process_clip(job: ClipJob) -> ClipOutcome:
    from runlab.robot import load_g1

    start = time.perf_counter()
    row = _base_row(job)
    try:
        row["retarget_config_hash"] = _config_hash(job.config_raw)
        g1 = load_g1()
        config = _config(job.config_raw)
        fps = float(config.raw["output_fps"])
        if job.kind == "robot":
            columns, meta, metrics = _import_robot(job, g1, fps)
        else:
            columns, meta, metrics = _retarget(job, config, g1, fps)
        row.update(meta)
        row.update(
            status="ok",
            metrics=metrics,
            fps=fps,
            n_frames=int(columns["joint_pos"].shape[0]),
            duration=(columns["joint_pos"].shape[0] - 1) / fps,
            joint_names=list(g1.joint_names),
        )
        return ClipOutcome(job.clip_id, row, columns, fps, time.perf_counter() - start)
    except SkippedFile as exc:
        row["error"] = f"skipped: {exc.reason}"
        return ClipOutcome(job.clip_id, row, None, seconds=time.perf_counter() - start,
                           error=row["error"])  # fmt: skip
    except MotionFileError as exc:
        row["error"] = str(exc)
    except Exception as exc:  # one bad clip must not stop the batch: record it with its reason
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row["error"] = f"{job.path}: {type(exc).__name__}: {exc} (at {last.filename}:{last.lineno})"
    return ClipOutcome(job.clip_id, row, None, seconds=time.perf_counter() - start,
                       error=row["error"])  # fmt: skip


def _retarget(job: ClipJob, config, g1, fps: float):
    from runlab.pipeline.retarget.clip import retarget_human
    from runlab.pipeline.retarget.ik import ClipIK

    human = _human_skeleton(job, fps)
    ik = _IK_CACHE.get(config.hash)
    if ik is None:
        ik = _IK_CACHE[config.hash] = ClipIK(config, g1)
    result = retarget_human(human, config, g1, ik)
    columns = _robot_columns(result.motion, result.kinematics, result.contacts)
    meta = {
        "subject": human.subject,
        "gender": str(human.meta.get("gender", "")),
        "source_format": human.source_format,
        "scale_fit": result.scale.as_dict(),
    }
    if "rig" in human.meta:
        meta["source_skeleton"] = json.dumps(human.meta["rig"], sort_keys=True)
    return columns, meta, result.metrics


def _import_robot(job: ClipJob, g1, fps: float):
    from runlab.pipeline.retarget.contacts import foot_contacts
    from runlab.pipeline.retarget.floor_repair import floor_lift
    from runlab.pipeline.retarget.kinematics import compute_kinematics
    from runlab.pipeline.retarget.quality import quality_metrics
    from runlab.pipeline.sources.formats import read_robot_motion
    from runlab.pipeline.sources.formats.resample_robot import resample_robot_motion

    raw = read_robot_motion(job.path)
    motion = resample_robot_motion(raw, fps).reordered(g1.joint_names)
    _checks.require_resampled_frames(job.path, raw.n_frames, raw.fps, motion.n_frames, fps)
    cfg = job.config_raw["contacts"]

    def soles_and_contacts(m):
        # No human source: contacts come from the robot's own soles (same rule as for humans).
        k = compute_kinematics(m.qpos, fps, g1)
        c = np.column_stack([
            foot_contacts(
                k.foot_pos[:, s : s + 1], fps, cfg["height_on"], cfg["height_off"],
                cfg["speed_on"], cfg["speed_off"], cfg["min_frames"], cfg["ground_percentile"],
            )[0]
            for s in range(2)
        ])  # fmt: skip
        return k, c

    kin, contact = soles_and_contacts(motion)
    repairs: dict[str, float] = {}
    repair_cfg = job.config_raw.get("import_repair", {})
    offset = ground_offset(kin.sole_height, contact, repair_cfg)
    if offset is not None:
        motion = motion.shifted_up(-offset)
        kin, contact = soles_and_contacts(motion)
        repairs["ground_offset_m"] = round(-offset, 4)
    lifted = floor_lift(kin.sole_height, fps, repair_cfg)
    if lifted.frames:
        motion = dataclasses.replace(motion, root_pos=lifted.applied(motion.root_pos))
        kin, contact = soles_and_contacts(motion)
        repairs |= lifted.as_repairs()
    metrics = quality_metrics(motion.qpos, kin, g1, contact)
    columns = _robot_columns(motion, kin, contact)
    subject = robot_motion_subject(job.path, job.config_raw.get("import", {}))
    meta = {"source_format": motion.source_format, "subject": subject}
    if repairs:
        meta["repairs"] = json.dumps(repairs, sort_keys=True)
    return columns, meta, metrics


def robot_motion_subject(path: Path, cfg: dict) -> str:
    """The split unit of an imported G1 clip: its folder and its motion, the file name without a
    trailing take code (``[import] take_code``), so the takes of one motion share a split."""
    pattern = cfg.get("take_code", "")
    motion = re.sub(pattern, "", path.stem) if pattern else path.stem
    return f"{path.parent.name}/{motion or path.stem}"


def ground_offset(sole_height: np.ndarray, contact: np.ndarray, cfg: dict) -> float | None:
    """Height (m) of the floor the clip's soles stand on, when ``[import_repair]`` would remove
    it: the median over contact frames of the lowest sole in contact, if its size is within
    (tolerance_m, max_offset_m]; None otherwise (or with no contact frames)."""
    if not cfg.get("ground_offset", False) or not contact.any():
        return None
    lowest = np.where(contact, sole_height, np.inf).min(axis=1)
    level = float(np.median(lowest[np.isfinite(lowest)]))
    if cfg["tolerance_m"] < abs(level) <= cfg["max_offset_m"]:
        return level
    return None
