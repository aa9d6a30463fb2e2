"""Gait statistics measured from AMASS-format files: contacts, cadence, duty factor, skate.

Why from the files: the fixtures claim human gait, so the claim is checked the way any clip would
be, through the project's own forward kinematics on what was written to disk, not through the
generator's internal plan. Foot contacts come from the FK ankle and toe-ball joints (sole height
and speed thresholds with hysteresis); the body's velocity is the pelvis's, averaged over one
local stride so that it reads as the commanded speed rather than the within-step ripple (ranges
therefore cover the frames where a whole stride fits, half a stride in from each end).
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from runlab.config import load_toml
from runlab.pipeline import skeleton, smpl_fk
from runlab.pipeline.amass import read_amass
from runlab.pipeline.body_model import BodyModel
from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.synthetic_body import synthetic_template_joints

PELVIS, N_BODY = 0, 22
FEET = {"left": (7, 10), "right": (8, 11)}  # (ankle, toe ball)
WRISTS = {"left": 20, "right": 21}
ANKLES = {"left": 7, "right": 8}


def _config(config: dict | None) -> dict:
    cfg = config if config is not None else load_toml("fixtures.toml")
    return {"stats": cfg["stats"], "toe_height": float(cfg["foot"]["toe_height"])}


def load_clip(path: Path, body_model_folder: Path | None = None) -> dict[str, Any]:
    """Read an AMASS SMPL-H file (``read_amass``) and run FK on its body joints.

    The rest skeleton is the body model's for the file's betas and gender: from the model files
    in ``body_model_folder`` (``BodyModel``), or, without one, runlab's synthetic body model
    computed directly (the same numbers its files hold). Only the 22 body joints are posed: the
    hands move none of them, and the chain is smplx's (``smpl_fk``) either way.
    """
    motion = read_amass(path)
    if motion.model_type != "smplh":
        raise MotionFileError(
            path, "poses", f"gait statistics need SMPL-H, got {motion.model_type}"
        )
    if body_model_folder is not None:
        bm = BodyModel.load(Path(body_model_folder), "smplh", motion.gender)
        rest, parents = bm.rest_joints(motion.betas), bm.parents.copy()
    else:
        rest = synthetic_template_joints("smplh", motion.gender, motion.betas)
        parents = skeleton.parents("smplh")
    rot = motion.rotations[:, :N_BODY]
    joints = smpl_fk.joint_positions(rest[:N_BODY], parents[:N_BODY], rot, motion.trans)
    return {
        "joints": joints,
        "root": Rotation.from_rotvec(rot[:, 0]).as_matrix(),
        "rest": rest,
        "fps": float(motion.fps),
        "gender": motion.gender,
    }


def _hysteresis(enter: np.ndarray, leave: np.ndarray) -> np.ndarray:
    """A contact state that switches on only when ``enter`` and off only when ``leave`` holds,
    so a foot hovering near one threshold does not flicker."""
    state = bool(enter[0])
    out = np.zeros(enter.shape, dtype=bool)
    for i in range(enter.size):
        state = (not leave[i]) if state else bool(enter[i])
        out[i] = state
    return out


def _still_speed(x: np.ndarray, fps: float) -> np.ndarray:
    """The smaller of the backward and forward difference speeds: a joint that has just
    landed or is about to lift off reads as still on its first and last ground frame (a
    central difference would smear the swing into them)."""
    step = np.linalg.norm(np.diff(x, axis=0), axis=-1) * fps
    pad = np.concatenate([step[:1], step, step[-1:]], axis=0)
    return np.minimum(pad[:-1], pad[1:])


def _sole_height(rest: np.ndarray, joint: int, toe: int, toe_height: float) -> float:
    """A foot joint's height above the sole with the foot flat (as in the rest pose)."""
    return toe_height + float(rest[joint, 1] - rest[toe, 1])


