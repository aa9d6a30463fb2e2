"""Columns of the clip store's Delta tables (docs/conventions.md, "The clip store").

Four tables live under one store folder: ``frames`` (one row per frame), ``clips`` (one row per
clip), ``stats`` (mergeable per-clip and per-version statistics) and ``tags`` (human names for
versions). Vectors are List(Float32) because Delta has no fixed-size list type; their widths are
checked on every commit.
"""

from __future__ import annotations

import json

import pyarrow as pa

from runlab.joints import NUM_JOINTS

F32_LIST = pa.list_(pa.float32())
I64_LIST = pa.list_(pa.int64())
F64_LIST = pa.list_(pa.float64())

FRAME_VECTORS: dict[str, int | None] = {
    "root_pos": 3,
    "root_quat": 4,  # w x y z
    "joint_pos": NUM_JOINTS,
    "joint_vel": NUM_JOINTS,
    "command": 3,  # vx, vy, ωz in the heading frame
    "contact": 2,  # left, right as 0/1 (human source contact)
    "sole_height": 2,  # lowest sole point per foot
    "body_pos": None,  # key bodies flattened (B*3), order in the table metadata
}

# Component names of the fixed-width vectors; joint and body names come from the robot.
VECTOR_COMPONENTS: dict[str, tuple[str, ...]] = {
    "root_pos": ("x", "y", "z"),
    "root_quat": ("w", "x", "y", "z"),
    "command": ("vx", "vy", "wz"),
    "contact": ("left", "right"),
    "sole_height": ("left", "right"),
}

FRAMES_SCHEMA = pa.schema(
    [
        pa.field("clip_id", pa.string(), nullable=False),
        pa.field("frame", pa.int32(), nullable=False),
        pa.field("t", pa.float64(), nullable=False),
        *[pa.field(name, F32_LIST, nullable=False) for name in FRAME_VECTORS],
    ]
)

SEGMENT_TYPE = pa.struct(
    [
        pa.field("start", pa.int32()),  # first frame
        pa.field("stop", pa.int32()),  # one past the last frame
        pa.field("motion_class", pa.string()),
        pa.field("speed_mean", pa.float64()),
        pa.field("duty_factor", pa.float64()),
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
    pa.field("repairs", pa.string()),  # JSON: what import changed in the source motion, or null
    pa.field("source_skeleton", pa.string()),  # JSON: the BVH rig as read (family, unit, ...)
    # Written by curation (null until a clip is curated).
    pa.field("curate_config_hash", pa.string()),
    pa.field("command_filter", pa.string()),  # how `command` was made: "raw" or the filter
    pa.field("segments", pa.list_(SEGMENT_TYPE)),
    pa.field("speed_mean", pa.float64()),
    pa.field("speed_max", pa.float64()),
    pa.field("duty_factor", pa.float64()),
    pa.field("cadence_spm", pa.float64()),  # steps per minute from the gait cycle
    # Written by the store on commit: sha256 of the clip's frames (see hashing.py).
    pa.field("frames_sha256", pa.string()),
]

# Quality metrics (docs/metrics.md) stored as columns q_<name>.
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
    # Added later: a store written before them gains them as null columns (datasets/upgrade.py).
    "keypoint_error_elbows_mm",
    "keypoint_error_wrists_mm",
    "ankle_skate_cm_s",
    "shoulder_at_limit_pct",
    "joint_speed_max_rad_s",
    "continuity_limited_pct",
    "zmp_inside_pct",
    "zmp_margin_median_mm",
    "self_collision_deep_pct",
    "self_collision_depth_mm",
)

CLIPS_SCHEMA = pa.schema(
    CLIP_COLUMNS + [pa.field(f"q_{name}", pa.float64()) for name in QUALITY_METRICS]
)

# Velocity histograms kept per clip and per version. Each list has n_bins + 2 counts:
# [underflow, bin 0 .. bin n-1, overflow] for the fixed bins of assets/store.toml.
HISTOGRAMS: tuple[str, ...] = ("vx", "vy", "wz", "speed")

STATS_SCHEMA = pa.schema(
    [
        pa.field("scope", pa.string(), nullable=False),  # "clip" | "version"
        pa.field("clip_id", pa.string()),  # clip rows
        pa.field("store_version", pa.int64()),  # version rows
        pa.field("subset", pa.string()),  # version rows: see stats.SUBSETS
        pa.field("n_clips", pa.int64(), nullable=False),
        pa.field("n_frames", pa.int64(), nullable=False),
        pa.field("bins_hash", pa.string(), nullable=False),
        *[pa.field(f"hist_{name}", I64_LIST, nullable=False) for name in HISTOGRAMS],
        # Mergeable moments of the feature vector (stats.FEATURES): count, mean, M2.
        pa.field("feature_count", pa.int64(), nullable=False),
        pa.field("feature_mean", F64_LIST, nullable=False),
        pa.field("feature_m2", F64_LIST, nullable=False),
    ]
)

TAGS_SCHEMA = pa.schema(
    [
        pa.field("name", pa.string(), nullable=False),
        pa.field("version", pa.int64()),  # null: the tag was deleted
        pa.field("seq", pa.int64(), nullable=False),  # tags-table version of this event
        pa.field("created_at", pa.string(), nullable=False),  # ISO 8601, UTC
        pa.field("note", pa.string()),
    ]
)

# Tables and the column that identifies a clip's rows in each (None: rows are never replaced).
TABLE_KEYS: dict[str, str | None] = {
    "frames": "clip_id",
    "stats": "clip_id",
    "clips": "clip_id",
    "tags": None,
}

# Field-metadata key holding the component names of a vector column (joint names, body axes, ...).
NAMES_KEY = "runlab.names"


def field_names(schema: pa.Schema, column: str) -> list[str] | None:
    meta = schema.field(column).metadata or {}
    raw = meta.get(NAMES_KEY.encode()) or meta.get(NAMES_KEY)
    return json.loads(raw) if raw else None


def named_frames_schema(joint_names: list[str], body_names: list[str]) -> pa.Schema:
    """FRAMES_SCHEMA with the component names of every vector in its field metadata."""
    names = {
        **VECTOR_COMPONENTS,
        "joint_pos": joint_names,
        "joint_vel": joint_names,
        "body_pos": [f"{b}.{a}" for b in body_names for a in "xyz"],
    }
    fields = []
    for f in FRAMES_SCHEMA:
        if f.name in names:
            f = f.with_metadata({NAMES_KEY: json.dumps(list(names[f.name]))})
        fields.append(f)
    return pa.schema(fields)
