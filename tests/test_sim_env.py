"""The batched G1 environment: model, observation layout and asymmetry, residual action
scaling and clipping, latency, determinism."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from runlab.config import ConfigError
from runlab.sim.config import load_sim_config
from runlab.sim.env import G1Env
from runlab.sim.model import build_sim_model
from runlab.sim.observations import ACTOR_GROUPS, CRITIC_EXTRA_GROUPS, JOINT_VEL_SCALE, layout
from runlab.sim.physics_cpu import CpuPhysics
from runlab.sim.randomization import nominal_params, sample_params
from runlab.sim.variants import Variant

CFG = load_sim_config(["randomization.enabled=false"])


def make_env(gen, sim, variant=None, n=3, seed=0, cfg=CFG):
    return G1Env(cfg, gen, variant or Variant("run"), n, seed=seed, nthread=1, sim=sim)


def test_model_has_the_gains_table_and_the_paper_rates(sim_model):
    m = sim_model.model
    assert m.opt.timestep == pytest.approx(0.005) and CFG.decimation == 4
    assert CFG.control_dt == pytest.approx(0.02)
    knee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_knee_joint")
    # kp = armature·(2π·30)², kd = 2·1·armature·2π·30 (assets/sim/g1.toml: 30 Hz, ζ = 1)
    assert m.actuator_gainprm[knee, 0] == pytest.approx(0.0251 * (2 * math.pi * 30) ** 2, rel=1e-3)
    assert -m.actuator_biasprm[knee, 2] == pytest.approx(2 * 0.0251 * 2 * math.pi * 30, rel=1e-3)
    assert m.actuator_forcerange[knee].tolist() == [-139.0, 139.0]
    wrist = list(sim_model.g1.joint_names).index("left_wrist_pitch_joint")
    # 0.25·effort/kp at action_scale_hz = 30: 0.075 rad at 10 Hz, nine times less at 30 Hz
    assert sim_model.actuation.action_scale[wrist] == pytest.approx(0.075 / 9, abs=2e-4)
    assert m.nmesh == 0  # the simulator carries no visual meshes


def test_observation_layout_and_asymmetry(tiny_generator, sim_model):
    env = make_env(tiny_generator, sim_model)
    obs = env.get_observations()
    a_len = sum(s for _, s in ACTOR_GROUPS)
    assert obs["actor"].shape == (3, a_len) == (3, 96)
    assert obs["critic"].shape == (3, a_len + sum(s for _, s in CRITIC_EXTRA_GROUPS))
    obs, *_ = env.step(torch.full((3, 29), 0.1))
    actor, critic = obs["actor"], obs["critic"]
    torch.testing.assert_close(critic[:, :a_len], actor)
    lay = layout(ACTOR_GROUPS)
    torch.testing.assert_close(actor[:, lay["last_action"]], torch.full((3, 29), 0.1))
    torch.testing.assert_close(actor[:, lay["command"]], env.commands.command)
    q = env._state.qpos[:, 7:]
    torch.testing.assert_close(actor[:, lay["joint_pos"]], q - env.q_default)
    extra = layout(CRITIC_EXTRA_GROUPS)
    tail = critic[:, a_len:]
    torch.testing.assert_close(tail[:, extra["q_ref"]], env.ref[:, :29] - env.q_default)
    torch.testing.assert_close(tail[:, extra["qd_ref"]], env.ref[:, 29:] * JOINT_VEL_SCALE)
    env.close()

    sym = make_env(tiny_generator, sim_model, Variant("sym", asymmetric=False))
    o = sym.get_observations()
    torch.testing.assert_close(o["critic"], o["actor"])
    sym.close()
    prior_free = make_env(tiny_generator, sim_model, Variant("p", use_cmg=False, residual=False))
    assert prior_free.get_observations()["critic"].shape == (3, a_len + 3)  # + base velocity only
    assert {"qpos", "qvel"}.isdisjoint(prior_free.reward_spec_active())
    # w/o CMG starts in the default pose, never mid-stride; its CMG only supplies E_qpos's q_ref
    q0 = prior_free.physics.read().qpos[:, 7:]
    torch.testing.assert_close(q0, prior_free.q_default.expand_as(q0), atol=1e-3, rtol=0)
    assert prior_free.gait_bank is None
    prior_free.close()
    seeing = make_env(tiny_generator, sim_model, Variant("r", actor_reference=True))
    o = seeing.get_observations()
    assert o["actor"].shape == (3, a_len + 58)
    torch.testing.assert_close(
        o["actor"][:, a_len : a_len + 29], seeing.ref[:, :29] - seeing.q_default
    )
    seeing.close()
    with pytest.raises(ConfigError, match="actor_reference needs the CMG"):
        Variant("bad", use_cmg=False, residual=False, actor_reference=True)


def test_residual_is_scaled_per_joint_and_clipped_to_limits(tiny_generator, sim_model):
    env = make_env(tiny_generator, sim_model, n=2)
    ref = env.ref[:, :29].clone()
    a = torch.zeros((2, 29))
    a[0, 3] = 0.5  # left knee: 0.5 · its action scale
    a[1] = 1e6  # clipped to ±10 then to the joint limits
    env.step(a)
    target = env.last_record.joint_target
    expect = ref[0].clone()
    expect[3] += 0.5 * env.action_scale[3]
    torch.testing.assert_close(target[0], torch.clamp(expect, env.lower, env.upper))
    clipped = torch.clamp(ref[1] + 10.0 * env.action_scale, env.lower, env.upper)
    torch.testing.assert_close(target[1], clipped)
    assert (target[1] >= torch.minimum(ref[1], env.upper)).all()  # every joint pushed up ...
    assert (target[1] <= env.upper).all()  # ... and never past its limit
    env.close()

    direct = make_env(tiny_generator, sim_model, Variant("d", residual=False), n=1)
    direct.step(torch.zeros((1, 29)))
    torch.testing.assert_close(direct.last_record.joint_target[0], direct.q_default)
    direct.close()


def _standing_physics(sim_model, env_qpos, n):
    phys = CpuPhysics(sim_model, n, 4, nthread=1)
    phys.set_params(np.arange(n), nominal_params(n))
    phys.set_state(np.arange(n), np.repeat(env_qpos[None], n, 0), np.zeros((n, sim_model.model.nv)))
    return phys


@pytest.mark.parametrize("delay", [1, 2, 4])
def test_latency_delays_the_new_target_by_the_sampled_physics_steps(
    tiny_generator, sim_model, delay
):
    env = make_env(tiny_generator, sim_model, n=1)
    q0 = env.start_qpos
    env.close()
    old = q0[7:][None].copy()
    new = old + 0.3
    phys = _standing_physics(sim_model, q0, 1)
    p = nominal_params(1)
    phys.set_params(
        np.arange(1), p.__class__(**{**p.__dict__, "delay_substeps": torch.tensor([delay])})
    )
    phys.step(new, old)
    got = phys.read().qpos.numpy()[0]
    # by hand: `delay` physics steps on the old target, the rest on the new one
    m = phys.model(0)
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    for k in range(4):
        d.ctrl[:29] = old[0] if k < delay else new[0]
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(got, d.qpos, atol=1e-6)
    undelayed = _standing_physics(sim_model, q0, 1)
    undelayed.step(new, old)
    assert np.abs(undelayed.read().qpos.numpy()[0] - got).max() > 1e-4


def test_sampled_latency_covers_zero_to_four_physics_steps():
    cfg = load_sim_config().randomization
    p = sample_params(cfg, 2000, 33.34, 0.005, torch.Generator().manual_seed(0))
    assert set(p.delay_substeps.tolist()) == {0, 1, 2, 3, 4}
    assert p.friction.min() >= 0.4 and p.friction.max() <= 0.8
    mass = p.mass_scale * 33.34
    assert mass.min() >= 25.0 and mass.max() <= 35.0


def test_randomised_parameters_reach_the_per_env_models(tiny_generator, sim_model):
    env = make_env(tiny_generator, sim_model, n=4, cfg=load_sim_config())
    models = [env.physics.model(i) for i in range(env.num_envs)]
    kp = [m.actuator_gainprm[0, 0] for m in models]
    mass = [m.body_mass.sum() for m in models]
    assert len(set(np.round(kp, 6))) == 4 and all(25.0 <= x <= 35.0 for x in mass)
    torch.testing.assert_close(
        torch.tensor(kp, dtype=torch.float32),
        env.params["kp_scale"] * float(sim_model.model.actuator_gainprm[0, 0]),
    )
    env.close()


def test_same_seed_same_rollout(tiny_generator, sim_model):
    runs = []
    for _ in range(2):
        env = make_env(tiny_generator, sim_model, n=2, seed=7, cfg=load_sim_config())
        g = torch.Generator().manual_seed(1)
        for _ in range(10):
            env.step(0.3 * torch.randn((2, 29), generator=g))
        runs.append(env.last_record.qpos.clone())
        env.close()
    torch.testing.assert_close(runs[0], runs[1], rtol=0, atol=0)


def test_falls_terminate_and_reset_only_those_envs(tiny_generator):
    # At 10 Hz gains no pose stands (tests/test_feasibility.py): a fall within seconds
    soft = CFG.with_overrides(["sim.actuation.natural_frequency_hz=10"])
    env = make_env(tiny_generator, build_sim_model(soft), n=2, cfg=soft)
    fell = False
    for _ in range(200):
        _, _, dones, extras = env.step(torch.zeros((2, 29)))
        if dones.any():
            fell = True
            assert not extras["time_outs"][dones].any()
            break
    assert fell and env.finished and env.finished[0]["fell"]
    assert (env.episode_length_buf[dones] == 0).all()
    env.close()


def test_a_fixed_schedule_survives_resets(tiny_generator, sim_model):
    # A schedule may hand back one constant table; the random draws of a reset must not
    # overwrite it (a second environment built on the same table would get those commands).
    table = torch.tensor([[0.5, 0.0, 0.0], [1.0, 0.1, 0.2]])
    kept = table.clone()
    env = make_env(tiny_generator, sim_model, n=2)
    env.set_command_schedule(lambda steps: table)
    for _ in range(2):
        env.reset_all()
        env.step(torch.zeros((2, 29)))
    torch.testing.assert_close(table, kept, rtol=0, atol=0)
    torch.testing.assert_close(env.commands.command, kept)
    env.close()


def test_warp_backend_drives_the_same_environment(tiny_generator, sim_model):
    pytest.importorskip("mujoco_warp")
    torch.set_num_threads(1)
    runs = {}
    for backend in ("cpu", "warp"):
        env = G1Env(CFG, tiny_generator, Variant("run"), 2, seed=3, backend=backend, sim=sim_model)
        g = torch.Generator().manual_seed(0)
        for _ in range(8):
            obs, reward, *_ = env.step(0.2 * torch.randn((2, 29), generator=g))
        runs[backend] = (obs["critic"].clone(), reward.clone())
        env.close()
    torch.testing.assert_close(runs["warp"][0], runs["cpu"][0], atol=5e-3, rtol=1e-3)
    torch.testing.assert_close(runs["warp"][1], runs["cpu"][1], atol=1e-3, rtol=1e-3)


@pytest.mark.parametrize("backend", ["cpu", "warp"])
def test_environment_state_round_trip_continues_identically(tiny_generator, sim_model, backend):
    if backend == "warp":
        pytest.importorskip("mujoco_warp")
    env = G1Env(load_sim_config(), tiny_generator, Variant("run"), 2, seed=5, backend=backend,
                nthread=1, sim=sim_model)  # fmt: skip
    g = torch.Generator().manual_seed(2)
    actions = [0.3 * torch.randn((2, 29), generator=g) for _ in range(6)]
    for a in actions[:3]:
        env.step(a)
    saved = env.state_dict()
    first = [env.step(a)[0]["critic"].clone() for a in actions[3:]]
    env.load_state_dict(saved)
    again = [env.step(a)[0]["critic"].clone() for a in actions[3:]]
    env.close()
    for x, y in zip(first, again, strict=True):
        torch.testing.assert_close(y, x, rtol=0, atol=0)


def test_robot_touches_the_floor_and_self_collision_follows_the_switch(sim_model):
    from runlab.sim.model import build_sim_model

    m = sim_model.model
    floor = sim_model.floor_geom
    robot = [
        g for g in range(m.ngeom) if g != floor and (m.geom_contype[g] or m.geom_conaffinity[g])
    ]

    def collide(a, b):
        return bool(
            m.geom_contype[a] & m.geom_conaffinity[b] or m.geom_contype[b] & m.geom_conaffinity[a]
        )

    assert robot and all(collide(g, floor) for g in robot)
    assert not any(collide(a, b) for a in robot for b in robot)
    with_self = build_sim_model(load_sim_config(["sim.physics.self_collision=true"])).model
    assert with_self.geom_contype[robot].any()