def _contacts(clip: dict, cfg: dict) -> dict[str, dict[str, np.ndarray]]:
    """Per foot: per-joint contact, foot contact, sole heights and horizontal positions."""
    st, fps, joints = cfg["stats"], clip["fps"], clip["joints"]
    out = {}
    for side, (ankle, toe) in FEET.items():
        idx = [ankle, toe]
        sole = np.array([_sole_height(clip["rest"], j, toe, cfg["toe_height"]) for j in idx])
        height = joints[:, idx, 2] - sole
        speed = _still_speed(joints[:, idx], fps)
        enter = (height < st["contact_on_height"]) & (speed < st["contact_on_speed"])
        leave = (height > st["contact_off_height"]) | (speed > st["contact_off_speed"])
        joint_contact = np.stack([_hysteresis(enter[:, k], leave[:, k]) for k in (0, 1)], 1)
        out[side] = {
            "joint_contact": joint_contact,
            "contact": joint_contact.any(axis=1),
            "height": height,
            "xy": joints[:, idx, :2],
        }
    return out


def _skate(feet: dict, fps: float) -> dict[str, float | None]:
    """Sliding of stance feet: horizontal speed between consecutive frames that are both in
    contact, of the foot's lowest contact joint (the part on the ground), and of the ankle."""
    per_side, points, ankles = {}, [], []
    for side, f in feet.items():
        pair = f["contact"][:-1] & f["contact"][1:]
        h = np.where(f["joint_contact"], f["height"], np.inf)[:-1]
        low = np.argmin(h, axis=1)
        step = np.linalg.norm(np.diff(f["xy"], axis=0), axis=-1) * fps  # (N-1, 2)
        s = step[np.arange(low.size), low][pair]
        per_side[side] = float(s.mean()) if s.size else None
        points.append(s)
        ankle_pair = f["joint_contact"][:-1, 0] & f["joint_contact"][1:, 0]
        ankles.append(step[ankle_pair, 0])
    speeds, ankle = np.concatenate(points), np.concatenate(ankles)

    def cm(x: float | None) -> float | None:
        return None if x is None else round(100.0 * x, 3)

    return {
        "stance_skate_cm_s": cm(float(speeds.mean())) if speeds.size else None,
        "stance_skate_p95_cm_s": cm(float(np.percentile(speeds, 95))) if speeds.size else None,
        "stance_skate_left_cm_s": cm(per_side["left"]),
        "stance_skate_right_cm_s": cm(per_side["right"]),
        "ankle_joint_skate_cm_s": cm(float(ankle.mean())) if ankle.size else None,
    }


def _stride_period(feet: dict, n: int, fps: float, st: dict) -> np.ndarray:
    """Local stride period in frames, interpolated between measured same-foot strikes."""
    mids, periods = [], []
    for side in FEET:
        for i, j in itertools.pairwise(_onsets(feet[side]["contact"])):
            if (j - i) / fps <= 2 * st["max_step_s"]:
                mids.append(0.5 * (i + j))
                periods.append(float(j - i))
    if not mids:
        return np.full(n, st["default_stride_s"] * fps)
    order = np.argsort(mids)
    return np.interp(np.arange(n), np.asarray(mids)[order], np.asarray(periods)[order])


def _stride_mean(x: np.ndarray, period: np.ndarray) -> np.ndarray:
    """Centred average over one local stride: removes every gait harmonic (pelvis yaw wobble,
    sway, speed ripple) and keeps ramps. NaN where a full stride does not fit in the clip."""
    n = x.size
    csum = np.concatenate([[0.0], np.cumsum(x)])  # csum(k) = sum of x[:k]
    lo = np.arange(n) + 0.5 - 0.5 * period
    hi = np.arange(n) + 0.5 + 0.5 * period
    grid = np.arange(n + 1)
    out = (np.interp(hi, grid, csum) - np.interp(lo, grid, csum)) / period
    return np.where((lo >= 0) & (hi <= n), out, np.nan)


