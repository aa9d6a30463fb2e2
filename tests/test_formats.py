"""Motion file formats: round trips, quaternion conventions, FK, BVH conversion, bad input."""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path

import mujoco
import numpy as np
import pytest

from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats import (
    detect_format,
    read_bvh,
    read_gmr_pkl,
    read_lafan_csv,
    read_mjlab_npz,
    read_robot_motion,
    resample_robot_motion,
    write_lafan_csv,
    write_mjlab_npz,
    write_robot_motion,
)
from runlab.pipeline.sources.formats.lafan_csv import sidecar_path
from runlab.pipeline.sources.formats.mjlab_npz import body_names
from runlab.pipeline.sources.robot_motion import RobotMotion
from runlab.robot import load_g1

S = np.sqrt(0.5)
YAW_90_WXYZ = np.array([S, 0.0, 0.0, S])


@pytest.fixture(scope="module")
def g1():
    return load_g1()


def _motion(g1, n: int = 12, fps: float = 30.0) -> RobotMotion:
    """A smooth clip: walking forward along x while turning at 0.6 rad/s, joints swinging."""
    t = np.arange(n) / fps
    yaw = 0.6 * t
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)
    root = np.stack([1.2 * t, 0.1 * t, 0.78 + 0.01 * np.sin(5 * t)], axis=1)
    joints = 0.3 * np.sin(2.0 * t[:, None] + np.arange(29)[None, :])
    joints = np.clip(joints, g1.lower, g1.upper)
    return RobotMotion(Path("synthetic"), "test", fps, root, quat, joints, g1.joint_names)


# -- Unitree LAFAN1 CSV ---------------------------------------------------------------------------


def test_csv_round_trip(g1, tmp_path):
    motion = _motion(g1, fps=50.0)
    path = write_lafan_csv(motion, tmp_path / "clip.csv")
    back = read_lafan_csv(path)
    assert back.fps == 50.0 and back.meta["fps_source"] == "sidecar"
    assert back.source_format == "lafan1-csv" and back.joint_names == g1.joint_names
    # Values are written losslessly; only the quaternion's renormalisation may move the last bit.
    np.testing.assert_array_equal(back.joint_pos, motion.joint_pos)
    np.testing.assert_allclose(back.qpos, motion.qpos, rtol=0, atol=1e-15)


def test_csv_quaternion_is_xyzw_in_the_file(g1, tmp_path):
    motion = _motion(g1, n=3)
    motion = RobotMotion(
        motion.source, "test", 30.0, motion.root_pos, np.tile(YAW_90_WXYZ, (3, 1)),
        motion.joint_pos, motion.joint_names,
    )  # fmt: skip
    path = write_lafan_csv(motion, tmp_path / "yaw.csv", sidecar=False)
    first = [float(v) for v in path.read_text().splitlines()[0].split(",")]
    assert len(first) == 36
    np.testing.assert_allclose(first[3:7], [0.0, 0.0, S, S])
    back = read_lafan_csv(path)
    np.testing.assert_allclose(back.root_quat[0], [S, 0.0, 0.0, S])
    assert back.fps == 30.0 and back.meta["fps_source"] == "default"


def test_csv_fps_argument_beats_sidecar(g1, tmp_path):
    path = write_lafan_csv(_motion(g1), tmp_path / "clip.csv")
    assert json.loads(sidecar_path(path).read_text()) == {"fps": 30.0}
    assert read_lafan_csv(path, fps=120).fps == 120.0


def test_csv_writer_reorders_joints_by_name(g1, tmp_path):
    motion = _motion(g1)
    shuffled = motion.reordered(tuple(reversed(g1.joint_names)))
    back = read_lafan_csv(write_lafan_csv(shuffled, tmp_path / "clip.csv"))
    np.testing.assert_array_equal(back.joint_pos, motion.joint_pos)


def _csv_rows(g1, n: int = 3) -> list[list[str]]:
    m = _motion(g1, n=n)
    table = np.concatenate([m.root_pos, m.root_quat[:, [1, 2, 3, 0]], m.joint_pos], axis=1)
    return [[repr(v) for v in row] for row in table.tolist()]


