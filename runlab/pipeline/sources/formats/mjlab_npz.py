"""mjlab / BeyondMimic motion npz: joint angles plus every body's world pose and velocity.

Keys: ``fps`` (1-element array), ``joint_pos`` / ``joint_vel`` (T, 29), ``body_pos_w`` (T, B, 3),
``body_quat_w`` (T, B, 4, w x y z), ``body_lin_vel_w`` / ``body_ang_vel_w`` (T, B, 3). No names are
stored: columns follow the simulator. runlab writes and expects

- joints in MJCF order (the order of the G1's hinge joints in ``g1.xml``);
- bodies in MuJoCo body order of ``g1.xml`` without the world body, i.e. MuJoCo bodies
  1 .. nbody-1 (B = 30), so body 0 is the pelvis and carries the root pose.

Arrays are float32, as mjlab's ``csv_to_npz`` saves them (torch float32 tensors); ``fps`` is a
float64 array of shape (1,). Velocities are central differences of the FK poses (mjlab takes body
velocities from the simulator; for a kinematic clip the two agree to the difference scheme).

Files from other simulators (Isaac Lab orders joints and bodies breadth-first) have the same keys
but another order. The reader therefore checks that MuJoCo FK of the stored root and joints
reproduces the stored body positions, and refuses the file if not, rather than mislabel joints.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import mujoco
import numpy as np

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats import _checks
from runlab.pipeline.sources.formats.finite_diff import angular_velocity_world, linear_velocity
from runlab.pipeline.sources.npz import READ_ERRORS, open_npz
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import NUM_JOINTS, load_g1

FORMAT = "mjlab-npz"
REQUIRED = ("fps", "joint_pos", "body_pos_w", "body_quat_w")
VELOCITIES = ("joint_vel", "body_lin_vel_w", "body_ang_vel_w")
FK_TOLERANCE_M = 1e-3  # float32 storage is ~1e-6 m here; order or model mix-ups are centimetres


def body_names() -> tuple[str, ...]:
    """The body order of ``body_*_w``: MuJoCo bodies 1 .. nbody-1 of the G1 model."""
    model = load_g1().mj_model
    return tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, model.nbody)
    )


def forward_bodies(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World body positions (T, B, 3) and w x y z orientations (T, B, 4) of (T, 36) qpos."""
    model = load_g1().mj_model
    data = mujoco.MjData(model)
    qpos = np.asarray(qpos, dtype=np.float64)
    pos = np.empty((len(qpos), model.nbody - 1, 3))
    quat = np.empty((len(qpos), model.nbody - 1, 4))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[t] = data.xpos[1:]
        quat[t] = data.xquat[1:]
    return pos, quat


def write_mjlab_npz(motion: RobotMotion, path: str | Path) -> Path:
    """Write ``motion`` as an mjlab motion file (see the module docstring for the layout)."""
    path = Path(path)
    motion = _checks.in_g1_order(motion, path)
    _checks.check_writable(motion, path)
    if motion.n_frames < _checks.MIN_FRAMES:
        raise ValueError(
            f"cannot write {path}: velocities need at least {_checks.MIN_FRAMES} frames"
        )
    quat = _checks.sign_continuous(
        motion.root_quat / np.linalg.norm(motion.root_quat, axis=1)[:, None]
    )
    qpos = np.concatenate([motion.root_pos, quat, motion.joint_pos], axis=1)
    body_pos, body_quat = forward_bodies(qpos)
    body_quat = _checks.sign_continuous(body_quat)
    f32 = np.float32
    np.savez(
        path,
        fps=np.array([motion.fps], dtype=np.float64),
        joint_pos=motion.joint_pos.astype(f32),
        joint_vel=linear_velocity(motion.joint_pos, motion.fps).astype(f32),
        body_pos_w=body_pos.astype(f32),
        body_quat_w=body_quat.astype(f32),
        body_lin_vel_w=linear_velocity(body_pos, motion.fps).astype(f32),
        body_ang_vel_w=angular_velocity_world(body_quat, motion.fps).astype(f32),
    )
    return path


