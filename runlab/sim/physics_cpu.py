"""C MuJoCo backend: one MjModel + MjData per environment, stepped by a thread pool.

``mj_step`` releases the GIL, so threads step disjoint environment chunks in parallel with no
copies; each environment keeps its own model so randomised parameters are per environment, and
its own data so warm starts and contacts carry over between control steps exactly as in a plain
MuJoCo loop (the sim2sim player runs this same class with one environment).
"""

from __future__ import annotations

import copy
import os
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
import torch

from runlab.sim.model import SimModel
from runlab.sim.state import PhysicsParams, PhysicsState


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
        self.models = [copy.copy(base) for _ in range(num_envs)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.nthread = max(1, min(nthread or os.cpu_count() or 1, num_envs))
        self._pool = ThreadPoolExecutor(self.nthread) if self.nthread > 1 else None
        self._chunks = [list(range(i, num_envs, self.nthread)) for i in range(self.nthread)]
        self._nominal = {
            "mass": base.body_mass.copy(),
            "inertia": base.body_inertia.copy(),
            "gain": base.actuator_gainprm[:, 0].copy(),
            "bias1": base.actuator_biasprm[:, 1].copy(),
            "bias2": base.actuator_biasprm[:, 2].copy(),
            "frictionloss": base.dof_frictionloss.copy(),
            "friction": base.geom_friction[:, 0].copy(),
        }
        self.delay = np.zeros(num_envs, dtype=np.int64)
        nq, nv, nu = base.nq, base.nv, base.nu
        self._qpos = np.zeros((num_envs, nq))
        self._qvel = np.zeros((num_envs, nv))
        self._tau = np.zeros((num_envs, nu))
        self._sens = np.zeros((num_envs, base.nsensordata))

    # -- parameters ---------------------------------------------------------------------------
    def set_params(self, env_ids: np.ndarray, params: PhysicsParams) -> None:
        nom = self._nominal
        geoms = np.append(self.sim.foot_geoms, self.sim.floor_geom)
        for k, i in enumerate(np.asarray(env_ids)):
            m = self.models[i]
            m.body_mass[:] = nom["mass"] * float(params.mass_scale[k])
            m.body_inertia[:] = nom["inertia"] * float(params.mass_scale[k])
            kp = nom["gain"] * float(params.kp_scale[k])
            m.actuator_gainprm[:, 0] = kp
            m.actuator_biasprm[:, 1] = -kp
            m.actuator_biasprm[:, 2] = nom["bias2"] * float(params.kd_scale[k])
            m.dof_frictionloss[:] = nom["frictionloss"] * float(params.motor_friction_scale[k])
            m.geom_friction[geoms, 0] = float(params.friction[k])
            self.delay[i] = int(params.delay_substeps[k])

    def set_wrench(self, wrench) -> None:
        """(N, 6) world-frame [force, torque] on the base body, held until changed or reset."""
        w, b = _numpy(wrench), self.sim.base_body
        for i, d in enumerate(self.datas):
            d.xfrc_applied[b] = w[i]

    # -- state --------------------------------------------------------------------------------
    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        adr = self.sim.qpos_adr
        for k, i in enumerate(np.asarray(env_ids)):
            m, d = self.models[i], self.datas[i]
            mujoco.mj_resetData(m, d)
            d.qpos[:] = qpos[k]
            d.qvel[:] = qvel[k]
            d.ctrl[:] = qpos[k][adr]
            mujoco.mj_forward(m, d)

    def get_state(self) -> np.ndarray:
        """Every environment's integration state (qpos, qvel, act, warm start, ctrl, ...)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        size = mujoco.mj_stateSize(self.sim.model, spec)
        out = np.zeros((self.num_envs, size))
        for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
            mujoco.mj_getState(m, d, out[i], spec)
        return out

    def restore_state(self, state: np.ndarray) -> None:
        """Inverse of :meth:`get_state`; the next step continues bit for bit."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
            mujoco.mj_setState(m, d, np.asarray(state[i], dtype=np.float64), spec)

    def step(self, targets, previous) -> None:
        """Advance every environment one control step: the first ``delay`` physics steps still
        see ``previous`` targets (control latency), the rest see ``targets``."""
        targets, previous = _numpy(targets), _numpy(previous)
        if self._pool is None:
            self._step_chunk(range(self.num_envs), targets, previous)
        else:
            list(self._pool.map(lambda c: self._step_chunk(c, targets, previous), self._chunks))

    def _step_chunk(self, ids, targets: np.ndarray, previous: np.ndarray) -> None:
        n = self.decimation
        for i in ids:
            m, d, k = self.models[i], self.datas[i], min(int(self.delay[i]), n)
            if k:
                d.ctrl[:] = previous[i]
                mujoco.mj_step(m, d, nstep=k)
            if k < n:
                d.ctrl[:] = targets[i]
                mujoco.mj_step(m, d, nstep=n - k)

    def read(self, device: torch.device | str = "cpu") -> PhysicsState:
        for i, d in enumerate(self.datas):
            self._qpos[i] = d.qpos
            self._qvel[i] = d.qvel
            self._tau[i] = d.actuator_force
            self._sens[i] = d.sensordata
        c, v = self.sim.foot_contact_adr, self.sim.foot_vel_adr
        sens = self._sens
        contact = np.stack([sens[:, a] for a in c], axis=1) > 0.5
        force = np.stack([sens[:, a + 1 : a + 4] for a in c], axis=1)
        vel = np.stack([sens[:, a : a + 3] for a in v], axis=1)

        def t(x: np.ndarray) -> torch.Tensor:
            return torch.as_tensor(x, dtype=torch.float32, device=device).clone()

        return PhysicsState(
            qpos=t(self._qpos),
            qvel=t(self._qvel),
            joint_torque=t(self._tau),
            foot_contact=torch.as_tensor(contact, device=device),
            foot_force=t(force),
            foot_vel=t(vel),
        )

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
