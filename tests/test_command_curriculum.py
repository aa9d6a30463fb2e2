"""The command curriculum: the level rule, the shrunk box, and the environment that uses it."""

from __future__ import annotations

import pytest
import torch

from runlab.sim.config import load_sim_config
from runlab.sim.curriculum import CurriculumConfig, next_level, shrink_box
from runlab.sim.env import G1Env
from runlab.sim.variants import Variant

CFG = CurriculumConfig(start_level=0.2, step=0.1, interval_s=1.0, promote_s=6.0, demote_s=2.0)


def test_level_rises_on_rare_falls_drops_on_frequent_ones_and_stays_in_range():
    assert next_level(0.5, seconds=60.0, falls=10, cfg=CFG) == pytest.approx(0.6)  # 6 s per fall
    assert next_level(0.5, seconds=60.0, falls=0, cfg=CFG) == pytest.approx(0.6)
    assert next_level(0.5, seconds=60.0, falls=20, cfg=CFG) == pytest.approx(0.5)  # 3 s: hold
    assert next_level(0.5, seconds=60.0, falls=31, cfg=CFG) == pytest.approx(0.4)  # < 2 s
    assert next_level(0.2, seconds=60.0, falls=60, cfg=CFG) == pytest.approx(0.2)  # floor: start
    assert next_level(1.0, seconds=60.0, falls=0, cfg=CFG) == pytest.approx(1.0)  # ceiling


def test_box_shrinks_towards_standing():
    lo, hi = torch.tensor([0.0, -0.3, -0.5]), torch.tensor([2.5, 0.3, 0.5])
    a, b = shrink_box(lo, hi, 1.0)
    torch.testing.assert_close(a, lo) and torch.testing.assert_close(b, hi)
    a, b = shrink_box(lo, hi, 0.2)
    torch.testing.assert_close(a, torch.tensor([0.0, -0.06, -0.1]))
    torch.testing.assert_close(b, torch.tensor([0.5, 0.06, 0.1]))
    # a box that excludes zero shrinks towards its nearest point to zero
    a, b = shrink_box(torch.tensor([1.0]), torch.tensor([2.0]), 0.5)
    assert (a.item(), b.item()) == (1.0, 1.5)


def test_bad_settings_are_refused_with_the_key_named():
    with pytest.raises(ValueError, match="start_level"):
        CurriculumConfig(start_level=-0.1)
    with pytest.raises(ValueError, match="demote_s <= promote_s"):
        CurriculumConfig(start_level=0.5, promote_s=1.0, demote_s=2.0)
    with pytest.raises(KeyError, match="promote"):
        CurriculumConfig.from_dict({"promote": 3.0})
    with pytest.raises(ValueError, match="step"):
        CurriculumConfig.from_dict({"step": "fast"})
    assert not CurriculumConfig.from_dict({"enabled": False, "start_level": 0.2}).enabled


def _env(tiny_generator, sim_model, curriculum: dict, n: int = 4) -> G1Env:
    cfg = load_sim_config(
        [
            "randomization.enabled=false",
            *(f"sim.commands.curriculum.{k}={v}" for k, v in curriculum.items()),
            "sim.commands.resample_s=[0.02, 0.02]",  # a new command every step
            "sim.commands.standing_fraction=0.0",
        ]
    )
    return G1Env(cfg, tiny_generator, Variant("run"), n, seed=1, nthread=1, sim=sim_model)


def test_environment_draws_from_the_shrunk_box_and_widens_it(tiny_generator, sim_model):
    # promote_s = 0: every interval promotes, whatever the falls
    env = _env(tiny_generator, sim_model, {"start_level": 0.2, "step": 0.4, "interval_s": 0.1,
                                           "promote_s": 0.0, "demote_s": 0.0})  # fmt: skip
    assert env.curriculum.level == pytest.approx(0.2)
    seen = []
    for _ in range(4):  # 5 steps per interval: the level stays at 0.2 meanwhile
        env.step(torch.zeros((4, 29)))
        seen.append(env.commands.command.clone())
    seen = torch.cat(seen)
    assert (seen[:, 0] <= 0.5 + 1e-6).all() and (seen[:, 1].abs() <= 0.06 + 1e-6).all()
    assert (seen[:, 2].abs() <= 0.1 + 1e-6).all()
    env.step(torch.zeros((4, 29)))
    assert env.curriculum.level == pytest.approx(0.6)
    saved = env.state_dict()
    wider = []
    for _ in range(5):
        env.step(torch.zeros((4, 29)))
        wider.append(env.commands.command.clone())
    assert env.curriculum.level == pytest.approx(1.0)
    assert torch.cat(wider)[:, 0].max() > 0.5  # draws past the first box's edge
    env.load_state_dict(saved)  # exact resume restores the level and the interval's count
    assert env.curriculum.level == pytest.approx(0.6) and env.commands.level == pytest.approx(0.6)
    again = []
    for _ in range(5):
        env.step(torch.zeros((4, 29)))
        again.append(env.commands.command.clone())
    torch.testing.assert_close(torch.cat(again), torch.cat(wider), rtol=0, atol=0)
    env.close()


def test_fixed_evaluation_schedules_leave_the_level_alone(tiny_generator, sim_model):
    env = _env(tiny_generator, sim_model, {"start_level": 0.2, "interval_s": 0.02,
                                           "promote_s": 0.0, "demote_s": 0.0})  # fmt: skip
    env.set_command_schedule(lambda steps: torch.tensor([[2.0, 0.0, 0.0]]).expand(4, 3))
    env.reset_all()
    for _ in range(3):
        env.step(torch.zeros((4, 29)))
    assert env.curriculum.level == pytest.approx(0.2)
    assert (env.commands.command[:, 0] == 2.0).all()  # schedules are not shrunk
    env.close()
