"""The zero-residual feasibility check: a model that must stand, one that must fall, references
from a generator and from clips, and the gains table it chose."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.models.report import prior_markdown
from runlab.pipeline.curate.config import load_curate_config
from runlab.robot import load_g1
from runlab.sim.config import load_sim_config
from runlab.sim.feasibility import (
    clip_references,
    cmg_references,
    commanded_displacement,
    constant_references,
    track_references,
)
from runlab.sim.feasibility_report import prior_feasibility

NOMINAL = ["randomization.enabled=false"]


@pytest.fixture(scope="module")
def default_pose() -> np.ndarray:
    return np.r_[load_g1().default_qpos("default")[7:], np.zeros(29)]


def test_the_chosen_gains_hold_the_default_pose(default_pose):
    cfg = load_sim_config(NOMINAL)
    res = track_references(cfg, constant_references(default_pose, 1, 251))
    assert not res.fell[0] and res.time_to_fall[0] == pytest.approx(5.0)
    assert res.tracking_error[0] < 0.05
    assert np.linalg.norm(res.drift_xy[0]) < 0.1


def test_armature_gains_cannot_hold_any_pose(default_pose):
    """At 10 Hz the two ankles give 57 N·m/rad against the ≈ 220 N·m/rad the body needs."""
    cfg = load_sim_config([*NOMINAL, "sim.actuation.natural_frequency_hz=10"])
    res = track_references(cfg, constant_references(default_pose, 1, 251))
    assert res.fell[0] and 0.5 < res.time_to_fall[0] < 3.0
    assert np.linalg.norm(res.drift_xy[0]) > 0.2


def test_a_reference_that_kicks_a_leg_out_falls(default_pose):
    """A leg swung far out sideways while standing: the PD follows it and the robot topples."""
    cfg = load_sim_config(NOMINAL)
    g1 = load_g1()
    ref = constant_references(default_pose, 1, 151)
    hip_roll = g1.joint_names.index("left_hip_roll_joint")
    ref[0, 10:, hip_roll] = np.minimum(g1.upper[hip_roll], 1.5)
    res = track_references(cfg, ref)
    assert res.fell[0]


def test_a_scripted_residual_acts_on_the_targets_and_sees_the_state(default_pose):
    """The same kick as a residual on a reference that stands: it falls; a residual that
    cancels a kicking reference's kick from step 10 on keeps it standing."""
    cfg = load_sim_config(NOMINAL)
    g1 = load_g1()
    hip_roll = g1.joint_names.index("left_hip_roll_joint")
    kick = np.minimum(g1.upper[hip_roll], 1.5) - default_pose[hip_roll]
    seen: list[float] = []

    def push(state, t):
        seen.append(float(state.qpos[0, 2]))  # the base height it is handed
        out = np.zeros((1, 29))
        out[0, hip_roll] = kick if t >= 10 else 0.0
        return out

    stands = constant_references(default_pose, 1, 151)
    assert track_references(cfg, stands, residual=push).fell[0]
    assert 0.5 < seen[0] < 1.0  # the spawn state, before the first step
    kicking = stands.copy()
    kicking[0, 10:, hip_roll] += kick

    def cancel(state, t):
        out = np.zeros((1, 29))
        out[0, hip_roll] = -kick if t >= 10 else 0.0
        return out

    assert not track_references(cfg, kicking, residual=cancel).fell[0]


def test_action_scale_is_separate_from_kp():
    from runlab.sim.model import build_sim_model

    at = "sim.actuation.action_scale_hz="
    stiff = build_sim_model(load_sim_config([f"{at}10"]))
    soft = build_sim_model(load_sim_config(["sim.actuation.natural_frequency_hz=10", f"{at}10"]))
    assert np.allclose(stiff.actuation.kp, 9.0 * soft.actuation.kp)
    assert np.allclose(stiff.actuation.action_scale, soft.actuation.action_scale)
    coupled = build_sim_model(load_sim_config([f"{at}30"]))
    assert np.allclose(coupled.actuation.action_scale, soft.actuation.action_scale / 9.0)


def test_generator_references_start_standing_and_report_per_command(tiny_generator):
    cfg = load_sim_config(["sim.episode.length_s=1.0"])
    cmd = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    refs = cmg_references(tiny_generator, cmd, 11)
    assert refs.shape == (2, 11, 58)
    assert np.allclose(refs[:, 0], tiny_generator.standing.double().numpy(), atol=1e-6)
    out = prior_feasibility(tiny_generator, cfg, tuple(map(tuple, cmd)), draws=2)
    assert [r["n"] for r in out["rows"]] == [1, 1, 2, 2]
    assert all(0.0 < r["time_to_fall_s"] <= 1.0 for r in out["rows"])
    assert len(prior_markdown(out)) == 4 + len(out["rows"])