def _body_velocity(clip: dict, period: np.ndarray) -> dict[str, np.ndarray]:
    """Heading-frame pelvis velocity and yaw rate: raw, and averaged over a stride."""
    fps = clip["fps"]
    fwd = clip["root"][:, :, 2]  # SMPL +z (the body's front) in the world
    yaw = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
    vel = np.gradient(clip["joints"][:, PELVIS, :2], 1.0 / fps, axis=0)
    c, s = np.cos(yaw), np.sin(yaw)
    vx = _stride_mean(c * vel[:, 0] + s * vel[:, 1], period)
    vy = _stride_mean(-s * vel[:, 0] + c * vel[:, 1], period)
    return {
        "vx": vx,
        "vy": vy,
        "speed": np.hypot(vx, vy),
        "raw_speed": np.linalg.norm(vel, axis=1),
        "yaw_rate": _stride_mean(np.gradient(yaw, 1.0 / fps), period),
        "yaw": yaw,
    }


def _onsets(contact: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.diff(contact.astype(np.int8)) == 1) + 1


def _gait_events(feet: dict, body: dict, fps: float, st: dict) -> tuple[list, list]:
    """Steps (alternating foot strikes) and strides (same-foot strike to strike)."""
    both = feet["left"]["contact"] | feet["right"]["contact"]
    events = sorted((int(i), side) for side in FEET for i in _onsets(feet[side]["contact"]))
    steps = []
    for (i, a), (j, b) in itertools.pairwise(events):
        dt = (j - i) / fps
        if a != b and dt <= st["max_step_s"]:
            steps.append({"speed": float(body["raw_speed"][i:j].mean()), "cadence": 60.0 / dt})
    strides = []
    for side in FEET:
        on = _onsets(feet[side]["contact"])
        for i, j in itertools.pairwise(on):
            if (j - i) / fps > 2 * st["max_step_s"]:
                continue
            flight = ~both[i:j]
            strides.append(
                {
                    "speed": float(body["raw_speed"][i:j].mean()),
                    "duty": float(feet[side]["contact"][i:j].mean()),
                    "flight": float(flight.mean()),
                }
            )
    return steps, strides


def _pelvis_motion(clip: dict, body: dict, feet: dict, fps: float, st: dict) -> dict:
    """Median over left strides of the pelvis's vertical bounce (peak to peak) and of its yaw
    rotation about the stride's mean heading (amplitude): the gait's pelvis signatures."""
    bounce, rotation = [], []
    z = clip["joints"][:, PELVIS, 2]
    for i, j in itertools.pairwise(_onsets(feet["left"]["contact"])):
        if (j - i) / fps <= 2 * st["max_step_s"]:
            bounce.append(float(np.ptp(z[i:j])))
            yaw = body["yaw"][i:j] - np.linspace(body["yaw"][i], body["yaw"][j], j - i)
            rotation.append(0.5 * float(np.ptp(yaw)))
    return {
        "pelvis_bounce_cm": round(100 * float(np.median(bounce)), 3) if bounce else None,
        "pelvis_rotation_deg": round(float(np.rad2deg(np.median(rotation))), 3)
        if rotation
        else None,
    }


