"""Columns of the clip store's Delta tables (DESIGN.md, "Stores")."""

from __future__ import annotations

import pyarrow as pa

F32_LIST = pa.list_(pa.float32())

FRAME_VECTORS: dict[str, int | None] = {
    "root_pos": 3,
    "root_quat": 4,  # w x y z
    "joint_pos": 29,
    "joint_vel": 29,
    "command": 3,  # vx, vy, ωz in the heading frame
    "contact": 2,  # left, right as 0/1 (human source contact)
    "sole_height": 2,  # lowest sole point per foot
    "body_pos": None,  # key bodies flattened (B*3), order in the table metadata
}

FRAMES_SCHEMA = pa.schema(
    [
        pa.field("clip_id", pa.string(), nullable=False),
        pa.field("frame", pa.int32(), nullable=False),
        pa.field("t", pa.float64(), nullable=False),
        *[pa.field(name, F32_LIST, nullable=False) for name in FRAME_VECTORS],
    ]
)

CLIP_COLUMNS: list[pa.Field] = [
    pa.field("clip_id", pa.string(), nullable=False),
    pa.field("status", pa.string(), nullable=False),  # "ok" | "failed"
    pa.field("error", pa.string()),
    pa.field("source_file", pa.string(), nullable=False),
    pa.field("source_sha256", pa.string(), nullable=False),
    pa.field("source_format", pa.string(), nullable=False),
    pa.field("subject", pa.string()),
    pa.field("gender", pa.string()),
    pa.field("duration", pa.float64()),
    pa.field("fps", pa.float64()),
    pa.field("n_frames", pa.int32()),
    pa.field("mirror", pa.bool_(), nullable=False),
    pa.field("mirror_of", pa.string()),
    pa.field("motion_class", pa.string()),
    pa.field("accepted", pa.bool_(), nullable=False),
    pa.field("reject_reasons", pa.list_(pa.string())),
    pa.field("retarget_config_hash", pa.string(), nullable=False),
    pa.field("body_model", pa.string()),
    pa.field("scale_fit", pa.string()),  # JSON: scales per group and residuals
    pa.field("joint_names", pa.list_(pa.string())),
]

# Quality metrics (METRICS.md) stored as columns q_<name>.
QUALITY_METRICS: tuple[str, ...] = (
    "keypoint_error_mm",
    "keypoint_error_p95_mm",
    "keypoint_error_feet_pelvis_mm",
    "keypoint_error_feet_pelvis_p95_mm",
    "foot_skate_cm_s",
    "foot_skate_fast_pct",
    "penetration_pct",
    "penetration_deepest_mm",
    "floating_p95_mm",
    "joint_limit_violation_pct",
    "self_collision_pct",
    "joint_jump_rad",
    "jerk_rad_s3",
    "throughput_fps",
    "ik_iterations_mean",
    "ik_converged_pct",
)

CLIPS_SCHEMA = pa.schema(
    CLIP_COLUMNS + [pa.field(f"q_{name}", pa.float64()) for name in QUALITY_METRICS]
)
