"""Motion file formats: which format a file is, and one call to read robot motion from it.

``detect_format`` decides by extension where that is unambiguous (``.csv``, ``.pkl``, ``.bvh``),
by the archive's keys for ``.npz`` (mjlab vs AMASS), and by content for any other name. Names
match ``RobotMotion.source_format`` / ``HumanSkeletonMotion.source_format``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats.bvh import read_bvh
from runlab.pipeline.sources.formats.bvh_parse import looks_like_bvh
from runlab.pipeline.sources.formats.gmr_pkl import looks_like_gmr_pkl, read_gmr_pkl
from runlab.pipeline.sources.formats.lafan_csv import (
    looks_like_lafan_csv,
    read_lafan_csv,
    write_lafan_csv,
)
from runlab.pipeline.sources.formats.mjlab_npz import (
    looks_like_mjlab_npz,
    read_mjlab_npz,
    write_mjlab_npz,
)
from runlab.pipeline.sources.formats.resample_robot import resample_robot_motion
from runlab.pipeline.sources.robot_motion import RobotMotion

__all__ = [
    "HUMAN_FORMATS",
    "ROBOT_FORMATS",
    "detect_format",
    "read_bvh",
    "read_gmr_pkl",
    "read_lafan_csv",
    "read_mjlab_npz",
    "read_robot_motion",
    "resample_robot_motion",
    "write_lafan_csv",
    "write_mjlab_npz",
    "write_robot_motion",
]

ROBOT_READERS = {"lafan1-csv": read_lafan_csv, "mjlab-npz": read_mjlab_npz, "gmr-pkl": read_gmr_pkl}
ROBOT_WRITERS = {".csv": write_lafan_csv, ".npz": write_mjlab_npz}
ROBOT_FORMATS = tuple(ROBOT_READERS)
HUMAN_FORMATS = ("bvh", "amass-smplh", "amass-smplx")
_BY_EXTENSION = {".csv": "lafan1-csv", ".pkl": "gmr-pkl", ".bvh": "bvh"}


def _npz_format(path: Path) -> str | None:
    if looks_like_mjlab_npz(path):
        return "mjlab-npz"
    try:
        with zipfile.ZipFile(path) as z:
            keys = {n.removesuffix(".npy") for n in z.namelist()}
    except (OSError, zipfile.BadZipFile):
        return None
    if "mocap_frame_rate" in keys or "surface_model_type" in keys:
        return "amass-smplx"
    if "poses" in keys and "trans" in keys:
        return "amass-smplh"
    return None


def detect_format(path: str | Path) -> str | None:
    """The format name of ``path``, or None when no known format fits."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in _BY_EXTENSION:
        return _BY_EXTENSION[suffix]
    if suffix == ".npz" or zipfile.is_zipfile(path):
        return _npz_format(path)
    if looks_like_bvh(path):
        return "bvh"
    if looks_like_gmr_pkl(path):
        return "gmr-pkl"
    if looks_like_lafan_csv(path):
        return "lafan1-csv"
    return None


def read_robot_motion(path: str | Path, **options: Any) -> RobotMotion:
    """Read a G1 motion file of any robot format; ``options`` go to that format's reader."""
    path = Path(path)
    if not path.exists():
        raise MotionFileError(path, None, "file not found")
    fmt = detect_format(path)
    if fmt in ROBOT_READERS:
        return ROBOT_READERS[fmt](path, **options)
    if fmt in HUMAN_FORMATS:
        raise MotionFileError(
            path, None, f"is human motion ({fmt}), not G1 motion: retarget it (BVH files read with "
            "runlab.pipeline.sources.formats.read_bvh)",
        )  # fmt: skip
    raise MotionFileError(
        path, None, f"unrecognised motion format (robot formats: {', '.join(ROBOT_FORMATS)})"
    )


def write_robot_motion(motion: RobotMotion, path: str | Path) -> Path:
    """Write by extension: ``.csv`` Unitree LAFAN1 CSV (+ fps sidecar), ``.npz`` mjlab npz."""
    path = Path(path)
    writer = ROBOT_WRITERS.get(path.suffix.lower())
    if writer is None:
        raise ValueError(f"cannot write {path}: runlab writes {sorted(ROBOT_WRITERS)} robot files")
    return writer(motion, path)
