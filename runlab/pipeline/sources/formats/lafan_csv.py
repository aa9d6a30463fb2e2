"""Unitree LAFAN1 retargeted G1 CSV: one frame per row, no header, 36 columns.

Columns: root x y z (m), root quaternion x y z w, then the 29 joint angles (rad) in MJCF order.
The quaternion is x y z w in the file and w x y z in runlab; only this module converts. The file
does not store its frame rate (Unitree's is 30 fps), so a sidecar ``<file>.json`` holding
``{"fps": ...}`` may say otherwise; the writer always writes one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats import _checks
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import NUM_JOINTS

FORMAT = "lafan1-csv"
N_COLUMNS = 7 + NUM_JOINTS
DEFAULT_FPS = 30.0
_LAYOUT = "root x y z, root quaternion x y z w, 29 joint angles"


def sidecar_path(path: str | Path) -> Path:
    """``walk.csv`` -> ``walk.csv.json``."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _row(i: int) -> str:
    return f"row {i + 1}"  # rows and columns in messages are 1-based, as an editor shows them


def _sidecar_fps(path: Path) -> float | None:
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        content = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MotionFileError(side, None, f"unreadable frame-rate sidecar ({exc})") from exc
    if not isinstance(content, dict) or "fps" not in content:
        raise MotionFileError(side, "fps", 'missing: the sidecar must be {"fps": <number>}')
    if isinstance(content["fps"], bool):
        raise MotionFileError(side, "fps", f"frame rate must be a number, got {content['fps']!r}")
    return _checks.frame_rate(side, "fps", content["fps"])


def _parse_rows(path: Path, text: str) -> np.ndarray:
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if lines and lines[0].startswith("\ufeff"):
        lines[0] = lines[0][1:]
    rows = np.empty((len(lines), N_COLUMNS))
    for i, line in enumerate(lines):
        cells = line.split(",")
        if len(cells) != N_COLUMNS:
            hint = " (is it blank?)" if not line.strip() else ""
            raise MotionFileError(
                path, None, f"{_row(i)} has {len(cells)} columns{hint}; expected {N_COLUMNS} "
                f"({_LAYOUT})",
            )  # fmt: skip
        for j, cell in enumerate(cells):
            try:
                rows[i, j] = float(cell)
            except ValueError:
                header = " (the LAFAN1 CSV has no header row)" if i == 0 else ""
                raise MotionFileError(
                    path,
                    None,
                    f"{_row(i)}, column {j + 1}: {cell.strip()!r} is not a number{header}",
                ) from None
    return rows


def read_lafan_csv(path: str | Path, fps: float | None = None) -> RobotMotion:
    """Read a G1 CSV. ``fps``: given, else the sidecar's, else 30."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MotionFileError(path, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MotionFileError(path, None, f"not a readable text file ({exc})") from exc
    rows = _parse_rows(path, text)
    _checks.require_frames(path, None, len(rows))
    bad = ~np.isfinite(rows)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        raise MotionFileError(path, None, f"{_row(i)}, column {j + 1}: {rows[i, j]} is not finite")
    quat = _checks.unit_quaternions(path, None, _checks.xyzw_to_wxyz(rows[:, 3:7]), _row)
    if fps is not None:
        rate, fps_source = _checks.frame_rate(path, None, fps), "argument"
    elif (side := _sidecar_fps(path)) is not None:
        rate, fps_source = side, "sidecar"
    else:
        rate, fps_source = DEFAULT_FPS, "default"
    return RobotMotion(
        source=path,
        source_format=FORMAT,
        fps=rate,
        root_pos=rows[:, 0:3].copy(),
        root_quat=quat,
        joint_pos=rows[:, 7:].copy(),
        joint_names=_checks.g1_joint_names(),
        meta={"fps_source": fps_source},
    )


def write_lafan_csv(motion: RobotMotion, path: str | Path, sidecar: bool = True) -> Path:
    """Write ``motion`` in Unitree's layout (joints in MJCF order, quaternion x y z w).

    Values are written with Python's shortest round-trip repr, so reading back is exact.
    """
    path = Path(path)
    motion = _checks.in_g1_order(motion, path)
    _checks.check_writable(motion, path)
    table = np.concatenate(
        [motion.root_pos, _checks.wxyz_to_xyzw(motion.root_quat), motion.joint_pos], axis=1
    ).astype(np.float64)
    path.write_text("".join(",".join(map(repr, row)) + "\n" for row in table.tolist()))
    if sidecar:
        sidecar_path(path).write_text(json.dumps({"fps": float(motion.fps)}) + "\n")
    return path


def looks_like_lafan_csv(path: str | Path) -> bool:
    """Content sniff: the first line is 36 comma-separated numbers."""
    try:
        with Path(path).open(encoding="utf-8") as f:
            first = f.readline(1 << 16)
        cells = first.lstrip("\ufeff").split(",")
        return len(cells) == N_COLUMNS and all(np.isfinite(float(c)) for c in cells)
    except (OSError, UnicodeDecodeError, ValueError):
        return False
