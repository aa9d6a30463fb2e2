"""The Unitree G1: model resolution, joint order, limits, poses, mirror map, key bodies.

MuJoCo and Pinocchio both load the same Menagerie MJCF, so every stage sees one robot. The joint
order is the MJCF order (also that of the Unitree LAFAN1 CSV and of mjlab).
"""

from __future__ import annotations

import fnmatch
import os
from dataclasses import dataclass, field
from functools import cache, cached_property
from pathlib import Path

import mujoco
import numpy as np

from runlab.config import ConfigError, load_toml
from runlab.joints import JOINT_ORDER, NUM_JOINTS

ROBOT_CONFIG = "robot/g1.toml"


def match_joints(names: tuple[str, ...], patterns: list[str]) -> np.ndarray:
    """Indices of the joints matching any glob pattern; a pattern matching nothing is an error."""
    hits: set[int] = set()
    for pattern in patterns:
        found = [i for i, n in enumerate(names) if fnmatch.fnmatchcase(n, pattern)]
        if not found:
            raise ConfigError(f"joint pattern {pattern!r} matches no G1 joint")
        hits.update(found)
    return np.array(sorted(hits), dtype=np.int64)


class RobotModelError(RuntimeError):
    """The G1 model cannot be found or does not have the expected structure."""


def menagerie_root() -> Path | None:
    """The folder that holds ``unitree_g1/``, or None when the package's own cache has it.

    The one place runlab looks for the robot model, in this order:

    1. ``MENAGERIE_ROOT``, when set (it must then contain ``unitree_g1/``);
    2. the ``mujoco-menagerie`` package's cache, when it already holds the G1 (None is returned
       and the package resolves it; ``python -m mujoco_menagerie path unitree_g1`` fills it);
    3. a ``shared/menagerie`` folder next to the repository checkout, when it exists.

    Otherwise :class:`RobotModelError` says to set ``MENAGERIE_ROOT``. runlab never downloads
    the model itself. A folder found in step 1 or 3 is exported as ``MENAGERIE_ROOT`` so that
    spawned worker processes and ``mujoco_menagerie`` calls resolve the same files.
    """
    import mujoco_menagerie

    env = os.environ.get("MENAGERIE_ROOT")
    if env:
        root = Path(env)
        if not (root / "unitree_g1").is_dir():
            raise RobotModelError(
                f"MENAGERIE_ROOT={env} does not contain unitree_g1/; point it at a MuJoCo "
                "Menagerie checkout (or a folder holding its unitree_g1/)"
            )
        return root
    if mujoco_menagerie.Cache().is_cached(mujoco_menagerie.get("unitree_g1")):
        return None
    sibling = Path(__file__).resolve().parents[2] / "shared" / "menagerie"
    if (sibling / "unitree_g1").is_dir():
        os.environ["MENAGERIE_ROOT"] = str(sibling)
        return sibling
    raise RobotModelError(
        "cannot find the G1 model: set MENAGERIE_ROOT to a folder that contains unitree_g1/ "
        "(a MuJoCo Menagerie checkout), or fill the mujoco-menagerie cache once with "
        "`python -m mujoco_menagerie path unitree_g1` (downloads)"
    )


def resolve_model_path(entry: str = "g1") -> Path:
    """Path of a Menagerie G1 entry point (``g1``, ``g1_mjlab``, ``scene``), via
    :func:`menagerie_root`."""
    import mujoco_menagerie

    robot = mujoco_menagerie.get("unitree_g1")
    if entry not in robot.entry_names:
        raise RobotModelError(f"unknown G1 entry point {entry!r}; known: {robot.entry_names}")
    root = menagerie_root()
    try:
        path = robot.xml(entry, cache=mujoco_menagerie.Cache(root=root))
    except mujoco_menagerie.MenagerieError as exc:
        where = f"MENAGERIE_ROOT={root}" if root else "the mujoco-menagerie cache"
        raise RobotModelError(f"cannot resolve the G1 model from {where}: {exc}") from exc
    if not path.is_file():
        raise RobotModelError(f"G1 entry point {entry!r} resolved to {path}, which does not exist")
    return path


def mirror_name(name: str) -> str:
    """The left/right counterpart of a joint or body name (itself for midline names)."""
    if name.startswith("left_"):
        return "right_" + name[5:]
    if name.startswith("right_"):
        return "left_" + name[6:]
    return name