class _Archive:
    """One open npz; every problem names the file and the key."""

    def __init__(self, path: Path, archive: np.lib.npyio.NpzFile):
        self.path, self.archive, self.keys = path, archive, set(archive.files)

    def numeric(self, key: str) -> np.ndarray:
        if key not in self.keys:
            raise MotionFileError(self.path, key, f"missing (the file has: {sorted(self.keys)})")
        try:
            value = self.archive[key]
        except ValueError as exc:
            raise MotionFileError(
                self.path, key, f"cannot be read without unpickling ({exc})"
            ) from exc
        except READ_ERRORS as exc:
            raise MotionFileError(self.path, key, f"corrupt entry in the archive ({exc})") from exc
        if value.dtype.kind not in "iuf":
            raise MotionFileError(self.path, key, f"expected numbers, got dtype {value.dtype}")
        return value.astype(np.float64)

    def frames(self, key: str, n: int | None, trailing: tuple[int | None, ...]) -> np.ndarray:
        value = self.numeric(key)
        ok = value.ndim == 1 + len(trailing) and all(
            want is None or got == want for got, want in zip(value.shape[1:], trailing, strict=True)
        )
        if not ok or (n is not None and value.shape[0] != n):
            want = ", ".join(
                ["T" if n is None else str(n), *("B" if d is None else str(d) for d in trailing)]
            )
            raise MotionFileError(self.path, key, f"has shape {value.shape}, expected ({want})")
        _checks.require_finite(self.path, key, value, _checks.frame_label)
        return value


def read_mjlab_npz(path: str | Path, check_fk: bool = True) -> RobotMotion:
    """Read an mjlab motion npz: root = body 0 (pelvis), joints in MJCF order.

    ``check_fk`` (default on) refuses files whose body positions are not the G1's MuJoCo FK of
    their own root and joints: the signature of another joint/body order or robot model.
    """
    path = Path(path)
    archive = open_npz(path)
    with archive:
        npz = _Archive(path, archive)
        fps = _checks.frame_rate(path, "fps", npz.numeric("fps"))
        joint_pos = npz.frames("joint_pos", None, (NUM_JOINTS,))
        t = joint_pos.shape[0]
        _checks.require_frames(path, "joint_pos", t)
        body_pos = npz.frames("body_pos_w", t, (None, 3))
        n_bodies = body_pos.shape[1]
        _check_body_count(path, n_bodies)
        body_quat = npz.frames("body_quat_w", t, (n_bodies, 4))
        present = [k for k in VELOCITIES if k in npz.keys]
        for key in present:
            npz.frames(key, t, (NUM_JOINTS,) if key == "joint_vel" else (n_bodies, 3))
    root_quat = _checks.unit_quaternions(path, "body_quat_w", body_quat[:, 0], _checks.frame_label)
    meta: dict[str, object] = {"n_bodies": n_bodies, "velocity_keys": present}
    if check_fk:
        meta["fk_max_error_m"] = _check_fk(path, body_pos, root_quat, joint_pos)
    return RobotMotion(
        source=path,
        source_format=FORMAT,
        fps=fps,
        root_pos=body_pos[:, 0].copy(),
        root_quat=root_quat,
        joint_pos=joint_pos,
        joint_names=_checks.g1_joint_names(),
        meta=meta,
    )


def _check_body_count(path: Path, n_bodies: int) -> None:
    expected = len(body_names())
    if n_bodies != expected:
        raise MotionFileError(
            path, "body_pos_w", f"has {n_bodies} bodies; the G1 ({load_g1().xml_path.name}) has "
            f"{expected} (MuJoCo bodies 1..{expected}, pelvis first): the file was written for "
            "another model or body set",
        )  # fmt: skip


def _check_fk(
    path: Path, body_pos: np.ndarray, root_quat: np.ndarray, joint_pos: np.ndarray
) -> float:
    """Largest distance between stored and FK body positions on the first, middle, last frame."""
    t = len(joint_pos)
    frames = sorted({0, t // 2, t - 1})
    qpos = np.concatenate([body_pos[frames, 0], root_quat[frames], joint_pos[frames]], axis=1)
    fk_pos, _ = forward_bodies(qpos)
    err = np.linalg.norm(fk_pos - body_pos[frames], axis=-1)
    worst = float(err.max())
    if worst > FK_TOLERANCE_M:
        f, b = np.unravel_index(int(np.argmax(err)), err.shape)
        raise MotionFileError(
            path, "body_pos_w", f"frame {frames[f]}: body {b} ({body_names()[b]}) is {worst:.3f} m "
            "from MuJoCo FK of the stored root and joint_pos: the joints or bodies are not in the "
            "G1's MuJoCo order (Isaac Lab / BeyondMimic files order them breadth-first) or the "
            "model differs; pass check_fk=False to read it anyway",
        )  # fmt: skip
    return worst


def looks_like_mjlab_npz(path: str | Path) -> bool:
    """Content sniff without loading arrays: the archive holds mjlab's keys."""
    try:
        with zipfile.ZipFile(path) as z:
            names = {n.removesuffix(".npy") for n in z.namelist()}
    except (OSError, zipfile.BadZipFile):
        return False
    return set(REQUIRED) <= names