def _write_rows(path: Path, rows: list[list[str]]) -> Path:
    path.write_text("".join(",".join(r) + "\n" for r in rows))
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda rows: rows[1].pop(), "row 2 has 35 columns"),
        (lambda rows: rows[2].__setitem__(4, "abc"), "row 3, column 5: 'abc' is not a number"),
        (lambda rows: rows[1].__setitem__(9, "nan"), "row 2, column 10: nan is not finite"),
        (lambda rows: rows[0].__setitem__(0, "inf"), "row 1, column 1: inf is not finite"),
        (lambda rows: rows[2].__setitem__(6, "2.0"), "row 3: quaternion"),
        (lambda rows: rows.insert(0, ["root_x"] + ["c"] * 35), "has no header row"),
        (lambda rows: rows.__delitem__(slice(1, None)), "has 1 frame"),
        (lambda rows: rows.clear(), "has no frames"),
    ],
)
def test_csv_bad_input_names_file_and_place(g1, tmp_path, edit, message):
    rows = _csv_rows(g1)
    edit(rows)
    path = _write_rows(tmp_path / "bad.csv", rows)
    with pytest.raises(MotionFileError, match=r"bad\.csv") as err:
        read_lafan_csv(path)
    assert message in str(err.value)


def test_csv_nearly_unit_quaternion_is_normalised(g1, tmp_path):
    rows = _csv_rows(g1)
    q = np.array([float(v) for v in rows[1][3:7]]) * 1.0005
    rows[1][3:7] = [repr(float(v)) for v in q]
    back = read_lafan_csv(_write_rows(tmp_path / "near.csv", rows))
    np.testing.assert_allclose(np.linalg.norm(back.root_quat, axis=1), 1.0, atol=1e-12)


def test_csv_bad_sidecar_names_the_sidecar(g1, tmp_path):
    path = write_lafan_csv(_motion(g1), tmp_path / "clip.csv")
    sidecar_path(path).write_text('{"rate": 30}')
    with pytest.raises(MotionFileError, match=r"clip\.csv\.json"):
        read_lafan_csv(path)


# -- mjlab npz ------------------------------------------------------------------------------------


def test_npz_round_trip_float32(g1, tmp_path):
    motion = _motion(g1, fps=50.0)
    path = write_mjlab_npz(motion, tmp_path / "clip.npz")
    with np.load(path) as data:
        assert data["fps"].shape == (1,) and float(data["fps"][0]) == 50.0
        for key in ("joint_pos", "joint_vel", "body_pos_w", "body_quat_w"):
            assert data[key].dtype == np.float32
        assert data["body_pos_w"].shape == (12, 30, 3)
    back = read_mjlab_npz(path)
    assert back.fps == 50.0 and back.source_format == "mjlab-npz"
    assert back.meta["fk_max_error_m"] < 1e-5
    # float32 storage: ~1e-7 relative.
    np.testing.assert_allclose(back.root_pos, motion.root_pos, atol=1e-6)
    np.testing.assert_allclose(back.root_quat, motion.root_quat, atol=1e-6)
    np.testing.assert_allclose(back.joint_pos, motion.joint_pos, atol=1e-6)


def test_npz_bodies_match_mujoco_fk(g1, tmp_path):
    motion = _motion(g1)
    path = write_mjlab_npz(motion, tmp_path / "clip.npz")
    model = g1.mj_model
    data = mujoco.MjData(model)
    with np.load(path) as npz:
        names = body_names()
        assert names[0] == "pelvis" and len(names) == model.nbody - 1
        for t in (0, 7):
            data.qpos[:] = motion.qpos[t]
            mujoco.mj_kinematics(model, data)
            np.testing.assert_allclose(npz["body_pos_w"][t], data.xpos[1:], atol=1e-6)
            np.testing.assert_allclose(
                np.abs(np.sum(npz["body_quat_w"][t] * data.xquat[1:], -1)), 1, atol=1e-6
            )
        torso = names.index("torso_link")
        data.qpos[:] = motion.qpos[3]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(
            npz["body_pos_w"][3, torso], data.xpos[g1.body_id("torso")], atol=1e-6
        )
        # Root = body 0: the free joint's pose.
        np.testing.assert_allclose(npz["body_pos_w"][:, 0], motion.root_pos, atol=1e-6)


