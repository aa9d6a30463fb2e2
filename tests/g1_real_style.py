"""Project-made G1 clips in the style of real retargeted G1 data (mjlab npz at 50 fps).

Real G1 motion shipped for training policies has hands that swing past the hips (the simulator's
fat capsules meet there, the robot's own shells barely do) and soles that roll 1-4 cm through
the floor in part of the frames. These clips start from a fixture walk retargeted by runlab and
add exactly that, plus the two cases curation must still reject: an arm pressed into the torso
and a foot 6 cm through the floor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from runlab.datasets.store import ClipStore
from runlab.paths import body_models_dir, fixtures_dir
from runlab.pipeline.retarget.batch import run_retarget
from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.sources.formats import write_mjlab_npz
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import G1

FPS = 50.0
SECONDS = 4.0
ARM_SWING_HZ = 0.9
# An arm swung back with the hand beside the hip: 5 cm into the hip capsule, clear of the meshes.
PAST_HIP = {"shoulder_pitch": 0.6, "shoulder_roll": -0.1, "elbow": 0.4, "wrist_yaw": 0.0}
INTO_TORSO = {"shoulder_roll": -0.4}  # the upper arm 6 cm inside the torso's shell
DIP_M = 0.02
DEEP_DIP_M = 0.06
FOLDER = "WalkandStyle"


def retargeted_walk(small_data: Path, scratch: Path, g1: G1) -> RobotMotion:
    """The first ``SECONDS`` of the fixture walk_1p3, retargeted to the G1 by runlab."""
    (src,) = fixtures_dir(small_data).rglob("walk_1p3_poses.npz")
    folder = scratch / "walk_src"
    folder.mkdir(parents=True)
    with np.load(src) as npz:
        arrays = {k: npz[k] for k in npz.files}
    n = int(SECONDS * float(arrays["mocap_framerate"]))
    cut = {k: v[:n] if k in ("poses", "trans", "dmpls") else v for k, v in arrays.items()}
    np.savez(folder / "walk_poses.npz", **cut)
    store = scratch / "walk_store"
    summary = run_retarget(folder, store, load_retarget_config(), body_models_dir(small_data),
                           True, progress=False)  # fmt: skip
    assert summary["counts"]["retargeted"] == 1, summary["failed"]
    f = ClipStore(store).frames(columns=["root_pos", "root_quat", "joint_pos"]).to_pydict()
    return RobotMotion(
        src, "mjlab-npz", FPS, np.array(f["root_pos"]), np.array(f["root_quat"]),
        np.array(f["joint_pos"]), tuple(g1.joint_names),
    )  # fmt: skip


def _set_arms(motion: RobotMotion, g1: G1, pose: dict[str, float], weight: np.ndarray
              ) -> RobotMotion:  # fmt: skip
    """Both arms blended towards ``pose`` (given for the left arm, mirrored for the right)."""
    q = motion.joint_pos.copy()
    for joint, left in pose.items():
        flip = -1.0 if ("roll" in joint or "yaw" in joint) else 1.0
        for side, sign in (("left", 1.0), ("right", flip)):
            i = g1.joint_index(f"{side}_{joint}_joint")
            q[:, i] = (1 - weight) * q[:, i] + weight * sign * left
    return RobotMotion(motion.source, motion.source_format, motion.fps, motion.root_pos,
                       motion.root_quat, q, motion.joint_names)  # fmt: skip


def _dipped(motion: RobotMotion, depth: float) -> RobotMotion:
    """The base lowered by ``depth`` in two 0.4 s bumps: the soles go through the floor there."""
    t = np.arange(motion.n_frames) / FPS
    bump = np.zeros_like(t)
    for start in (1.0, 2.4):
        inside = (t >= start) & (t <= start + 0.4)
        bump[inside] = np.sin(np.pi * (t[inside] - start) / 0.4) ** 2
    root = motion.root_pos.copy()
    root[:, 2] -= depth * bump
    return RobotMotion(motion.source, motion.source_format, motion.fps, root, motion.root_quat,
                       motion.joint_pos, motion.joint_names)  # fmt: skip


def write_real_style_clips(small_data: Path, out: Path, g1: G1) -> dict[str, RobotMotion]:
    """``out/WalkandStyle/*.npz``: hands past the hips, a sole rolling through the floor (and a
    milder take of each: all four to keep), an arm into the torso and a foot deep through the
    floor (both to reject)."""
    walk = retargeted_walk(small_data, out.parent / f"{out.name}_scratch", g1)
    t = np.arange(walk.n_frames) / FPS
    swing = 0.5 * (1 - np.cos(2 * np.pi * ARM_SWING_HZ * t))  # 0..1, hands at the hips at 1
    clips = {
        "walk_hands_at_hips": _set_arms(walk, g1, PAST_HIP, swing),
        "walk_sole_through_floor": _dipped(walk, DIP_M),
        # two more takes to keep, so that a CMG split has motions for train, val and test
        "walk_hands_half_way": _set_arms(walk, g1, PAST_HIP, 0.5 * swing),
        "walk_sole_through_floor_lightly": _dipped(walk, DIP_M / 2),
        "walk_arm_into_torso": _set_arms(walk, g1, INTO_TORSO, np.ones_like(t)),
        "walk_foot_deep_in_floor": _dipped(walk, DEEP_DIP_M),
    }
    folder = out / FOLDER
    folder.mkdir(parents=True)
    for name, motion in clips.items():
        write_mjlab_npz(motion, folder / f"{name}.npz")
    return clips
