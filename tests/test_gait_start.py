"""Reference state initialisation: training resets that start on a frame of the prior's gait."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from runlab.sim.config import load_sim_config
from runlab.sim.env import G1Env, lowest_foot_point
from runlab.sim.gait_start import GaitStartConfig, command_grid
from runlab.sim.variants import Variant


def _env(gen, sim, fraction: float, n: int = 6) -> G1Env:
    cfg = load_sim_config(
        [
            "randomization.enabled=false",
            "sim.commands.curriculum.enabled=false",
            "sim.commands.standing_fraction=0.0",
            f"sim.episode.gait_start.fraction={fraction}",
            "sim.episode.gait_start.warmup_s=0.2",
            "sim.episode.gait_start.keep_s=0.1",
            "sim.episode.gait_start.grid=[1.25, 0.3, 0.5]",
        ]
    )
    return G1Env(cfg, gen, Variant("run"), n, seed=3, nthread=1, sim=sim)


def test_grid_spans_the_box_with_its_ends():
    lo, hi = torch.tensor([0.0, -0.3, -0.5]), torch.tensor([2.5, 0.3, 0.5])
    grid = command_grid(lo, hi, (0.25, 0.15, 0.25))
    assert grid.shape == (11 * 5 * 5, 3)
    torch.testing.assert_close(grid.min(0).values, lo)
    torch.testing.assert_close(grid.max(0).values, hi)


def test_bad_settings_are_refused_with_the_key_named():
    with pytest.raises(KeyError, match="warm"):
        GaitStartConfig.from_dict({"warm": 1.0})
    with pytest.raises(ValueError, match="fraction"):
        GaitStartConfig.from_dict({"fraction": 1.5})
    with pytest.raises(ValueError, match="numbers"):
        GaitStartConfig.from_dict({"fraction": "half"})
    with pytest.raises(ValueError, match="grid"):
        GaitStartConfig.from_dict({"grid": [0.25, 0.0, 0.25]})
    with pytest.raises(ValueError, match="grid"):
        GaitStartConfig.from_dict({"grid": 0.25})
    with pytest.raises(ValueError, match="grid"):
        GaitStartConfig.from_dict({"grid": [0.25, 0.15]})
    assert GaitStartConfig.from_dict(None).fraction == 0.0


def test_training_resets_start_on_the_priors_gait_with_the_commanded_velocity(
    tiny_generator, sim_model
):
    env = _env(tiny_generator, sim_model, fraction=1.0)
    bank = env.gait_bank
    assert bank is not None and bank.motion.shape[1] == 5  # keep_s = 0.1 s at 50 Hz
    qpos, qvel = env._state.qpos.numpy(), env._state.qvel.numpy()
    cmd = env.commands.command
    near = torch.cdist(cmd / bank.scale, bank.commands / bank.scale).argmin(1)
    q = torch.as_tensor(qpos[:, 7:], dtype=torch.float32)
    for i in range(env.num_envs):
        # the joints are one of the kept frames of the nearest grid command
        dist = (bank.motion[near[i], :, :29] - q[i]).abs().amax(-1)
        assert float(dist.min()) < 1e-5
    np.testing.assert_allclose(qvel[:, :2], cmd[:, :2].numpy(), atol=1e-6)
    np.testing.assert_allclose(qvel[:, 5], cmd[:, 2].numpy(), atol=1e-6)
    margin = float(env.cfg["sim"]["episode"]["spawn_height_margin"])
    for i in range(env.num_envs):
        low = lowest_foot_point(env.physics.model(i), env.physics.data(i), env.sim.foot_geoms)
        assert low == pytest.approx(margin, abs=1e-6)  # feet on the floor whatever the phase
    env.close()


def test_evaluation_schedules_and_fraction_zero_start_from_standing(tiny_generator, sim_model):
    env = _env(tiny_generator, sim_model, fraction=1.0)
    env.set_command_schedule(lambda steps: torch.tensor([[1.5, 0.0, 0.0]]).expand(6, 3))
    env.reset_all()
    np.testing.assert_allclose(env._state.qpos.numpy(), np.repeat(env.start_qpos[None], 6, 0))
    assert float(env._state.qvel.abs().max()) == 0.0
    env.close()
    off = _env(tiny_generator, sim_model, fraction=0.0)
    assert off.gait_bank is None
    np.testing.assert_allclose(off._state.qpos.numpy(), np.repeat(off.start_qpos[None], 6, 0))
    off.close()