def test_npz_velocities_and_yaw_convention(g1, tmp_path):
    motion = _motion(g1, n=10, fps=50.0)
    n = motion.n_frames
    quat = np.tile(YAW_90_WXYZ, (n, 1))
    steady = RobotMotion(
        motion.source, "test", 50.0, motion.root_pos, quat, motion.joint_pos, motion.joint_names
    )
    with np.load(write_mjlab_npz(steady, tmp_path / "yaw.npz")) as npz:
        np.testing.assert_allclose(npz["body_quat_w"][0, 0], [S, 0, 0, S], atol=1e-6)
    with np.load(write_mjlab_npz(motion, tmp_path / "turn.npz")) as npz:
        # Constant yaw rate 0.6 rad/s and root velocity (1.2, 0.1, ~) are recovered exactly.
        np.testing.assert_allclose(
            npz["body_ang_vel_w"][:, 0], np.tile([0, 0, 0.6], (n, 1)), atol=1e-5
        )
        np.testing.assert_allclose(
            npz["body_lin_vel_w"][1:-1, 0, :2], np.tile([1.2, 0.1], (n - 2, 1)), atol=1e-5
        )
        expected = np.gradient(motion.joint_pos, 1 / 50.0, axis=0)
        np.testing.assert_allclose(npz["joint_vel"], expected, atol=1e-5)


def _rewrite(path: Path, **changes) -> Path:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    np.savez(path, **arrays)
    return path


def test_npz_other_joint_order_is_refused(g1, tmp_path):
    path = write_mjlab_npz(_motion(g1), tmp_path / "isaac.npz")
    with np.load(path) as data:
        permuted = data["joint_pos"][:, np.roll(np.arange(29), 3)]
    _rewrite(path, joint_pos=permuted)
    with pytest.raises(MotionFileError, match=r"isaac\.npz.*not in the G1's MuJoCo order"):
        read_mjlab_npz(path)
    assert read_mjlab_npz(path, check_fk=False).n_frames == 12


def test_npz_bad_input(g1, tmp_path):
    path = write_mjlab_npz(_motion(g1), tmp_path / "clip.npz")
    with np.load(path) as data:
        body_pos, joint_pos = data["body_pos_w"], data["joint_pos"]
    _rewrite(path, body_pos_w=body_pos[:, :20])
    with pytest.raises(MotionFileError, match=r"clip\.npz: key 'body_pos_w'"):
        read_mjlab_npz(path)
    bad = joint_pos.copy()
    bad[4, 2] = np.nan
    _rewrite(path, body_pos_w=body_pos, joint_pos=bad)
    with pytest.raises(MotionFileError, match=r"'joint_pos': frame 4, index \[2\]"):
        read_mjlab_npz(path)
    np.savez(tmp_path / "partial.npz", fps=np.array([50.0]), joint_pos=joint_pos)
    with pytest.raises(MotionFileError, match=r"partial\.npz: key 'body_pos_w': missing"):
        read_mjlab_npz(tmp_path / "partial.npz")


# -- GMR pkl --------------------------------------------------------------------------------------


def test_gmr_pkl_reads_xyzw_and_ignores_extras(g1, tmp_path):
    n = 5
    content = {
        "fps": 30,
        "root_pos": np.tile([0.0, 0.0, 0.79], (n, 1)),
        "root_rot": np.tile([0.0, 0.0, S, S], (n, 1)),  # x y z w: 90 degrees about z
        "dof_pos": np.zeros((n, 29)),
        "local_body_pos": None,
        "link_body_list": ["pelvis", "torso_link"],
    }
    path = tmp_path / "clip.pkl"
    with path.open("wb") as f:
        pickle.dump(content, f)
    assert detect_format(path) == "gmr-pkl"
    motion = read_robot_motion(path)
    assert motion.source_format == "gmr-pkl" and motion.fps == 30.0
    np.testing.assert_allclose(motion.root_quat, np.tile(YAW_90_WXYZ, (n, 1)))
    assert motion.meta["ignored_keys"] == ["link_body_list", "local_body_pos"]


