"""The C MuJoCo backend (``mujoco.batch``) against a plain ``mj_step`` loop, and the sole contact
model: the same physics as one MjData per environment, bit for bit, and the point feet keeping
the sole height, the support polygon and the randomised friction."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from scipy.spatial import ConvexHull

from runlab.config import ConfigError
from runlab.robot import load_g1
from runlab.sim.config import load_sim_config
from runlab.sim.model import build_sim_model, lowest_foot_point
from runlab.sim.physics_cpu import CpuPhysics
from runlab.sim.randomization import sample_params


def _standing_qpos(model: mujoco.MjModel) -> np.ndarray:
    q = np.zeros(model.nq)
    q[2], q[3] = 0.79, 1.0
    q[7:] = load_g1().default_qpos("default")[7:]
    return q


class LoopPhysics:
    """The reference: one MjModel + MjData per environment, ``mj_step`` in a Python loop."""

    def __init__(self, sim, n, params):
        self.models = [sim.model.__copy__() for _ in range(n)]
        base = sim.model
        geoms = np.append(sim.foot_geoms, sim.floor_geom)
        for k, m in enumerate(self.models):
            s = float(params.mass_scale[k])
            m.body_mass[:] = base.body_mass * s
            m.body_inertia[:] = base.body_inertia * s
            kp = base.actuator_gainprm[:, 0] * float(params.kp_scale[k])
            m.actuator_gainprm[:, 0] = kp
            m.actuator_biasprm[:, 1] = -kp
            m.actuator_biasprm[:, 2] = base.actuator_biasprm[:, 2] * float(params.kd_scale[k])
            motor = float(params.motor_friction_scale[k])
            m.dof_frictionloss[:] = base.dof_frictionloss * motor
            dampers = sim.friction_actuators  # same slip speed, friction scaled
            m.actuator_biasprm[dampers, 2] = base.actuator_biasprm[dampers, 2] * motor
            m.actuator_forcerange[dampers] = base.actuator_forcerange[dampers] * motor
            m.geom_friction[geoms, 0] = float(params.friction[k])
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.delay = params.delay_substeps.numpy()
        self.adr = sim.qpos_adr

    def set_state(self, ids, qpos, qvel):
        for k, i in enumerate(ids):
            m, d = self.models[i], self.datas[i]
            mujoco.mj_resetData(m, d)
            d.qpos[:], d.qvel[:] = qpos[k], qvel[k]
            d.ctrl[:29] = qpos[k][self.adr]
            mujoco.mj_forward(m, d)

    def step(self, targets, previous):
        for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
            for k in range(4):
                d.ctrl[:29] = previous[i] if k < self.delay[i] else targets[i]
                mujoco.mj_step(m, d)


@pytest.mark.parametrize("threads", [1, 2])
def test_batch_backend_is_bit_identical_to_a_loop_of_mj_step(sim_model, threads):
    n = 6
    params = sample_params(
        load_sim_config().randomization,
        n,
        sim_model.nominal_mass,
        0.005,
        torch.Generator().manual_seed(3),
        1.0,
    )
    q0 = _standing_qpos(sim_model.model)
    qpos, qvel = np.repeat(q0[None], n, 0), np.zeros((n, sim_model.model.nv))
    batch, loop = CpuPhysics(sim_model, n, 4, nthread=threads), LoopPhysics(sim_model, n, params)
    batch.set_params(np.arange(n), params)
    for phys in (batch, loop):
        phys.set_state(np.arange(n), qpos, qvel)
    rng = np.random.default_rng(0)
    previous = np.repeat(q0[None, 7:], n, 0)
    for t in range(40):
        targets = q0[7:] + rng.normal(0, 0.3, (n, 29))
        batch.step(targets, previous)
        loop.step(targets, previous)
        previous = targets
        if t == 20:  # resetting some environments mid-run leaves the others untouched
            ids = np.array([1, 4])
            batch.set_state(ids, qpos[ids], qvel[ids])
            loop.set_state(ids, qpos[ids], qvel[ids])
    got = batch.read()
    want = np.stack([d.qpos for d in loop.datas])
    np.testing.assert_array_equal(got.qpos.numpy(), want.astype(np.float32))
    np.testing.assert_array_equal(
        got.joint_torque.numpy(),
        np.stack([d.actuator_force[:29] for d in loop.datas]).astype(np.float32),
    )
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    for i, (m, d) in enumerate(zip(loop.models, loop.datas, strict=True)):
        row = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, row, spec)
        np.testing.assert_array_equal(batch.get_state()[i], row)  # warm starts included


def test_state_round_trip_and_per_environment_models(sim_model):
    n = 3
    phys = CpuPhysics(sim_model, n, 4, nthread=2)
    params = sample_params(
        load_sim_config().randomization, n, 33.3, 0.005, torch.Generator().manual_seed(1), 1.0
    )
    phys.set_params(np.arange(n), params)
    q0 = _standing_qpos(sim_model.model)
    phys.set_state(np.arange(n), np.repeat(q0[None], n, 0), np.zeros((n, sim_model.model.nv)))
    masses = [phys.model(i).body_mass.sum() for i in range(n)]
    np.testing.assert_allclose(masses, sim_model.model.body_mass.sum() * params.mass_scale.numpy())
    targets = np.repeat(q0[None, 7:], n, 0) + 0.1
    phys.step(targets, targets)
    saved = phys.get_state()
    phys.step(targets, targets)
    first = phys.read().qpos.clone()
    phys.restore_state(saved)
    phys.step(targets, targets)
    torch.testing.assert_close(phys.read().qpos, first, rtol=0, atol=0)


def _sole_geoms(model: mujoco.MjModel, body: str) -> list[int]:
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    return [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == b and (model.geom_contype[g] or model.geom_conaffinity[g])
    ]


def _capsule_ends(model: mujoco.MjModel, g: int) -> np.ndarray:
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    axis = rot.reshape(3, 3)[:, 2] * model.geom_size[g, 1]
    return np.stack([model.geom_pos[g] + axis, model.geom_pos[g] - axis])


def test_point_feet_keep_sole_height_mass_and_most_of_the_support_polygon():
    capsules = build_sim_model(load_sim_config(["sim.contacts.feet=capsules"]))
    points = build_sim_model(load_sim_config(["sim.contacts.feet=points"]))
    assert points.model.body_mass.sum() == pytest.approx(capsules.model.body_mass.sum())
    body = "left_ankle_roll_link"
    cap = np.concatenate(
        [_capsule_ends(capsules.model, g) for g in _sole_geoms(capsules.model, body)]
    )
    pts = np.stack([points.model.geom_pos[g] for g in _sole_geoms(points.model, body)])
    assert len(pts) == 5 and all(
        points.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        for g in _sole_geoms(points.model, body)
    )
    hull = ConvexHull(cap[:, :2])
    inside = hull.equations[:, :2] @ pts[:, :2].T + hull.equations[:, 2:3]
    assert (inside <= 1e-9).all()  # every point on or inside the capsules' support polygon
    assert ConvexHull(pts[:, :2]).volume / hull.volume > 0.85
    assert np.allclose(pts[:, 2], cap[0, 2]) and np.allclose(cap[:, 2], cap[0, 2])  # one sole plane
    heights = []
    for sim in (capsules, points):
        d = mujoco.MjData(sim.model)
        d.qpos[:] = _standing_qpos(sim.model)
        mujoco.mj_forward(sim.model, d)
        heights.append(lowest_foot_point(sim.model, d, sim.foot_geoms))
    assert heights[1] == pytest.approx(heights[0], abs=1e-4)  # the default pose tilts the foot


def test_point_feet_stand_on_ten_contacts_and_get_the_randomised_friction():
    sim = build_sim_model(load_sim_config(["sim.contacts.feet=points"]))
    assert len(sim.foot_geoms) == 10
    phys = CpuPhysics(sim, 2, 4, nthread=1)
    params = sample_params(
        load_sim_config().randomization, 2, 33.3, 0.005, torch.Generator().manual_seed(2), 1.0
    )
    phys.set_params(np.arange(2), params)
    for i in range(2):
        friction = phys.model(i).geom_friction[np.append(sim.foot_geoms, sim.floor_geom), 0]
        np.testing.assert_allclose(friction, float(params.friction[i]))
    q = _standing_qpos(sim.model)
    d = mujoco.MjData(sim.model)
    d.qpos[:] = q
    mujoco.mj_kinematics(sim.model, d)
    q[2] += -lowest_foot_point(sim.model, d, sim.foot_geoms) + 0.001
    phys.set_state(np.arange(2), np.repeat(q[None], 2, 0), np.zeros((2, sim.model.nv)))
    for _ in range(25):
        phys.step(np.repeat(q[None, 7:], 2, 0), np.repeat(q[None, 7:], 2, 0))
    data = phys.data(0)
    floor_contacts = [c for c in data.contact[: data.ncon] if sim.floor_geom in (c.geom1, c.geom2)]
    assert len(floor_contacts) == 10
    assert phys.read().foot_contact.all()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("sim.contacts.feet=spheres", "contacts.feet 'spheres' is not one of"),
        ("sim.contacts.floor=none", "contacts.floor 'none' is not one of"),
        ("sim.contacts.foot_point_radius=0", "foot_point_radius must be positive"),
        (
            "sim.contacts.foot_points=[[0.1, 0.02, -0.025], [0.0, 0.0, -0.025], "
            "[-0.04, 0.0, -0.025]]",
            "symmetric about the foot's x axis",
        ),
    ],
)
def test_contact_settings_are_checked_with_one_line(override, message):
    with pytest.raises(ConfigError, match=message):
        build_sim_model(load_sim_config([override]))


def test_feet_only_floor_contacts_leave_the_soles_colliding():
    sim = build_sim_model(load_sim_config(["sim.contacts.floor=feet"]))
    m = sim.model
    colliding = {g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    assert colliding == {*sim.foot_geoms.tolist(), sim.floor_geom}


def test_motor_friction_dampers_replace_the_friction_rows_and_follow_the_randomised_scale():
    cfg = load_sim_config()
    damper = build_sim_model(cfg)
    rows = build_sim_model(load_sim_config(["sim.actuation.motor_friction_model=frictionloss"]))
    assert len(damper.friction_actuators) == 29 and len(rows.friction_actuators) == 0
    assert not damper.model.dof_frictionloss.any() and (rows.model.dof_frictionloss[6:] > 0).all()
    q = _standing_qpos(damper.model)
    nefc = []
    for sim in (damper, rows):
        d = mujoco.MjData(sim.model)
        d.qpos[:] = q
        mujoco.mj_forward(sim.model, d)
        q[2] += -lowest_foot_point(sim.model, d, sim.foot_geoms) - 0.001  # soles 1 mm deep
        d.qpos[:] = q
        mujoco.mj_forward(sim.model, d)
        nefc.append(d.nefc)
    assert nefc[1] - nefc[0] == 29  # the same contacts, no friction-loss row per dof

    friction = float(cfg.sim["actuation"]["motor_friction"])
    slip = float(cfg.sim["actuation"]["motor_friction_slip"])
    p = sample_params(cfg.randomization, 2, 33.3, 0.005, torch.Generator().manual_seed(4), 1.0)
    scale = torch.tensor([0.7, 1.3])
    p = p.__class__(**{**p.__dict__, "motor_friction_scale": scale})
    phys = CpuPhysics(damper, 2, 4, nthread=1)
    phys.set_params(np.arange(2), p)
    qd = np.random.default_rng(0).uniform(-4 * slip, 4 * slip, (2, damper.model.nv))
    phys.set_state(np.arange(2), np.repeat(q[None], 2, 0), qd)
    for i, s in enumerate(scale.tolist()):
        d = phys.data(i)
        want = np.clip(-friction * s * qd[i, damper.dof_adr] / slip, -friction * s, friction * s)
        np.testing.assert_allclose(d.actuator_force[damper.friction_actuators], want, atol=1e-12)
        assert np.isclose(np.abs(want), friction * s).any()  # some joints past the slip


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("sim.actuation.motor_friction_model=coulomb", "motor_friction_model 'coulomb' is not"),
        ("sim.actuation.motor_friction_slip=0", "motor_friction_slip must be > 0"),
    ],
)
def test_motor_friction_settings_are_checked_with_one_line(override, message):
    with pytest.raises(ConfigError, match=message):
        build_sim_model(load_sim_config([override]))
