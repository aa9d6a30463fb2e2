"""The contact-switched balance feedback: which table acts on which leg, the gain layout and its
errors, the search's plumbing, and the feedback in the environment's and the check's targets."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from runlab.config import ConfigError
from runlab.joints import JOINT_ORDER
from runlab.robot import load_g1
from runlab.sim.balance import (
    FEATURES,
    BalanceGains,
    balance_features,
    balance_feedback,
    parameters,
    state_feedback,
)
from runlab.sim.balance_search import (
    SearchConfig,
    fall_times,
    gains_toml,
    main,
    search_gains,
)
from runlab.sim.config import load_sim_config
from runlab.sim.env import G1Env
from runlab.sim.feasibility import constant_references, track_references
from runlab.sim.variants import Variant

J = JOINT_ORDER.index
NOMINAL = ["randomization.enabled=false"]


def _features(pitch=0.0, roll=0.0, vx=0.0, n=1) -> torch.Tensor:
    g = torch.tensor([[np.sin(pitch), -np.sin(roll) * np.cos(pitch), 0.0]] * n, dtype=torch.float32)
    g[:, 2] = -torch.sqrt(1 - (g[:, :2] ** 2).sum(-1))
    return balance_features(g, torch.zeros(n, 3), torch.tensor([[vx, 0.0]] * n), torch.zeros(n, 3))


def test_stance_gains_act_on_legs_in_contact_and_swing_gains_on_legs_in_the_air():
    gains = BalanceGains.from_dict(
        {
            "stance": {"ankle_pitch": {"pitch": 2.0}},
            "swing": {"hip_pitch": {"pitch": -1.0}, "hip_roll": {"roll_mirrored": 1.0}},
            "torso": {"waist_pitch": {"pitch": 0.5}},
        }
    )
    f = _features(pitch=0.1, roll=0.05)
    left_down = balance_feedback(gains, f, torch.tensor([[True, False]]))[0]
    assert left_down[J("left_ankle_pitch_joint")] == pytest.approx(0.2, abs=2e-3)
    assert left_down[J("right_ankle_pitch_joint")] == 0.0  # right is swinging
    assert left_down[J("right_hip_pitch_joint")] == pytest.approx(-0.1, abs=2e-3)
    assert left_down[J("left_hip_pitch_joint")] == 0.0
    assert left_down[J("right_hip_roll_joint")] == pytest.approx(-0.05, abs=2e-3)  # mirrored
    assert left_down[J("waist_pitch_joint")] == pytest.approx(0.05, abs=2e-3)
    arms = [J(n) for n in JOINT_ORDER if "shoulder" in n or "elbow" in n or "wrist" in n]
    assert (left_down[arms] == 0).all()
    both_up = balance_feedback(gains, f, torch.tensor([[False, False]]))[0]
    assert both_up[J("left_hip_roll_joint")] == pytest.approx(0.05, abs=2e-3)
    assert both_up[J("left_ankle_pitch_joint")] == 0.0


def test_pitch_is_positive_nose_down_and_the_offset_is_clipped():
    f = _features(pitch=0.2)
    assert f[0, 0, FEATURES.index("pitch")] == pytest.approx(0.2, abs=2e-3)
    assert f[0, 0, FEATURES.index("abs_pitch")] == pytest.approx(0.2, abs=2e-3)
    gains = BalanceGains.from_dict({"max_offset_rad": 0.1, "stance": {"knee": {"pitch": 5.0}}})
    out = balance_feedback(gains, f, torch.tensor([[True, True]]))[0]
    assert out[J("left_knee_joint")] == pytest.approx(0.1)


def test_one_gain_set_per_environment_in_a_batch():
    vec = torch.zeros((2, len(parameters())))
    k = [f"{t}.{r}.{f}" for t, r, f in parameters()].index("stance.knee.vx_error")
    vec[:, k] = torch.tensor([1.0, -1.0])
    gains = BalanceGains.from_vector(vec, 0.5)
    out = balance_feedback(gains, _features(vx=0.3, n=2), torch.ones((2, 2), dtype=torch.bool))
    assert out[:, J("left_knee_joint")].tolist() == pytest.approx([0.3, -0.3], abs=2e-3)
    with pytest.raises(ValueError, match="3 environments"):
        balance_feedback(gains, _features(n=3), torch.ones((3, 2), dtype=torch.bool))


def test_gain_layout_round_trips_through_the_toml_writer():
    import tomllib

    gains = BalanceGains.from_dict(load_sim_config().balance)
    again = BalanceGains.from_dict(tomllib.loads(gains_toml(gains)))
    torch.testing.assert_close(again.matrix, gains.matrix, atol=1e-5, rtol=0)
    assert again.max_offset_rad == gains.max_offset_rad
    torch.testing.assert_close(
        BalanceGains.from_vector(gains.to_vector(), 0.6).matrix, gains.matrix
    )


@pytest.mark.parametrize(
    ("cfg", "message"),
    [
        ({"stance": {"elbow": {"pitch": 1.0}}}, "unknown joint role 'elbow'"),
        ({"swing": {"knee": {"speed": 1.0}}}, "unknown feature 'speed'"),
        ({"legs": {}}, "unknown balance tables"),
        ({"stance": {"knee": {"pitch": "1"}}}, "must be a number"),
        ({"max_offset_rad": 0}, "positive number"),
    ],
)
def test_bad_gain_tables_say_which_key(cfg, message):
    with pytest.raises(ConfigError, match=message):
        BalanceGains.from_dict(cfg)


def test_search_settings_name_the_bad_gain():
    with pytest.raises(ConfigError, match=r"stance\.elbow\.pitch"):
        SearchConfig.from_dict({"free": ["stance.elbow.pitch"]})
    with pytest.raises(ConfigError, match="draws"):
        SearchConfig.from_dict({"free": ["stance.knee.pitch"], "draws": -1})


def test_feedback_reaches_the_targets_and_a_wrong_law_topples_a_standing_robot():
    """Zero gains change nothing; a law that bends the stance knees with forward tilt (positive
    feedback) brings down a pose the controller otherwise holds."""
    cfg = load_sim_config(NOMINAL)
    pose = np.r_[load_g1().default_qpos("default")[7:], np.zeros(29)]
    refs = constant_references(pose, 2, 151)
    zero = BalanceGains(torch.zeros((1, 3, 29, len(FEATURES))), 0.5)
    wrong = BalanceGains.from_dict(
        {"max_offset_rad": 1.0, "stance": {"hip_pitch": {"pitch": -20.0, "pitch_rate": -2.0}}}
    )
    both = BalanceGains(torch.cat([zero.matrix, wrong.matrix]), 1.0)
    t = fall_times_of(cfg, refs, both)
    plain = track_references(cfg, refs[:1])
    assert t[0] == pytest.approx(plain.time_to_fall[0])  # zero feedback: the plain check
    assert t[0] == pytest.approx(3.0) and t[1] < 3.0


def fall_times_of(cfg, refs, gains):
    from runlab.sim.balance_search import feedback_residual

    res = track_references(cfg, refs, residual=feedback_residual(gains, np.zeros((len(refs), 3))))
    return res.time_to_fall


def test_search_keeps_the_best_candidate_and_writes_loadable_gains(tiny_generator, tmp_path):
    cfg = load_sim_config(NOMINAL)
    search = SearchConfig.from_dict(
        {
            "free": ["stance.ankle_pitch.pitch", "swing.hip_roll.roll"],
            "commands": [[0.5, 0, 0]],
            "seconds": 0.6,
            "draws": 2,
        }
    )
    start = BalanceGains.from_dict({})
    rows = []
    result = search_gains(tiny_generator, cfg, start, search, 2, population=4, elite=2,
                          on_generation=rows.append)  # fmt: skip
    assert [r["generation"] for r in rows] == [0, 1]
    assert result.score >= result.start_score == pytest.approx(result.zero_score)
    assert rows[-1]["best_s"] == result.score
    again = fall_times(tiny_generator, cfg, result.gains, search.commands, 0.6, draws=2)
    assert again[0].mean() == pytest.approx(result.score)  # same draws, same score


def test_search_command_refuses_a_missing_run_in_one_line(tmp_path, capsys):
    code = main(["--data", str(tmp_path), "--cmg-run", "nope", "--out", str(tmp_path / "g.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "nope" in err[0]
    assert not (tmp_path / "g.toml").exists()


def test_environment_adds_the_feedback_to_the_residual_target(tiny_generator, sim_model):
    cfg = load_sim_config(NOMINAL)
    env = G1Env(cfg, tiny_generator, Variant("b", balance=True), 2, nthread=1, sim=sim_model)
    for _ in range(5):  # off the spawn pose, so the base has some tilt and speed
        env.step(torch.zeros((2, 29)))
    state, ref = env._state, env.ref[:, :29].clone()
    fb = state_feedback(env.balance, state.qpos, state.qvel, state.foot_contact,
                        env.commands.command)  # fmt: skip
    assert fb.abs().sum() > 0
    a = torch.full((2, 29), 0.1)
    env.step(a)
    expect = torch.clamp(ref + fb + 0.1 * env.action_scale, env.lower, env.upper)
    torch.testing.assert_close(env.last_record.joint_target, expect)
    env.close()
    with pytest.raises(ConfigError, match="needs residual"):
        Variant("x", balance=True, residual=False)


def test_feasibility_report_adds_the_feedback_from_a_gains_file(tiny_generator, tmp_path, capsys):
    from runlab.sim.feasibility_report import main as report

    cmg = tmp_path / "generator.pt"
    tiny_generator.save(cmg)
    gains = tmp_path / "gains.toml"
    gains.write_text(gains_toml(BalanceGains.from_dict(load_sim_config().balance)))
    args = ["--cmg", str(cmg), "--seconds", "0.4", "--draws", "1", "--json", str(tmp_path / "r")]
    assert report([*args, "--balance", str(gains)]) == 0
    assert "balance feedback" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("[stance]\nelbow = { pitch = 1.0 }\n")
    assert report([*args, "--balance", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.toml" in err[0] and "elbow" in err[0]


def test_speed_weighting_discounts_a_robot_that_does_not_go_where_it_is_told(tiny_generator):
    """The untrained generator barely moves the robot: at the standing command its time counts
    almost fully, at 0.5 m/s it is discounted by exp(-(0.5/0.25)^2) ≈ 0.02."""
    cfg = load_sim_config(NOMINAL)
    zero = BalanceGains.from_dict({})
    commands = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    plain = fall_times(tiny_generator, cfg, zero, commands, 0.6)[0]
    weighted = fall_times(tiny_generator, cfg, zero, commands, 0.6, speed_sigma=0.25)[0]
    assert weighted[0] > 0.5 * plain[0]
    assert weighted[1] < 0.1 * plain[1]
    with pytest.raises(ConfigError, match="speed_sigma"):
        SearchConfig.from_dict({"free": ["stance.knee.pitch"], "speed_sigma": -1})


def test_search_command_writes_gains_that_load_back(tiny_generator, tmp_path, capsys):
    from runlab.sim.balance import load_gains

    cmg = tmp_path / "generator.pt"
    tiny_generator.save(cmg)
    out = tmp_path / "found" / "gains.toml"
    args = ["--cmg", str(cmg), "--generations", "1", "--population", "3", "--elite", "1",
            "--set", "balance.search.seconds=0.4", "--set", "balance.search.draws=1",
            "--set", "balance.search.commands=[[0.5, 0.0, 0.0]]", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    assert "found gains" in capsys.readouterr().out
    gains = load_gains(out)
    assert gains.batch == 1 and not list(out.parent.glob("*.tmp"))
    history = json.loads(out.with_suffix(".json").read_text())["history"]
    assert [row["generation"] for row in history] == [0]