class _Exploit:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_gmr_malicious_pkl_is_refused_without_running(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pkl"
    with path.open("wb") as f:
        pickle.dump({"fps": 30, "root_pos": _Exploit(marker)}, f)
    with pytest.raises(MotionFileError, match=r"evil\.pkl.*refused"):
        read_gmr_pkl(path)
    assert not marker.exists()


def test_gmr_bad_shapes_name_the_key(tmp_path):
    path = tmp_path / "short.pkl"
    with path.open("wb") as f:
        pickle.dump({"fps": 30, "root_pos": np.zeros((4, 3)), "root_rot": np.zeros((4, 4)),
                     "dof_pos": np.zeros((4, 23))}, f)  # fmt: skip
    with pytest.raises(MotionFileError, match=r"short\.pkl: key 'dof_pos': has shape \(4, 23\)"):
        read_gmr_pkl(path)


# -- BVH ------------------------------------------------------------------------------------------

ROT = ("Zrotation", "Yrotation", "Xrotation")
POS = ("Xposition", "Yposition", "Zposition")


def _node(name, offset, channels, children=(), end=None):
    return (name, offset, channels, list(children), end)


def _render(node, depth: int = 0, kind: str = "ROOT") -> list[str]:
    name, offset, channels, children, end = node
    pad = "\t" * depth
    out = [f"{pad}{kind} {name}", f"{pad}{{", f"{pad}\tOFFSET {' '.join(map(str, offset))}"]
    if channels:
        out.append(f"{pad}\tCHANNELS {len(channels)} {' '.join(channels)}")
    for child in children:
        out += _render(child, depth + 1, "JOINT")
    if end is not None:
        out += [
            f"{pad}\tEnd Site",
            f"{pad}\t{{",
            f"{pad}\t\tOFFSET {' '.join(map(str, end))}",
            f"{pad}\t}}",
        ]
    out.append(f"{pad}}}")
    return out


def _walk(node):
    yield node
    for child in node[3]:
        yield from _walk(child)


def _bvh(root, frames: list[dict[str, dict[str, float]]], frame_time: float, path: Path) -> Path:
    """Frames give channel values by joint; position channels default to the OFFSET (as LAFAN1)."""
    lines = [
        "HIERARCHY",
        *_render(root),
        "MOTION",
        f"Frames: {len(frames)}",
        f"Frame Time: {frame_time}",
    ]
    for frame in frames:
        values = []
        for name, offset, channels, _, _ in _walk(root):
            given = frame.get(name, {})
            for ch in channels:
                default = offset["XYZ".index(ch[0])] if ch.endswith("position") else 0.0
                values.append(given.get(ch, default))
        lines.append(" ".join(f"{v:.6f}" for v in values))
    path.write_text("\n".join(lines) + "\n")
    return path


def _lafan_like():
    """LAFAN1's layout: every joint has 6 channels, every bone lies along its local +x."""
    six = POS + ROT

    def leg(side, z):
        toe = _node(f"{side}Toe", (15, 0, 0), six)
        foot = _node(f"{side}Foot", (40, 0, 0), six, [toe])
        knee = _node(f"{side}Leg", (40, 0, 0), six, [foot])
        return _node(f"{side}UpLeg", (0, 0, z), six, [knee])

    spine = _node(
        "Spine",
        (7, 0, 0),
        six,
        [_node("Spine1", (12, 0, 0), six, [_node("Spine2", (12, 0, 0), six)])],
    )
    return _node("Hips", (0, 0, 0), six, [leg("Left", 10), leg("Right", -10), spine])


def _cmu_like(left_hip_channels=ROT):
    """cgspeed's layout: 6 channels on the root, 3 elsewhere; zero pose a y-up T-pose facing +z."""

    def leg(side, sign):
        toe = _node(f"{side}ToeBase", (0, -0.5, 2), ROT, end=(0, 0, 1))
        foot = _node(f"{side}Foot", (0, -7, 0), ROT, [toe])
        knee = _node(f"{side}Leg", (0, -7, 0), ROT, [foot])
        channels = left_hip_channels if side == "Left" else ROT
        hip = _node(f"{side}UpLeg", (sign * 1.5, -1, 0), tuple(channels), [knee])
        return _node(f"{side[0]}HipJoint", (0, 0, 0), ROT, [hip])

    def arm(side, sign):
        hand = _node(f"{side}Hand", (sign * 2, 0, 0), ROT)
        fore = _node(f"{side}ForeArm", (sign * 3, 0, 0), ROT, [hand])
        upper = _node(f"{side}Arm", (sign * 2, 0, 0), ROT, [fore])
        return _node(f"{side}Shoulder", (sign * 1, 1, 0), ROT, [upper])

    head = _node("Head", (0, 1, 0), ROT, end=(0, 1, 0))
    chest = _node(
        "Spine1",
        (0, 2, 0),
        ROT,
        [_node("Neck", (0, 1.5, 0), ROT, [head]), arm("Left", 1), arm("Right", -1)],
    )
    back = _node("LowerBack", (0, 0, 0), ROT, [_node("Spine", (0, 2, 0), ROT, [chest])])
    return _node("Hips", (0, 0, 0), POS + ROT, [leg("Left", 1), leg("Right", -1), back])


def test_bvh_lafan_like_positions_units_and_heading(tmp_path):
    frames = [
        {"Hips": {"Xposition": 0, "Yposition": 0, "Zposition": 0}},
        # Upright: hips local +x (the spine) to BVH +y; thighs turned to point down.
        {"Hips": {"Xposition": 10, "Yposition": 90, "Zposition": 20, "Zrotation": 90},
         "LeftUpLeg": {"Zrotation": 180}},
    ]  # fmt: skip
    path = _bvh(_lafan_like(), frames, 0.033333, tmp_path / "walk1_subject5.bvh")
    assert detect_format(path) == "bvh"
    human = read_bvh(path)
    assert human.meta["skeleton"] == "lafan1" and human.subject == "subject5"
    assert human.fps == 30.0 and human.source_format == "bvh"
    i = {
        name: human.index(name)
        for name in ("pelvis", "left_hip", "right_hip", "left_knee", "spine1")
    }
    # Rest pose: pelvis at the origin, left hip at +y, right hip at -y: facing +x, in metres.
    np.testing.assert_allclose(human.rest_positions[i["pelvis"]], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(human.rest_positions[i["left_hip"]], [0, 0.10, 0], atol=1e-12)
    np.testing.assert_allclose(human.rest_positions[i["right_hip"]], [0, -0.10, 0], atol=1e-12)
    # The zero-rotation frame is the rest pose.
    np.testing.assert_allclose(human.positions[0], human.rest_positions, atol=1e-12)
    np.testing.assert_allclose(human.rotations[0], human.rest_rotations, atol=1e-12)
    # Hand-computed (BVH cm: hips (10,90,20), spine (10,97,20), left hip (10,90,30), knee
    # (10,50,30)); runlab = (-x, z, y) / 100 for this skeleton's heading turn.
    f1 = human.positions[1]
    np.testing.assert_allclose(f1[i["pelvis"]], [-0.10, 0.20, 0.90], atol=1e-9)
    np.testing.assert_allclose(f1[i["spine1"]], [-0.10, 0.20, 0.97], atol=1e-9)
    np.testing.assert_allclose(f1[i["left_hip"]], [-0.10, 0.30, 0.90], atol=1e-9)
    np.testing.assert_allclose(f1[i["left_knee"]], [-0.10, 0.30, 0.50], atol=1e-9)
    world = np.array(human.meta["world_from_bvh"])
    np.testing.assert_allclose(world @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # y up -> z up
    # Orientations keep BVH joint axes: the zero pose's are all the world rotation itself.
    np.testing.assert_allclose(human.rest_rotations, np.broadcast_to(world, (12, 3, 3)), atol=1e-12)
    # Frame 1's pelvis: turned +90 degrees about BVH z, i.e. about runlab's -y.
    rz90 = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(human.rotations[1][i["pelvis"]], world @ rz90, atol=1e-12)


def test_bvh_cmu_like_yaw_and_knee(tmp_path):
    u = 0.056444
    frames = [
        {},
        {"Hips": {"Yposition": 17, "Yrotation": 90}},  # turn 90 degrees left about BVH up
        {"LeftUpLeg": {"Xrotation": 90}},  # thigh swings: the knee goes to the back (-z)
    ]
    human = read_bvh(_bvh(_cmu_like(), frames, 0.0083333, tmp_path / "07_01.bvh"))
    assert human.meta["skeleton"] == "cmu" and human.subject == "07" and human.fps == 120.0
    hip, knee, foot = (human.index(n) for n in ("left_hip", "left_knee", "left_foot"))
    # cgspeed zero pose faces BVH +z; runlab = (z, x, y) * unit: toes forward along +x, left at +y.
    np.testing.assert_allclose(human.rest_positions[hip], [0, 1.5 * u, -1 * u], atol=1e-12)
    assert human.rest_positions[foot][0] > 0
    assert "LeftToeBase_end" in human.joint_names and "LHipJoint" in human.joint_names
    # Frame 1: BVH left hip = (0, 16, -1.5) -> runlab (-1.5, 0, 16) * u; a 90 degree yaw.
    np.testing.assert_allclose(human.positions[1][hip], [-1.5 * u, 0, 16 * u], atol=1e-9)
    pelvis = human.index("pelvis")
    delta = human.rotations[1][pelvis] @ human.rest_rotations[pelvis].T
    np.testing.assert_allclose(delta, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-9)
    # Frame 2: knee at BVH (1.5, -1, -7) -> runlab (-7, 1.5, -1) * u.
    np.testing.assert_allclose(human.positions[2][knee], [-7 * u, 1.5 * u, -1 * u], atol=1e-9)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t: t.replace("Frame Time: 0.0083333\n", ""), "expected 'Frame Time: <value>'"),
        (
            lambda t: t.replace("Frame Time: 0.0083333", "Frame Time: 0"),
            "Frame Time must be positive",
        ),
        (lambda t: t.replace("OFFSET 0 -7 0", "OFFSET 0 -7", 1), "is not a number"),
        (
            lambda t: t.replace(
                "\tCHANNELS 3 Zrotation Yrotation Xrotation",
                "\tCHANNELS 3 Zrotation Yrotation Wrotation",
                1,
            ),
            "unknown channel 'Wrotation'",
        ),
        (lambda t: t.replace("MOTION", "}\nMOTION"), "unexpected '}' after the root"),
        (lambda t: t.replace("Frames: 2", "Frames: 3"), "Frames says 3, the file has 2"),
        (lambda t: t.replace("HIERARCHY", "HIERARCH"), "does not start with HIERARCHY"),
    ],
)
def test_bvh_bad_input_names_file_and_line(tmp_path, mutate, message):
    good = _bvh(_cmu_like(), [{}, {}], 0.0083333, tmp_path / "good.bvh")
    bad = tmp_path / "bad.bvh"
    bad.write_text(mutate(good.read_text()))
    with pytest.raises(MotionFileError, match=r"bad\.bvh") as err:
        read_bvh(bad)
    assert message in str(err.value)


