"""Synthetic G1 clips with a real gait structure, for tests and benchmarks of the store.

Not a physical model: the root moves at the given speed profile with a yaw rate, each foot is in
contact for ``duty`` of a gait cycle at the given cadence (anti-phase), and joints swing with the
gait phase. That is enough structure for classification, mirroring and histograms to be checked
without retargeting anything.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from runlab.datasets.records import clips_table, frames_table
from runlab.datasets.schema import QUALITY_METRICS
from runlab.joints import NUM_JOINTS

N_JOINTS = NUM_JOINTS
BODY_ROLES = (
    "pelvis",
    "torso",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
_BODY_OFFSETS = {  # pelvis-frame offsets (forward, left, up)
    "pelvis": (0.0, 0.0, 0.0),
    "torso": (0.0, 0.0, 0.2),
    "hip": (0.0, 0.1, -0.05),
    "knee": (0.0, 0.1, -0.35),
    "ankle": (0.0, 0.1, -0.7),
    "shoulder": (0.0, 0.18, 0.35),
    "elbow": (0.0, 0.2, 0.1),
    "wrist": (0.1, 0.2, -0.1),
}


def _offset(role: str) -> np.ndarray:
    side = 1.0 if role.startswith("left_") else -1.0 if role.startswith("right_") else 0.0
    base = np.array(_BODY_OFFSETS[role.split("_", 1)[-1]], dtype=np.float64)
    return base * np.array([1.0, side if side else 1.0, 1.0])


def synthetic_clip(
    clip_id: str,
    n: int,
    *,
    fps: float = 50.0,
    speed: float | np.ndarray = 1.0,
    yaw_rate: float = 0.0,
    lateral: float = 0.0,
    duty: float | np.ndarray = 0.6,
    cadence_spm: float = 110.0,
    seed: int = 0,
    metrics: dict[str, float] | None = None,
    joint_names: list[str] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Frame columns and a clip row (as the retarget stage writes them) of one synthetic clip."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    v = np.broadcast_to(np.asarray(speed, dtype=np.float64), (n,))
    heading = yaw_rate * t + 0.03 * np.sin(2 * np.pi * cadence_spm / 120.0 * t)
    step = (
        np.column_stack(
            [
                v * np.cos(heading) - lateral * np.sin(heading),
                v * np.sin(heading) + lateral * np.cos(heading),
            ]
        )
        / fps
    )
    xy = np.cumsum(step, axis=0) - step[0]
    phase = (cadence_spm / 120.0 * t) % 1.0  # stride phase
    d = np.broadcast_to(np.asarray(duty, dtype=np.float64), (n,))
    left = phase < d
    right = ((phase + 0.5) % 1.0) < d
    contact = np.column_stack([left, right]).astype(np.float32)
    z = 0.76 + 0.02 * np.cos(4 * np.pi * phase)
    root_pos = np.column_stack([xy, z])
    root_quat = np.column_stack(
        [np.cos(heading / 2), np.zeros(n), np.zeros(n), np.sin(heading / 2)]
    )
    # Small swings about zero stay inside every G1 joint range (and its mirror image).
    amp = rng.uniform(0.02, 0.06, N_JOINTS)
    offs = np.zeros(N_JOINTS)
    joint_pos = offs + amp * np.sin(
        2 * np.pi * phase[:, None] + rng.uniform(0, 2 * np.pi, N_JOINTS)
    )
    joint_vel = np.gradient(joint_pos, 1 / fps, axis=0)
    vel = np.gradient(root_pos[:, :2], 1 / fps, axis=0)
    c, s = np.cos(heading), np.sin(heading)
    command = np.column_stack(
        [
            c * vel[:, 0] + s * vel[:, 1],
            -s * vel[:, 0] + c * vel[:, 1],
            np.gradient(heading, 1 / fps),
        ]
    )
    sole = np.where(contact > 0, 0.0, 0.05).astype(np.float32)
    rot = np.stack(
        [
            np.stack([c, -s, np.zeros(n)], -1),
            np.stack([s, c, np.zeros(n)], -1),
            np.tile([0.0, 0.0, 1.0], (n, 1)),
        ],
        axis=1,
    )
    offsets = np.stack([_offset(r) for r in BODY_ROLES])  # (B, 3)
    body = root_pos[:, None, :] + np.einsum("tij,bj->tbi", rot, offsets)
    columns = {
        "root_pos": root_pos,
        "root_quat": root_quat,
        "joint_pos": joint_pos,
        "joint_vel": joint_vel,
        "command": command,
        "contact": contact,
        "sole_height": sole,
        "body_pos": body.reshape(n, -1),
    }
    default = {m: 0.0 for m in QUALITY_METRICS}
    default.update(
        keypoint_error_mm=25.0,
        keypoint_error_p95_mm=40.0,
        keypoint_error_feet_pelvis_mm=20.0,
        keypoint_error_feet_pelvis_p95_mm=30.0,
        foot_skate_cm_s=1.0,
        floating_p95_mm=10.0,
        joint_jump_rad=0.1,
        jerk_rad_s3=300.0,
        throughput_fps=1000.0,
        ik_iterations_mean=3.0,
        ik_converged_pct=100.0,
    )
    row = {
        "clip_id": clip_id,
        "status": "ok",
        "source_file": f"/synthetic/{clip_id}.npz",
        "source_sha256": f"{seed:064x}",
        "source_format": "amass-smplh",
        "subject": "synthetic",
        "gender": "neutral",
        "duration": (n - 1) / fps,
        "fps": fps,
        "n_frames": n,
        "mirror": False,
        "accepted": True,
        "reject_reasons": [],
        "motion_class": "unclassified",
        "retarget_config_hash": "c" * 64,
        "metrics": {**default, **(metrics or {})},
        "joint_names": joint_names,
    }
    return {k: np.asarray(v, dtype=np.float32) for k, v in columns.items()}, row


def synthetic_batch(specs: list[dict[str, Any]]) -> tuple[Any, Any]:
    """Frames and clips tables of several synthetic clips (``synthetic_clip`` keyword dicts)."""
    import pyarrow as pa

    frames, rows = [], []
    for spec in specs:
        spec = dict(spec)
        cols, row = synthetic_clip(spec.pop("clip_id"), spec.pop("n"), **spec)
        frames.append(frames_table(row["clip_id"], cols, row["fps"]))
        rows.append(row)
    return pa.concat_tables(frames), clips_table(rows)


def failed_row(clip_id: str, error: str = "IK diverged") -> dict[str, Any]:
    return {
        "clip_id": clip_id,
        "status": "failed",
        "error": error,
        "source_file": f"/synthetic/{clip_id}.npz",
        "source_sha256": "f" * 64,
        "source_format": "amass-smplh",
        "mirror": False,
        "accepted": True,
        "reject_reasons": [],
        "motion_class": "unclassified",
        "retarget_config_hash": "c" * 64,
    }