def _by_speed(steps: list, strides: list, width: float) -> list[dict]:
    """Cadence, duty factor and flight fraction per speed bin."""
    bins: dict[int, dict[str, list]] = {}
    for s in steps:
        bins.setdefault(int(s["speed"] // width), {"cad": [], "duty": [], "flight": []})
        bins[int(s["speed"] // width)]["cad"].append(s["cadence"])
    for s in strides:
        b = bins.setdefault(int(s["speed"] // width), {"cad": [], "duty": [], "flight": []})
        b["duty"].append(s["duty"])
        b["flight"].append(s["flight"])
    rows = []
    for k in sorted(bins):
        b = bins[k]
        rows.append(
            {
                "speed_m_s": [round(k * width, 3), round((k + 1) * width, 3)],
                "steps": len(b["cad"]),
                "cadence_spm": _mean(b["cad"]),
                "strides": len(b["duty"]),
                "duty": _mean(b["duty"]),
                "flight": _mean(b["flight"]),
            }
        )
    return rows


def _mean(x: list[float]) -> float | None:
    return round(float(np.mean(x)), 4) if x else None


def _range(x: np.ndarray) -> list[float] | None:
    """Min and max over the frames where the value is defined."""
    x = x[np.isfinite(x)]
    return [round(float(x.min()), 4), round(float(x.max()), 4)] if x.size else None


def _arm_leg_correlation(clip: dict, body: dict, moving: np.ndarray) -> dict[str, float | None]:
    """Correlation of wrist and same-side ankle forward offsets from the pelvis (expect < 0)."""
    if moving.sum() < 10:
        return {"left": None, "right": None}
    j = clip["joints"]
    fwd = np.stack([np.cos(body["yaw"]), np.sin(body["yaw"])], 1)
    out = {}
    for side in FEET:
        wrist = np.sum((j[:, WRISTS[side], :2] - j[:, PELVIS, :2]) * fwd, axis=1)[moving]
        ankle = np.sum((j[:, ANKLES[side], :2] - j[:, PELVIS, :2]) * fwd, axis=1)[moving]
        out[side] = round(float(np.corrcoef(wrist, ankle)[0, 1]), 4)
    return out


def clip_stats(
    path: Path, config: dict | None = None, *, body_model_folder: Path | None = None
) -> dict[str, Any]:
    """JSON-serialisable gait statistics of one AMASS SMPL-H file, measured from the file."""
    cfg = _config(config)
    st = cfg["stats"]
    clip = load_clip(Path(path), body_model_folder)
    fps = clip["fps"]
    feet = _contacts(clip, cfg)
    body = _body_velocity(clip, _stride_period(feet, clip["joints"].shape[0], fps, st))
    moving = np.nan_to_num(body["speed"]) > st["moving_speed"]
    steps, strides = _gait_events(feet, body, fps, st)
    heights = np.concatenate([f["height"] for f in feet.values()], axis=1)
    both = feet["left"]["contact"] | feet["right"]["contact"]
    walk = [s["duty"] for s in strides if s["flight"] == 0.0]
    run = [s["duty"] for s in strides if s["flight"] > 0.0]
    cad = [s["cadence"] for s in steps]
    skate = _skate(feet, fps)
    return {
        "file": str(path),
        "fps": fps,
        "n_frames": int(clip["joints"].shape[0]),
        "duration_s": round((clip["joints"].shape[0] - 1) / fps, 4),
        "gender": clip["gender"],
        "speed_range_m_s": _range(body["speed"]),
        "forward_speed_range_m_s": _range(body["vx"]),
        "lateral_speed_range_m_s": _range(body["vy"]),
        "yaw_rate_range_rad_s": _range(body["yaw_rate"]),
        "n_steps": len(steps),
        "cadence_spm": _mean(cad),
        "cadence_range_spm": _range(np.asarray(cad)) if cad else None,
        "duty_factor": _mean(walk + run),
        "duty_walk": _mean(walk),
        "duty_run": _mean(run),
        "strides_walk": len(walk),
        "strides_run": len(run),
        "flight_fraction": round(float((~both[moving]).mean()), 4) if moving.any() else 0.0,
        "contact_fraction": {s: round(float(f["contact"].mean()), 4) for s, f in feet.items()},
        "by_speed": _by_speed(steps, strides, st["speed_bin"]),
        **skate,
        "max_penetration_mm": round(max(0.0, -1000 * float(heights.min())), 3),
        "min_sole_height_mm": round(1000 * float(heights.min()), 3),
        **_pelvis_motion(clip, body, feet, fps, st),
        "arm_leg_correlation": _arm_leg_correlation(clip, body, moving),
    }
