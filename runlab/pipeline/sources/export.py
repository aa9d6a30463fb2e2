"""Clips of a store version written out as robot motion files (Unitree LAFAN1 CSV or mjlab npz),
with a manifest that says which version, clips and settings they came from."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from runlab.datasets.arrays import read_arrays
from runlab.datasets.errors import StoreError
from runlab.datasets.store import ClipStore
from runlab.pipeline.sources.formats import resample_robot_motion, write_robot_motion
from runlab.pipeline.sources.robot_motion import RobotMotion

FORMATS = {"csv": ".csv", "mjlab-npz": ".npz"}


def export_path(out_dir: Path, clip_id: str, suffix: str) -> Path:
    """``out_dir/<clip id><suffix>`` (clip ids are relative paths); refuses to leave ``out_dir``."""
    rel = Path(clip_id.replace("#", "__"))
    if rel.is_absolute() or ".." in rel.parts:
        raise StoreError(f"clip id {clip_id!r} is not a safe relative path")
    return out_dir / rel.with_name(rel.name + suffix)


def export_clips(
    store: ClipStore,
    out_dir: str | Path,
    fmt: str,
    version: int | str | None = None,
    *,
    clip_ids: Iterable[str] | None = None,
    accepted_only: bool = True,
    include_mirrors: bool = True,
    fps: float | None = None,
) -> dict[str, Any]:
    if fmt not in FORMATS:
        raise StoreError(f"unknown export format {fmt!r}; known: {', '.join(FORMATS)}")
    out = Path(out_dir)
    arrays = read_arrays(
        store,
        version,
        ("root_pos", "root_quat", "joint_pos"),
        accepted_only=accepted_only,
        include_mirrors=include_mirrors,
        clip_ids=clip_ids,
    )
    if clip_ids is not None:
        missing = sorted(set(clip_ids) - set(arrays.clip_ids))
        if missing:
            raise StoreError(f"version {arrays.version} has no exportable clips {missing[:5]}")
    rows = {r["clip_id"]: r for r in arrays.clips.to_pylist()}
    joint_names = tuple(arrays.names.get("joint_pos") or ())
    written = []
    for i, cid in enumerate(arrays.clip_ids):
        row = rows[cid]
        cols = arrays.clip(i)
        motion = RobotMotion(
            source=Path(row["source_file"]),
            source_format=row["source_format"],
            fps=float(row["fps"]),
            root_pos=cols["root_pos"].astype(np.float64),
            root_quat=cols["root_quat"].astype(np.float64),
            joint_pos=cols["joint_pos"].astype(np.float64),
            joint_names=joint_names or tuple(row["joint_names"]),
            meta={"clip_id": cid, "store_version": arrays.version},
        )
        if fps is not None and fps != motion.fps:
            motion = resample_robot_motion(motion, fps)
        path = export_path(out, cid, FORMATS[fmt])
        path.parent.mkdir(parents=True, exist_ok=True)
        write_robot_motion(motion, path)
        written.append(
            {
                "clip_id": cid,
                "file": str(path.relative_to(out)),
                "frames": motion.n_frames,
                "fps": motion.fps,
                "mirror": bool(row["mirror"]),
                "motion_class": row["motion_class"],
            }
        )
    info = store.version_info(arrays.version)
    manifest = {
        "store": str(store.root),
        "version": arrays.version,
        "format": fmt,
        "content_hash": info.metadata.get("content_hash"),
        "accepted_only": accepted_only,
        "include_mirrors": include_mirrors,
        "clips": written,
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
