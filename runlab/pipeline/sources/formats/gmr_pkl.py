"""GMR (General Motion Retargeting) robot motion pickle: a dict of arrays.

Keys runlab reads: ``fps``, ``root_pos (T, 3)``, ``root_rot (T, 4)`` as x y z w, ``dof_pos (T, 29)``
in the robot model's joint order (MJCF order for the G1). GMR also stores ``local_body_pos`` and
``link_body_list`` (often None); extra keys are ignored. Pickles can run code when loaded, so the
file goes through runlab's restricted unpickler (NumPy arrays and builtins only), never pickle.load.
"""

from __future__ import annotations

import pickle
import pickletools
from pathlib import Path
from typing import Any

import numpy as np

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats import _checks
from runlab.pipeline.sources.pickle_safe import load_pickle
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import NUM_JOINTS

FORMAT = "gmr-pkl"
KEYS = ("fps", "root_pos", "root_rot", "dof_pos")
_SNIFF_OPCODES = 2000  # GMR's keys come first; arrays are single opcodes, so this is plenty


def _array(path: Path, key: str, value: Any, width: int) -> np.ndarray:
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise MotionFileError(path, key, f"is not an array ({exc})") from exc
    if array.dtype.kind not in "iuf":
        raise MotionFileError(path, key, f"expected numbers, got {type(value).__name__} "
                              f"of dtype {array.dtype}")  # fmt: skip
    if array.ndim != 2 or array.shape[1] != width:
        raise MotionFileError(path, key, f"has shape {array.shape}, expected (T, {width})")
    array = array.astype(np.float64)
    _checks.require_finite(path, key, array, _checks.frame_label)
    return array


def read_gmr_pkl(path: str | Path) -> RobotMotion:
    path = Path(path)
    if not path.is_file():
        raise MotionFileError(path, None, "file not found")
    try:
        content = load_pickle(path)
    except pickle.UnpicklingError as exc:
        raise MotionFileError(path, None, f"refused or unreadable pickle: {exc}") from exc
    except OSError as exc:
        raise MotionFileError(path, None, f"cannot be read ({exc})") from exc
    if not isinstance(content, dict):
        raise MotionFileError(
            path, None, f"expected a dict of arrays, got {type(content).__name__}"
        )
    missing = [k for k in KEYS if k not in content]
    if missing:
        have = sorted(str(k) for k in content)
        raise MotionFileError(path, missing[0], f"missing (the file has: {have})")
    fps = _checks.frame_rate(path, "fps", content["fps"])
    root_pos = _array(path, "root_pos", content["root_pos"], 3)
    root_rot = _array(path, "root_rot", content["root_rot"], 4)
    dof_pos = _array(path, "dof_pos", content["dof_pos"], NUM_JOINTS)
    _checks.require_frames(path, "dof_pos", len(dof_pos))
    for key, value in (("root_pos", root_pos), ("root_rot", root_rot)):
        if len(value) != len(dof_pos):
            raise MotionFileError(path, key, f"has {len(value)} frames, dof_pos has {len(dof_pos)}")
    quat = _checks.unit_quaternions(
        path, "root_rot", _checks.xyzw_to_wxyz(root_rot), _checks.frame_label
    )
    return RobotMotion(
        source=path,
        source_format=FORMAT,
        fps=fps,
        root_pos=root_pos,
        root_quat=quat,
        joint_pos=dof_pos,
        joint_names=_checks.g1_joint_names(),
        meta={"ignored_keys": sorted(str(k) for k in content if k not in KEYS)},
    )


def looks_like_gmr_pkl(path: str | Path) -> bool:
    """Content sniff without unpickling: the opcode stream names GMR's keys as strings."""
    wanted = set(KEYS)
    try:
        with Path(path).open("rb") as f:
            if f.read(1) != b"\x80":  # protocol 2+ marker; GMR writes protocol 4/5
                return False
            f.seek(0)
            for n, (op, arg, _) in enumerate(pickletools.genops(f)):
                if isinstance(arg, str):
                    wanted.discard(arg)
                if not wanted:
                    return True
                if n > _SNIFF_OPCODES or op.name == "STOP":
                    return False
    except (OSError, ValueError, EOFError):
        return False
    return False