def test_commanded_displacement_follows_the_arc():
    xy = commanded_displacement(np.array([[1.0, 0.0, 0.0], [1.0, 0.0, np.pi / 2]]), 1.0)
    assert xy[0] == pytest.approx([1.0, 0.0])
    r = 1.0 / (np.pi / 2)  # quarter circle of radius v/ω
    assert xy[1] == pytest.approx([r, r])


def test_clip_references_start_from_the_clip_root(default_pose):
    t = 20
    q = np.repeat(default_pose[None, :29], t, 0)
    qd = np.zeros((t, 29))
    yaw = np.pi / 2  # heading +y: the walk along world y is straight ahead
    pos = np.c_[np.zeros(t), np.linspace(0, 0.38, t), np.full(t, 0.76)]
    quat = np.tile([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], (t, 1))
    refs, lengths, xy, base = clip_references([q, q[:10]], [qd, qd[:10]], [pos, pos[:10]],
                                              [quat, quat[:10]], 50.0)  # fmt: skip
    assert refs.shape == (2, t, 58) and lengths.tolist() == [t, 10]
    assert np.allclose(refs[1, 10:, :29], q[9])  # a short clip holds its last pose
    assert xy[0] == pytest.approx([0.38, 0.0], abs=1e-9)
    assert base.quat[0] == pytest.approx([1, 0, 0, 0], abs=1e-9)  # yaw removed
    assert base.velocity[0, :2] == pytest.approx([1.0, 0.0], abs=1e-9)


def _standing_clip(q: np.ndarray, seconds: float = 2.0, fps: float = 50.0) -> dict:
    n = round(seconds * fps)
    return {
        "joint_pos": np.repeat(q[None, :29], n, 0),
        "joint_vel": np.zeros((n, 29)),
        "root_pos": np.tile([0.0, 0.0, 0.76], (n, 1)),
        "root_quat": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        "contact": np.ones((n, 2)),
    }


def test_curation_rejects_a_standing_start_the_controller_cannot_hold(default_pose):
    from runlab.pipeline.curate.feasibility import feasibility_reason, standing_start

    rule = load_curate_config().reject["feasibility"]
    at_rest = np.zeros((100, 3))
    assert feasibility_reason(_standing_clip(default_pose), at_rest, 50.0, rule) is None
    g1 = load_g1()
    bent = default_pose.copy()  # bowed far forward at the hips: the CoM ahead of the toes
    for side in ("left", "right"):
        bent[g1.joint_names.index(f"{side}_hip_pitch_joint")] = -1.4
    reason = feasibility_reason(_standing_clip(bent), at_rest, 50.0, rule)
    assert reason is not None and reason.startswith("feasibility: fell at")
    off = {**rule, "enabled": False}
    assert feasibility_reason(_standing_clip(bent), at_rest, 50.0, off) is None
    # a clip opening mid-stride is not judged
    walking = _standing_clip(bent)
    walking["contact"][:, 1] = 0.0
    assert standing_start(walking["contact"], 50.0, 5.0) == 0
    assert feasibility_reason(walking, at_rest, 50.0, rule) is None


def test_only_a_still_opening_is_judged(default_pose):
    """Both feet down is not standing still: a turn on the spot or a weight shift from the first
    frame is motion the open-loop prior cannot hold, so the physics check leaves it alone."""
    from runlab.pipeline.curate.feasibility import feasibility_reason, standing_start, still_frames

    rule = load_curate_config().reject["feasibility"]
    g1 = load_g1()
    bent = default_pose.copy()
    for side in ("left", "right"):
        bent[g1.joint_names.index(f"{side}_hip_pitch_joint")] = -1.4
    clip = _standing_clip(bent)
    turning = np.zeros((100, 3))
    turning[:, 2] = 0.5  # rad/s on the spot, both feet down
    assert not still_frames(turning, clip["joint_vel"], rule).any()
    assert feasibility_reason(clip, turning, 50.0, rule) is None
    shifting = {**clip, "joint_vel": np.full((100, 29), 0.5)}
    assert feasibility_reason(shifting, np.zeros((100, 3)), 50.0, rule) is None
    # still for the first second, then turning: judged over that second only
    turning[:50, 2] = 0.0
    still = still_frames(turning, clip["joint_vel"], rule)
    assert standing_start(clip["contact"], 50.0, 5.0, still) == 50
    reason = feasibility_reason(clip, turning, 50.0, rule)
    assert reason is not None and "of its 0.98 s still standing start" in reason


def test_the_command_says_what_is_missing_in_one_line(tmp_path, capsys):
    from runlab.sim.feasibility_report import main

    assert main(["--store", "--data", str(tmp_path)]) == 2
    assert main(["--cmg-run", "nope", "--data", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "no clip store" in err[0] and "'nope'" in err[1]