@pytest.mark.parametrize(
    ("order", "knee_offset"),
    [("Xrotation Yrotation Zrotation", (0, 0, -7)), ("Yrotation Xrotation Zrotation", (-7, 0, 0))],
)
def test_bvh_channel_order_and_one_line_layout(tmp_path, order, knee_offset):
    """Euler channels compose in file order (Rx @ Ry vs Ry @ Rx); layout whitespace is free."""
    u = 0.056444
    frames = [{}, {"LeftUpLeg": {"Xrotation": 90, "Yrotation": 90}}]
    text = _bvh(_cmu_like(order.split()), frames, 0.01, tmp_path / "a.bvh").read_text()
    head, motion = text.split("MOTION")
    assert f"CHANNELS 3 {order}" in head
    path = tmp_path / "07_02.bvh"
    path.write_text(" ".join(head.split()) + "\nMOTION" + motion)  # hierarchy on one line
    human = read_bvh(path)
    hip = human.positions[1][human.index("left_hip")]
    knee = human.positions[1][human.index("left_knee")]
    bvh = np.array(knee_offset, dtype=float)
    np.testing.assert_allclose(knee - hip, np.array([bvh[2], bvh[0], bvh[1]]) * u, atol=1e-9)


def test_bvh_channel_count_mismatch_names_the_line(tmp_path):
    text = _bvh(_cmu_like(), [{}, {}, {}], 0.0083333, tmp_path / "good.bvh").read_text()
    lines = text.splitlines()
    lines[-2] += " 1.0"  # frame 1, the second-last line
    bad = tmp_path / "bad.bvh"
    bad.write_text("\n".join(lines) + "\n")
    n = len(lines) - 1
    with pytest.raises(MotionFileError, match=rf"bad\.bvh: line {n}: frame 1 has 76 values, the "
                       "hierarchy declares 75 channels"):  # fmt: skip
        read_bvh(bad)