@dataclass(frozen=True)
class G1:
    """Static facts about the G1 read from the MJCF plus ``assets/robot/g1.toml``."""

    xml_path: Path
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    axes: np.ndarray  # (29, 3) joint axes in their body frames
    velocity_limit: np.ndarray
    mirror_perm: np.ndarray  # mirrored[i] = sign[i] * q[perm[i]]
    mirror_sign: np.ndarray
    key_bodies: dict[str, str]
    poses: dict[str, np.ndarray] = field(repr=False)  # name -> qpos (36,), MuJoCo order
    sole_points: dict[str, np.ndarray] = field(repr=False)  # side -> (4, 3) in the foot body frame

    @cached_property
    def mj_model(self) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_path(str(self.xml_path))

    @cached_property
    def pin_model(self):
        """The same MJCF through Pinocchio (free-flyer root, base quaternion stored x y z w)."""
        import pinocchio as pin

        model = pin.buildModelFromMJCF(str(self.xml_path))
        names = tuple(model.names[i] for i in range(2, model.njoints))
        if names != self.joint_names:
            raise RobotModelError(f"Pinocchio joint order {names} differs from MuJoCo's")
        return model

    def default_qpos(self, pose: str = "default") -> np.ndarray:
        if pose not in self.poses:
            raise KeyError(f"unknown pose {pose!r}; known: {sorted(self.poses)}")
        return self.poses[pose].copy()

    def mirror_joints(self, q: np.ndarray) -> np.ndarray:
        """Mirror joint arrays (..., 29) left<->right, negating roll and yaw joints."""
        q = np.asarray(q)
        if q.shape[-1] != NUM_JOINTS:
            raise ValueError(f"expected a trailing axis of {NUM_JOINTS} joints, got {q.shape}")
        return q[..., self.mirror_perm] * self.mirror_sign

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    def body_id(self, role_or_name: str) -> int:
        name = self.key_bodies.get(role_or_name, role_or_name)
        bid = mujoco.mj_name2id(self.mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise RobotModelError(f"the G1 has no body {name!r}")
        return bid


def _velocity_limits(names: tuple[str, ...], table: dict[str, float]) -> np.ndarray:
    out = np.empty(len(names))
    for i, name in enumerate(names):
        hits = [v for key, v in table.items() if key in name]
        if not hits:
            raise RobotModelError(f"no velocity limit in {ROBOT_CONFIG} matches joint {name!r}")
        out[i] = hits[0]
    return out


def _mirror_map(names: tuple[str, ...], axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Reflection through the sagittal (x-z) plane: a rotation about axis a maps to one about
    -M a (M = diag(1, -1, 1)) with the same angle, so pitch joints keep their sign and roll / yaw
    joints flip."""
    perm = np.array([names.index(mirror_name(n)) for n in names])
    reflect = np.array([1.0, -1.0, 1.0])
    sign = np.empty(len(names))
    for i, axis in enumerate(axes):
        mapped = -reflect * axis
        partner = axes[perm[i]]
        dot = float(mapped @ partner)
        if not np.isclose(abs(dot), 1.0, atol=1e-6):
            raise RobotModelError(f"joint {names[i]!r} has no mirror partner with a parallel axis")
        sign[i] = np.sign(dot)
    return perm, sign


def _poses(
    cfg: dict, names: tuple[str, ...], perm: np.ndarray, sign: np.ndarray
) -> dict[str, np.ndarray]:
    poses = {}
    for pose_name, spec in cfg["poses"].items():
        q = np.zeros(NUM_JOINTS)
        for key, value in spec.items():
            if key == "base_height":
                continue
            if key not in names:
                raise RobotModelError(
                    f"{ROBOT_CONFIG}: pose {pose_name!r} names unknown joint {key!r}"
                )
            i = names.index(key)
            q[i] = value
            j = int(perm[i])
            if j != i:
                q[j] = sign[j] * value
        qpos = np.concatenate([[0.0, 0.0, spec["base_height"], 1.0, 0.0, 0.0, 0.0], q])
        poses[pose_name] = qpos
    return poses


def _sole_points(model: mujoco.MjModel, foot_bodies: dict[str, str]) -> dict[str, np.ndarray]:
    points = {}
    for side, body in foot_bodies.items():
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        spheres = [
            model.geom_pos[g] - np.array([0.0, 0.0, model.geom_size[g, 0]])
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == bid and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        ]
        if len(spheres) < 3:
            raise RobotModelError(f"foot body {body!r} has {len(spheres)} sole spheres, expected 4")
        points[side] = np.array(spheres)
    return points


@cache
def load_g1(entry: str | None = None) -> G1:
    """The G1 description; cached, since the MJCF does not change within a process."""
    cfg = load_toml(ROBOT_CONFIG)
    path = resolve_model_path(entry or cfg["entry"])
    model = mujoco.MjModel.from_xml_path(str(path))
    hinges = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    if len(hinges) != NUM_JOINTS or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise RobotModelError(f"{path}: expected a free joint and {NUM_JOINTS} hinges")
    names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in hinges)
    if names != JOINT_ORDER:  # the store, the CMG and the policy index joints by this order
        raise RobotModelError(f"{path}: joint order {names} differs from runlab's {JOINT_ORDER}")
    axes = np.array([model.jnt_axis[j] for j in hinges])
    perm, sign = _mirror_map(names, axes)
    return G1(
        xml_path=path,
        joint_names=names,
        lower=np.array([model.jnt_range[j, 0] for j in hinges]),
        upper=np.array([model.jnt_range[j, 1] for j in hinges]),
        axes=axes,
        velocity_limit=_velocity_limits(names, cfg["velocity_limits"]),
        mirror_perm=perm,
        mirror_sign=sign,
        key_bodies=dict(cfg["key_bodies"]),
        poses=_poses(cfg, names, perm, sign),
        sole_points=_sole_points(model, cfg["feet"]),
    )


def qpos_to_pinocchio(qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (..., 36) with base quaternion w x y z -> Pinocchio's x y z w."""
    q = np.array(qpos, dtype=np.float64, copy=True)
    q[..., 3:7] = qpos[..., [4, 5, 6, 3]]
    return q


def qpos_from_pinocchio(q: np.ndarray) -> np.ndarray:
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 3:7] = q[..., [6, 3, 4, 5]]
    return out
