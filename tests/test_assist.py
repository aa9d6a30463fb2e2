"""The training assist: its schedule, the wrench's directions, and its effect in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from runlab.config import ConfigError
from runlab.sim.assist import AssistConfig, assist_wrench
from runlab.sim.config import load_sim_config
from runlab.sim.env import G1Env
from runlab.sim.variants import Variant

UPRIGHT = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
STILL = torch.zeros((1, 3))


def _pitched(angle: float) -> torch.Tensor:
    """A base pitched nose down by ``angle`` (a rotation about +y)."""
    return torch.tensor([[math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0]])


def test_the_schedule_holds_then_fades_to_zero():
    cfg = AssistConfig(enabled=True, fade_start=0.2, fade_end=0.6)
    assert [cfg.scale(i, 10) for i in (0, 2, 4, 6, 9)] == pytest.approx([1, 1, 0.5, 0, 0])
    assert AssistConfig(enabled=False).scale(0, 10) == 0.0


def test_the_adaptive_scale_weakens_when_falls_are_rare_and_strengthens_when_frequent():
    cfg = AssistConfig(enabled=True, adaptive=True, step=0.1, weaken_s=3.0, strengthen_s=1.5)
    assert cfg.adapted(1.0, 30.0, 0) == pytest.approx(0.9)  # no falls
    assert cfg.adapted(0.5, 30.0, 10) == pytest.approx(0.4)  # 3 s per fall
    assert cfg.adapted(0.5, 30.0, 15) == pytest.approx(0.5)  # 2 s per fall: kept
    assert cfg.adapted(0.5, 30.0, 25) == pytest.approx(0.6)  # 1.2 s per fall
    assert cfg.adapted(0.0, 30.0, 0) == 0.0 and cfg.adapted(1.0, 30.0, 30) == 1.0  # clamped


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"fade_start": 0.7, "fade_end": 0.5}, "fade_start <= fade_end"),
        ({"max_force": -1.0}, "max_force must be >= 0"),
        ({"gain": 1.0}, "unknown keys \\['gain'\\]"),
        ({"strengthen_s": 4.0, "weaken_s": 3.0}, "strengthen_s <= weaken_s"),
    ],
)
def test_bad_settings_say_which_key(raw, message):
    with pytest.raises(ConfigError, match=message):
        AssistConfig.from_dict(raw)


def test_no_wrench_on_an_upright_base_at_the_commanded_speed():
    cfg = AssistConfig(enabled=True)
    v = torch.tensor([[0.5, 0.0, 0.0]])
    w = assist_wrench(cfg, 1.0, UPRIGHT, STILL, v, torch.tensor([[0.5, 0.0, 0.0]]), 33.0)
    torch.testing.assert_close(w, torch.zeros((1, 6)))


def test_the_torque_rights_a_pitched_base_and_damps_its_rate():
    cfg = AssistConfig(enabled=True, tilt_stiffness=400.0, tilt_damping=0.0)
    w = assist_wrench(cfg, 1.0, _pitched(0.2), STILL, STILL, torch.zeros((1, 3)), 33.0)
    assert float(w[0, 4]) == pytest.approx(-400.0 * math.sin(0.2), rel=1e-5)  # about -y
    assert abs(float(w[0, 3])) < 1e-5 and float(w[0, 5]) == 0.0
    damped = AssistConfig(enabled=True, tilt_stiffness=0.0, tilt_damping=5.0)
    rate = torch.tensor([[0.5, 0.0, 2.0]])  # rolling, and yawing (left alone)
    w = assist_wrench(damped, 1.0, UPRIGHT, rate, STILL, torch.zeros((1, 3)), 33.0)
    torch.testing.assert_close(w[0, 3:], torch.tensor([-2.5, 0.0, 0.0]))


def test_the_force_pulls_toward_the_command_in_the_heading_frame_and_is_capped():
    cfg = AssistConfig(enabled=True, speed_gain=2.0, max_force=100.0)
    yawed = torch.tensor([[math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]])  # facing +y
    small = assist_wrench(cfg, 0.5, yawed, STILL, STILL, torch.tensor([[0.5, 0.0, 0.0]]), 33.0)
    torch.testing.assert_close(small[0, :3], torch.tensor([0.0, 0.5 * 2.0 * 33.0 * 0.5, 0.0]))
    big = assist_wrench(cfg, 1.0, UPRIGHT, STILL, STILL, torch.tensor([[2.0, 0.0, 0.0]]), 33.0)
    assert float(big[0, :3].norm()) == pytest.approx(100.0)


def test_the_assist_keeps_a_toppling_robot_up_only_when_scaled(sim_model):
    # Direct tracking of the default pose with zero action, kicked at 3 rad/s of pitch rate:
    # it falls with the assist's scale at 0 (every user but the trainer), not at scale 1.
    cfg = load_sim_config(
        [
            "randomization.enabled=false",
            "sim.episode.gait_start.fraction=0",
            "sim.assist.enabled=true",
        ]
    )
    fell = {}
    for scale in (0.0, 1.0):
        variant = Variant("v", use_cmg=False, residual=False)
        env = G1Env(cfg, None, variant, 1, nthread=1, sim=sim_model)
        env.reset_all()
        env.assist_scale = scale
        state = env.physics.read()
        qpos, qvel = state.qpos.double().numpy(), state.qvel.double().numpy()
        qvel[0, 4] = 3.0
        env.physics.set_state(np.array([0]), qpos, qvel)
        env._state = env.physics.read()
        fell[scale] = False
        for _ in range(150):  # 3 s
            env.step(torch.zeros((1, 29)))
            fell[scale] |= bool(env.last_record.terminated[0])
        env.close()
    assert fell == {0.0: True, 1.0: False}