def test_bvh_unknown_skeleton_and_single_frame(tmp_path):
    odd = _node("Root", (0, 0, 0), POS + ROT, [_node("Leg", (0, -1, 0), ROT)])
    with pytest.raises(
        MotionFileError,
        match=r"odd\.bvh: BVH skeleton not mapped: could not find "
        r"\['pelvis', 'left_hip', 'right_hip', 'left_ankle', 'right_ankle'\]",
    ):
        read_bvh(_bvh(odd, [{}, {}], 0.01, tmp_path / "odd.bvh"))
    with pytest.raises(MotionFileError, match=r"one\.bvh: has 1 frame"):
        read_bvh(_bvh(_cmu_like(), [{}], 0.01, tmp_path / "one.bvh"))


def test_bvh_is_not_robot_motion(tmp_path):
    path = _bvh(_cmu_like(), [{}, {}], 0.01, tmp_path / "01_01.bvh")
    with pytest.raises(MotionFileError, match="is human motion"):
        read_robot_motion(path)


# -- registry and resampling ----------------------------------------------------------------------


def test_detect_format_by_extension_and_content(g1, tmp_path):
    motion = _motion(g1)
    assert detect_format(write_robot_motion(motion, tmp_path / "a.csv")) == "lafan1-csv"
    assert detect_format(write_robot_motion(motion, tmp_path / "a.npz")) == "mjlab-npz"
    np.savez(tmp_path / "b_poses.npz", poses=np.zeros((2, 156)), trans=np.zeros((2, 3)),
             mocap_framerate=np.array(60.0))  # fmt: skip
    assert detect_format(tmp_path / "b_poses.npz") == "amass-smplh"
    # Unknown extensions fall back to content.
    (tmp_path / "a.motion").write_bytes((tmp_path / "a.csv").read_bytes())
    assert detect_format(tmp_path / "a.motion") == "lafan1-csv"
    (tmp_path / "z.data").write_bytes((tmp_path / "a.npz").read_bytes())
    assert detect_format(tmp_path / "z.data") == "mjlab-npz"
    bvh = _bvh(_cmu_like(), [{}, {}], 0.01, tmp_path / "c.bvh")
    (tmp_path / "c.mocap").write_text(bvh.read_text())
    assert detect_format(tmp_path / "c.mocap") == "bvh"
    (tmp_path / "notes.txt").write_text("hello\n")
    assert detect_format(tmp_path / "notes.txt") is None
    with pytest.raises(MotionFileError, match=r"notes\.txt: unrecognised motion format"):
        read_robot_motion(tmp_path / "notes.txt")


