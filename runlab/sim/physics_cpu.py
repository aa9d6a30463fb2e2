"""C MuJoCo backend: every environment is one simulation of a ``mujoco.batch.Batch``.

The batch keeps each environment's integration state (qpos, qvel, warm start, controls, applied
forces) as a row of one array and steps all rows on a C++ thread pool, so no Python runs per
environment on the hot path: a control step is one call, and reading the state back is a few
array copies. Randomised parameters are the batch's per-simulation model fields, so each
environment still runs its own masses, gains and frictions (motor friction as dampers: the
force limit and slope of actuators 29..57, whose ctrl stays zero). Results are bit-identical to a
loop of ``mj_step`` over one ``MjData`` per environment (tests/test_physics_cpu.py checks it);
the sim2sim player runs this same class with one environment.
"""

from __future__ import annotations

import os

import mujoco
import mujoco.batch
import numpy as np
import torch

from runlab.sim.model import SimModel
from runlab.sim.state import RANDOMISED_FIELDS, PhysicsParams, PhysicsState

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().to("cpu", torch.float64).numpy()
    return np.asarray(x, dtype=np.float64)


class CpuPhysics:
    def __init__(self, sim: SimModel, num_envs: int, decimation: int, nthread: int | None = None):
        self.sim = sim
        self.num_envs = num_envs
        self.decimation = decimation
        base = sim.model
        self.nthread = max(1, min(nthread or os.cpu_count() or 1, num_envs))
        self.batch = mujoco.batch.Batch(base, num_envs, self.nthread)
        if self.batch.nstate != mujoco.mj_stateSize(base, _STATE):
            raise RuntimeError("mujoco.batch rows are not mjSTATE_INTEGRATION states")
        self.fields = {name: self.batch.expand(name) for name in RANDOMISED_FIELDS}
        self._nominal = {
            "mass": base.body_mass.copy(),
            "inertia": base.body_inertia.copy(),
            "gain": base.actuator_gainprm[:, 0].copy(),
            "bias2": base.actuator_biasprm[:, 2].copy(),
            "frictionloss": base.dof_frictionloss.copy(),
            "damper_range": base.actuator_forcerange[sim.friction_actuators].copy(),
            "damper_bias2": base.actuator_biasprm[sim.friction_actuators, 2].copy(),
        }
        self._dampers = sim.friction_actuators
        self._friction_geoms = np.append(sim.foot_geoms, sim.floor_geom)
        self.delay = np.zeros(num_envs, dtype=np.int64)
        b = self.batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._xfrc = b.bind("xfrc_applied")
        self._force, self._sens = b.bind("actuator_force"), b.bind("sensordata")
        self._control = np.zeros((num_envs, decimation, base.nu))  # the dampers' ctrl stays 0
        self._joints = sim.num_joints
        self._substep = np.arange(decimation)[None, :, None]
        # When a list: every step appends (state before it, its per-substep controls), so a
        # benchmark can replay exactly the physics a run did (benchmarks/env.py).
        self.recorder: list[tuple[np.ndarray, np.ndarray]] | None = None
        self.batch.forward()  # outputs (actuator force, sensors) of the model's default state

    # -- parameters ---------------------------------------------------------------------------
    def set_params(self, env_ids: np.ndarray, params: PhysicsParams) -> None:
        ids = np.asarray(env_ids, dtype=np.int64)
        nom, f = self._nominal, self.fields

        def col(x) -> np.ndarray:
            return _numpy(x).reshape(-1, 1)

        mass = col(params.mass_scale)
        f["body_mass"][ids] = nom["mass"] * mass
        f["body_inertia"][ids] = nom["inertia"] * mass[:, :, None]
        kp = nom["gain"] * col(params.kp_scale)
        f["actuator_gainprm"][ids, :, 0] = kp
        f["actuator_biasprm"][ids, :, 1] = -kp
        f["actuator_biasprm"][ids, :, 2] = nom["bias2"] * col(params.kd_scale)
        motor = col(params.motor_friction_scale)
        f["dof_frictionloss"][ids] = nom["frictionloss"] * motor
        if len(self._dampers):  # the same slip speed, the friction scaled
            d = np.ix_(ids, self._dampers)
            f["actuator_biasprm"][(*d, 2)] = nom["damper_bias2"] * motor
            f["actuator_forcerange"][d] = nom["damper_range"] * motor[:, :, None]
        cells = np.ix_(ids, self._friction_geoms, np.array([0]))
        f["geom_friction"][cells] = col(params.friction)[:, :, None]
        self.delay[ids] = _numpy(params.delay_substeps).astype(np.int64)

    def model(self, env: int) -> mujoco.MjModel:
        """A copy of environment ``env``'s model, its randomised parameters included."""
        return self.batch.get_model(env)

    def data(self, env: int) -> mujoco.MjData:
        """Environment ``env``'s state as an ``MjData``, kinematics computed (for inspection)."""
        m = self.model(env)
        d = self.batch.get_data(env)
        mujoco.mj_forward(m, d)
        return d

    def set_wrench(self, wrench) -> None:
        """(N, 6) world-frame [force, torque] on the base body, held until changed or reset."""
        self._xfrc[:, self.sim.base_body] = _numpy(wrench)

    # -- state --------------------------------------------------------------------------------
    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        ids = np.asarray(env_ids, dtype=np.int64)
        if len(ids) == 0:
            return
        b = self.batch
        b.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        self._ctrl[ids, : self._joints] = np.asarray(qpos)[:, self.sim.qpos_adr]
        b.forward(ids)

    def get_state(self) -> np.ndarray:
        """Every environment's integration state (qpos, qvel, act, warm start, ctrl, ...)."""
        return self.batch.state.copy()

    def restore_state(self, state: np.ndarray) -> None:
        """Inverse of :meth:`get_state`; the next step continues bit for bit."""
        self.batch.state[:] = np.asarray(state, dtype=np.float64)

    def step(self, targets, previous) -> None:
        """Advance every environment one control step: the first ``delay`` physics steps still
        see ``previous`` targets (control latency), the rest see ``targets``."""
        late = self._substep < self.delay[:, None, None]
        pd = self._control[:, :, : self._joints]
        np.copyto(pd, _numpy(targets)[:, None, :])
        np.copyto(pd, _numpy(previous)[:, None, :], where=late)
        if self.recorder is not None:
            self.recorder.append((self.batch.state.copy(), self._control.copy()))
        self.batch.rollout(self.decimation, self._control, record=())

    def read(self, device: torch.device | str = "cpu") -> PhysicsState:
        c, v = self.sim.foot_contact_adr, self.sim.foot_vel_adr
        sens = self._sens
        contact = np.stack([sens[:, a] for a in c], axis=1) > 0.5
        force = np.stack([sens[:, a + 1 : a + 4] for a in c], axis=1)
        vel = np.stack([sens[:, a : a + 3] for a in v], axis=1)

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.from_numpy(np.array(x, dtype=np.float32)).to(device)

        return PhysicsState(
            qpos=t(self._qpos),
            qvel=t(self._qvel),
            joint_torque=t(self._force[:, : self._joints]),  # the PD's; friction apart
            foot_contact=torch.as_tensor(contact, device=device),
            foot_force=t(force),
            foot_vel=t(vel),
        )

    def close(self) -> None:
        """Nothing to release early: the batch's threads go with it."""
