"""The MuJoCo Warp backend against the C backend it stands in for (tiny scale, Warp on the CPU).

Both start a few worlds in the standing pose with the soles 0.1 mm into the floor: a contact at
exactly zero distance is a knife edge where float32 and float64 may disagree on whether it is
active, while a small penetration gives both the same contact set. Measured over 25 control
steps (Warp 1.20.1 CPU, mujoco-warp 4.0.0, three differently randomised worlds): base position
4.7e-7 m, joint angles 6.7e-6 rad, qvel 1.4e-4, joint torque 3.8e-4 N·m, foot force 4.5e-3 N.
The tolerances leave ~100x for other CPUs and Warp builds while still failing on any modelling
slip (one wrong parameter moves joints by 1e-2 rad or more within these steps).

The first test in a fresh kernel cache compiles Warp's kernels (~45 s on one core, ~6 MB in
``~/.cache/warp``); later runs load them from there and the file takes ~8 s.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco_warp")

import mujoco

from runlab.robot import load_g1
from runlab.sim.config import load_sim_config
from runlab.sim.model import build_sim_model
from runlab.sim.physics_cpu import CpuPhysics
from runlab.sim.physics_warp import WarpPhysics
from runlab.sim.state import PhysicsParams

DECIMATION = 4
PENETRATION = 1e-4  # m
WIGGLE = (
    "left_shoulder_pitch_joint",
    "right_elbow_joint",
    "waist_yaw_joint",
    "left_hip_pitch_joint",
)


@pytest.fixture(scope="module")
def sim():
    sim = build_sim_model(load_sim_config())
    assert sim.model.opt.timestep == pytest.approx(0.005)
    return sim


@pytest.fixture(scope="module")
def stand(sim) -> np.ndarray:
    """The default pose lowered until the lowest sole geom is ``PENETRATION`` into the floor."""
    m = sim.model
    qpos = load_g1().default_qpos("default")
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    fromto = np.zeros(6)
    gap = min(
        mujoco.mj_geomDistance(m, d, sim.floor_geom, int(g), 1.0, fromto) for g in sim.foot_geoms
    )
    qpos[2] -= gap + PENETRATION
    return qpos


def _params(**columns) -> PhysicsParams:
    n = len(next(iter(columns.values())))
    nominal = dict(
        friction=1.0,
        mass_scale=1.0,
        kp_scale=1.0,
        kd_scale=1.0,
        motor_friction_scale=1.0,
        delay_substeps=0,
    )
    return PhysicsParams(**{k: torch.tensor(columns.get(k, [v] * n)) for k, v in nominal.items()})


def _start(backend, sim, stand: np.ndarray, params: PhysicsParams) -> None:
    n = backend.num_envs
    ids = np.arange(n)
    backend.set_params(ids, params)
    backend.set_state(ids, np.tile(stand, (n, 1)), np.zeros((n, sim.model.nv)))


def _wiggle(sim, stand: np.ndarray, n: int, step: int) -> np.ndarray:
    """Hold the standing angles plus a 1.5 Hz, 0.2 rad sinusoid on a few joints."""
    names = load_g1().joint_names
    targets = np.tile(stand[sim.qpos_adr], (n, 1))
    targets[:, [names.index(j) for j in WIGGLE]] += 0.2 * np.sin(2 * np.pi * 1.5 * step * 0.02)
    return targets


def test_warp_matches_cpu(sim, stand):
    # Each world randomised differently, delays included, so the batched parameters and the
    # per-world ctrl schedule are checked against the C backend too.
    params = _params(
        friction=[1.0, 0.7, 1.2],
        mass_scale=[1.0, 1.1, 0.9],
        kp_scale=[1.0, 0.8, 1.2],
        kd_scale=[1.0, 1.2, 0.9],
        motor_friction_scale=[1.0, 2.0, 0.5],
        delay_substeps=[0, 2, 4],
    )
    n = 3
    cpu, warp = CpuPhysics(sim, n, DECIMATION, nthread=1), WarpPhysics(sim, n, DECIMATION)
    try:
        for backend in (cpu, warp):
            _start(backend, sim, stand, params)
        previous = _wiggle(sim, stand, n, 0)
        worst = dict.fromkeys(("base", "quat", "joint", "qvel", "torque", "foot_vel", "force"), 0.0)
        for step in range(1, 26):
            targets = _wiggle(sim, stand, n, step)
            cpu.step(targets, previous)
            warp.step(targets, previous)
            previous = targets
            a, b = cpu.read(), warp.read()
            err = {
                "base": a.qpos[:, :3] - b.qpos[:, :3],
                "quat": a.qpos[:, 3:7] - b.qpos[:, 3:7],
                "joint": a.qpos[:, 7:] - b.qpos[:, 7:],
                "qvel": a.qvel - b.qvel,
                "torque": a.joint_torque - b.joint_torque,
                "foot_vel": a.foot_vel - b.foot_vel,
                "force": a.foot_force - b.foot_force,
            }
            for key, e in err.items():
                worst[key] = max(worst[key], e.abs().max().item())
            assert torch.equal(a.foot_contact, b.foot_contact), step
        print("max |cpu - warp| over 25 control steps:", {k: f"{v:.1e}" for k, v in worst.items()})
        assert worst["base"] < 1e-4  # m
        assert worst["quat"] < 1e-4
        assert worst["joint"] < 1e-3  # rad
        assert worst["qvel"] < 1e-2  # m/s, rad/s
        assert worst["torque"] < 5e-2  # N·m
        assert worst["foot_vel"] < 1e-2  # m/s
        assert worst["force"] < 0.5  # N; one contact's force, split between redundant contacts
        assert b.foot_contact.all()
    finally:
        cpu.close()
        warp.close()


def test_per_world_gains_take_effect(sim, stand):
    warp = WarpPhysics(sim, 2, DECIMATION)
    try:
        _start(warp, sim, stand, _params(kp_scale=[0.8, 1.2]))
        previous = _wiggle(sim, stand, 2, 0)
        for step in range(1, 11):
            targets = _wiggle(sim, stand, 2, step)
            warp.step(targets, previous)
            previous = targets
        state = warp.read()
        assert (state.qpos[0, 7:] - state.qpos[1, 7:]).abs().max() > 1e-2
        assert (state.joint_torque[0] - state.joint_torque[1]).abs().max() > 1.0
    finally:
        warp.close()


def test_latency_holds_previous_target(sim, stand):
    # World 0 waits the whole control step (4 substeps) for its new target, world 1 never gets
    # one, world 2 gets it at once: after one control step world 0 must be world 1, not world 2.
    warp = WarpPhysics(sim, 3, DECIMATION)
    try:
        _start(warp, sim, stand, _params(delay_substeps=[4, 0, 0]))
        previous = np.tile(stand[sim.qpos_adr], (3, 1))
        targets = previous.copy()
        targets[[0, 2]] += 0.1
        warp.step(targets, previous)
        state = warp.read()
        assert torch.allclose(state.qpos[0], state.qpos[1], atol=1e-6)
        assert torch.allclose(state.qvel[0], state.qvel[1], atol=1e-5)
        assert (state.qpos[0, 7:] - state.qpos[2, 7:]).abs().max() > 1e-3
    finally:
        warp.close()


def test_partial_reset_leaves_other_worlds(sim, stand):
    warp = WarpPhysics(sim, 2, DECIMATION)
    try:
        _start(warp, sim, stand, _params(kp_scale=[1.0, 1.0]))
        targets = _wiggle(sim, stand, 2, 3)
        for _ in range(3):
            warp.step(targets, targets)
        before = warp.read()
        raised = stand.copy()
        raised[2] += 0.2
        warp.set_state(np.array([1]), raised[None], np.zeros((1, sim.model.nv)))
        after = warp.read()
        for field in ("qpos", "qvel", "joint_torque", "foot_force", "foot_vel", "foot_contact"):
            assert torch.equal(getattr(before, field)[0], getattr(after, field)[0]), field
        assert torch.allclose(after.qpos[1], torch.as_tensor(raised, dtype=torch.float32))
        assert not after.foot_contact[1].any()  # in the air, and its sensors were recomputed
    finally:
        warp.close()


def test_graph_replay_matches_eager_launches(sim, stand, monkeypatch):
    # The graph is captured on the first step; later parameter and state writes must reach it.
    graph, eager = WarpPhysics(sim, 2, DECIMATION), WarpPhysics(sim, 2, DECIMATION)
    monkeypatch.setattr(eager, "capture", False)
    try:
        for backend in (graph, eager):
            _start(backend, sim, stand, _params(kp_scale=[1.0, 1.0]))
            targets = _wiggle(sim, stand, 2, 3)
            backend.step(targets, targets)
            backend.set_params(np.array([1]), _params(kp_scale=[0.7], delay_substeps=[2]))
            backend.set_state(np.array([0]), stand[None], np.zeros((1, sim.model.nv)))
            backend.step(_wiggle(sim, stand, 2, 4), targets)
        assert graph._graph is not None and eager._graph is None
        a, b = graph.read(), eager.read()
        assert torch.allclose(a.qpos, b.qpos, atol=1e-6)
        assert torch.allclose(a.qvel, b.qvel, atol=1e-5)
    finally:
        graph.close()
        eager.close()


def test_a_base_wrench_moves_both_backends_alike(sim, stand):
    # The training assist's wrench: the same push on the pelvis in the C and Warp backends.
    n = 2
    wrench = np.array([[60.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, -40.0, 0.0, 15.0, 0.0, 0.0]])
    cpu, warp = CpuPhysics(sim, n, DECIMATION, nthread=1), WarpPhysics(sim, n, DECIMATION)
    try:
        for backend in (cpu, warp):
            _start(backend, sim, stand, _params(friction=[1.0, 1.0]))
            backend.set_wrench(wrench)
        targets = np.tile(stand[sim.qpos_adr], (n, 1))
        for _ in range(10):
            cpu.step(targets, targets)
            warp.step(targets, targets)
        a, b = cpu.read(), warp.read()
        assert float(a.qvel[0, 0]) > 0.05 and float(a.qvel[1, 1]) < -0.05  # pushed along ±x, y
        assert (a.qpos[:, :3] - b.qpos[:, :3]).abs().max() < 1e-3
        assert (a.qvel[:, :6] - b.qvel[:, :6]).abs().max() < 2e-2
    finally:
        cpu.close()
        warp.close()