def test_resample_keeps_duration_and_samples(g1):
    motion = _motion(g1, n=31, fps=30.0)  # exactly 1 s
    out = resample_robot_motion(motion, 50.0)
    assert out.fps == 50.0 and out.n_frames == 51 and out.duration == pytest.approx(motion.duration)
    assert out.meta["original_fps"] == 30.0
    # Coincident samples (every 0.1 s) are the input's; the root turns at a constant rate.
    np.testing.assert_allclose(out.joint_pos[::5], motion.joint_pos[::3], atol=1e-12)
    yaw = 2 * np.arctan2(out.root_quat[:, 3], out.root_quat[:, 0])
    np.testing.assert_allclose(yaw, 0.6 * np.arange(51) / 50.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(out.root_quat, axis=1), 1.0, atol=1e-12)
    odd = resample_robot_motion(_motion(g1, n=12, fps=30.0), 50.0)  # 11/30 s
    assert 0 <= 11 / 30 - odd.duration < 1 / 50


@pytest.mark.parametrize("fps", [1e6, 5.0])
def test_every_robot_format_refuses_an_implausible_frame_rate(g1, tmp_path, fps):
    motion = _motion(g1, fps=50.0)
    csv = tmp_path / "m.csv"
    write_robot_motion(motion, csv)
    sidecar_path(csv).write_text(json.dumps({"fps": fps}))
    npz = tmp_path / "m.npz"
    write_robot_motion(motion, npz)
    _rewrite(npz, fps=np.array([fps]))
    pkl = tmp_path / "m.pkl"
    with pkl.open("wb") as f:
        pickle.dump({"fps": fps, "root_pos": motion.root_pos, "root_rot": motion.root_quat,
                     "dof_pos": motion.joint_pos}, f)  # fmt: skip
    for path in (csv, npz, pkl):
        with pytest.raises(MotionFileError, match=r"implausible frame rate .*\(10, 1000\]"):
            read_robot_motion(path)


def test_bvh_refuses_an_implausible_frame_time(tmp_path):
    path = _bvh(_lafan_like(), [{}, {}], 1e-6, tmp_path / "fast.bvh")
    with pytest.raises(MotionFileError, match=r"fast\.bvh.*implausible frame rate"):
        read_bvh(path)
