"""The prior conditioned on the measured speed: the blend, its fixed point, and the environment."""

from __future__ import annotations

import pytest
import torch

from runlab.config import ConfigError
from runlab.sim.config import load_sim_config
from runlab.sim.env import G1Env
from runlab.sim.prior_command import PriorSpeedFeedback
from runlab.sim.variants import Variant, variant_from_config

NOMINAL = ["randomization.enabled=false", "sim.episode.gait_start.fraction=0"]


def test_the_blend_is_the_command_at_zero_gain_and_at_its_fixed_point():
    cmd = torch.tensor([[0.5, 0.1, 0.2]])
    lagging = torch.tensor([[0.2, 0.0, 0.1]])
    torch.testing.assert_close(PriorSpeedFeedback(0.0).command(cmd, lagging), cmd)
    torch.testing.assert_close(PriorSpeedFeedback(1.0).command(cmd, lagging), lagging)
    half = PriorSpeedFeedback(0.5).command(cmd, lagging)
    torch.testing.assert_close(half, torch.tensor([[0.35, 0.05, 0.15]]))
    # a robot moving at the command sees the paper's prior, whatever the gain
    torch.testing.assert_close(PriorSpeedFeedback(0.7).command(cmd, cmd.clone()), cmd)


def test_the_prior_never_asks_for_more_than_the_command_nor_for_motion_when_standing():
    fb = PriorSpeedFeedback(0.6)
    cmd = torch.tensor([[0.5, -0.2, 0.0], [0.0, 0.0, 0.0]])
    speed = torch.tensor([[0.9, 0.3, 0.4], [0.2, -0.1, 0.3]])  # ahead, the wrong way, drifting
    out = fb.command(cmd, speed)
    torch.testing.assert_close(out[0], torch.tensor([0.5, 0.0, 0.0]))
    torch.testing.assert_close(out[1], torch.zeros(3))  # a drift cannot feed itself
    backwards = fb.command(torch.tensor([[-0.4, 0.0, 0.0]]), torch.tensor([[0.0, 0.0, 0.0]]))
    torch.testing.assert_close(backwards, torch.tensor([[-0.16, 0.0, 0.0]]))


def test_the_low_pass_approaches_a_constant_speed_at_its_time_constant():
    fb = PriorSpeedFeedback(0.5, filter_s=0.1)
    v, target, dt = torch.zeros((1, 3)), torch.ones((1, 3)), 0.02
    for _ in range(5):  # 0.1 s: one time constant
        v = fb.filtered(v, target, dt)
    assert 0.55 < float(v[0, 0]) < 0.7  # 1 - e^-1 = 0.63 for the continuous filter
    assert torch.equal(PriorSpeedFeedback(0.5, filter_s=0.0).filtered(v, target, dt), target)


@pytest.mark.parametrize(
    "row, message",
    [
        ({"prior_speed_feedback": 1.5}, "in \\[0, 1\\]"),
        ({"prior_speed_feedback": 0.5, "prior_speed_filter_s": -1.0}, "filter_s must be >= 0"),
        ({"prior_speed_feedback": 0.5, "use_cmg": False, "residual": False}, "needs the CMG"),
    ],
)
def test_bad_settings_name_the_variant(row, message):
    with pytest.raises(ConfigError, match=message) as err:
        variant_from_config("v", {"v": row})
    assert "variant v" in str(err.value)


def test_the_environment_conditions_the_prior_on_the_measured_speed(tiny_generator, sim_model):
    # K = 1 with no filter: the generator gets the speed the robot had after the step, each axis
    # between 0 and the command; K = 0: the command itself.
    cfg = load_sim_config(NOMINAL)
    for gain in (1.0, 0.0):
        variant = Variant("v", prior_speed_feedback=gain, prior_speed_filter_s=0.0)
        env = G1Env(cfg, tiny_generator, variant, 2, nthread=1, sim=sim_model)
        cmd = torch.tensor([[1.0, 0.0, 0.0], [-0.5, 0.3, 0.5]])
        env.set_command_schedule(lambda s, cmd=cmd: cmd)
        env.reset_all()
        moved = 0.0
        for _ in range(10):
            env.step(torch.zeros((2, 29)))
            v = env.last_record.velocity
            expect = torch.clamp(
                v, torch.minimum(cmd, torch.zeros(3)), torch.maximum(cmd, torch.zeros(3))
            )
            torch.testing.assert_close(env.prior_command, expect if gain else cmd)
            moved = max(moved, float((env.prior_command - cmd).abs().max()))
        assert (moved > 0.1) == bool(gain)
        env.close()


def test_the_filtered_speed_survives_a_state_round_trip(tiny_generator, sim_model):
    cfg = load_sim_config(NOMINAL)
    env = G1Env(cfg, tiny_generator, Variant("v", prior_speed_feedback=0.5), 2, nthread=1,
                sim=sim_model)  # fmt: skip
    for _ in range(4):
        env.step(torch.zeros((2, 29)))
    saved = env.state_dict()
    assert saved["prior_speed"].abs().sum() > 0
    env.step(torch.zeros((2, 29)))
    after = env.ref.clone()
    env.load_state_dict(saved)
    env.step(torch.zeros((2, 29)))
    torch.testing.assert_close(env.ref, after)
    env.close()
