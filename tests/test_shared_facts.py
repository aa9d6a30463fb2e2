"""Facts several stages share have one owner each: the joint order (29 joints, 58 motion
dimensions), the rate (the store's frame rate) and the command box (the policy's). The simulator
refuses, in one line, a generator that runs at another rate or was trained on a smaller box."""

from __future__ import annotations

import dataclasses

import pytest

from runlab.config import ConfigError


def test_the_joint_order_sizes_every_array():
    from runlab.datasets.schema import FRAME_VECTORS
    from runlab.joints import JOINT_ORDER, MOTION_DIM, NUM_JOINTS
    from runlab.models.data import MOTION_DIM as MODEL_MOTION_DIM
    from runlab.robot import load_g1

    assert load_g1().joint_names == JOINT_ORDER
    assert len(JOINT_ORDER) == NUM_JOINTS and MOTION_DIM == MODEL_MOTION_DIM == 2 * NUM_JOINTS
    assert FRAME_VECTORS["joint_pos"] == FRAME_VECTORS["joint_vel"] == NUM_JOINTS


def test_the_cmg_takes_its_rate_and_box_from_their_owners():
    from runlab.control import command_box, frame_rate
    from runlab.models.config import load_cmg_config
    from runlab.sim.config import load_sim_config

    assert frame_rate() == pytest.approx(1.0 / load_sim_config().control_dt)
    for name in ("cmg.toml", "cmg_large.toml"):
        cfg = load_cmg_config(name)
        assert cfg.fps == frame_rate()
        box = (cfg.normalization.command_box_min, cfg.normalization.command_box_max)
        assert box == command_box()


def test_a_store_at_several_rates_is_refused():
    from runlab.models.data import DataError
    from runlab.models.store_adapter import _store_rate

    assert _store_rate([50.0, 50.0], "store", 3) == 50.0
    with pytest.raises(DataError, match=r"several frame rates \[30.0, 50.0\]"):
        _store_rate([50.0, 30.0], "store", 3)


def _with_meta(generator, **meta):
    return dataclasses.replace(generator, meta={**generator.meta, **meta})


def test_the_simulator_refuses_a_generator_at_another_rate(tiny_generator, sim_model):
    from runlab.sim.config import load_sim_config
    from runlab.sim.env import G1Env, check_generator_fits
    from runlab.sim.variants import Variant

    cfg = load_sim_config()
    check_generator_fits(cfg, _with_meta(tiny_generator, fps=50.0, store_fps=50.0))  # fits
    with pytest.raises(ConfigError) as exc:
        G1Env(cfg, _with_meta(tiny_generator, fps=30.0), Variant("run"), 1, sim=sim_model)
    message = str(exc.value)
    assert "\n" not in message and "50 Hz" in message and "CMG run's fps, 30 Hz" in message
    faster = cfg.with_overrides(["sim.physics.decimation=2"])  # 100 Hz control
    with pytest.raises(ConfigError, match=r"100 Hz .* differs from the CMG run's fps, 50 Hz"):
        check_generator_fits(faster, _with_meta(tiny_generator, fps=50.0))
    with pytest.raises(ConfigError, match=r"100 Hz .* the clip store's frame rate, 50 Hz"):
        check_generator_fits(faster, None)  # no generator: still the store's rate


def test_the_simulator_refuses_a_box_wider_than_the_generators(tiny_generator):
    from runlab.sim.config import load_sim_config
    from runlab.sim.env import check_generator_fits

    cfg = load_sim_config()
    check_generator_fits(cfg, tiny_generator)  # trained on the policy's box
    wider = cfg.with_overrides(["sim.commands.vx=[0.0, 3.0]"])
    with pytest.raises(ConfigError) as exc:
        check_generator_fits(wider, tiny_generator)
    message = str(exc.value)
    assert "\n" not in message
    assert "vx [0, 3]" in message and "trained on, vx [0, 2.5]" in message
