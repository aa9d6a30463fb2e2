"""MuJoCo Warp backend: every environment is one world of a single batched ``mujoco_warp`` model.

A drop-in for :class:`runlab.sim.physics_cpu.CpuPhysics` (same constructor, methods and
:class:`PhysicsState` layout) so the environment can switch backends without knowing which runs.

How the parts map onto ``mujoco_warp`` 4.0:

* Per-environment randomisation uses Warp's batched model fields: ``put_model(batch_sizes=...)``
  gives ``body_mass``, ``body_inertia``, ``actuator_gainprm``, ``actuator_biasprm``,
  ``dof_frictionloss`` and ``geom_friction`` a leading world axis (the kernels read row
  ``worldid % rows``), and :meth:`WarpPhysics.set_params` overwrites rows in place. As in
  ``CpuPhysics`` nothing derived is recomputed (``body_subtreemass``, ``*_invweight0`` stay
  nominal, i.e. no ``mj_setConst``), so both backends simulate the same randomised model.
* Latency: ``ctrl`` is written before every physics substep from a ``(decimation, N, nu)``
  schedule (``previous`` for the first ``delay[i]`` substeps of world ``i``, ``targets`` after),
  the batched form of ``CpuPhysics`` switching targets mid control step.
* Sensors: the contact sensor (found | force, any reduce mode) and ``framelinvel`` are native in
  ``mujoco_warp`` 4.0, so ``sensordata`` has the C layout and the same addresses
  (``sim.foot_contact_adr`` / ``sim.foot_vel_adr``) are read; nothing is recomputed here.
* Precision and solver: Warp runs in float32 and raises the solver tolerance to at least 1e-6
  (C: 1e-8), so trajectories agree with the C backend closely but not bit for bit.
* Contacts: ``NCONMAX`` contacts per world (a pool shared by all worlds) and ``NJMAX`` constraint
  rows per world (a hard per-world limit). Standing uses 10 contacts on the point soles (28 on
  the model's capsules) and about 40 rows: 4 pyramidal rows per contact, plus 29 dof
  friction-loss rows when ``motor_friction_model = "frictionloss"``; overflows are printed by Warp.
* Motor friction as dampers (the default) is 29 more actuators after the PD's: their ``ctrl``
  stays zero, ``actuator_forcerange`` is a batched field (the randomised friction), and
  ``joint_torque`` reports the PD actuators only.
* Resetting a subset: ``mjw.forward`` has no world mask, so :meth:`set_state` runs it on all
  worlds and restores ``actuator_force`` / ``sensordata`` of the untouched ones, which keeps them
  what the last physics step left (as C MuJoCo does). ``forward`` leaves the warm start alone.
* Graphs: the substep loop (ctrl copies + ``mjw.step``) is captured once as a Warp graph and
  replayed. Warp 1.20 captures on the CPU as well as on CUDA, and there it removes most of the
  Python launch overhead (~8x at 4 worlds); replays match eager launches bit for bit. Everything
  the graph touches is updated in place, so parameter and state writes stay visible to it. Set
  ``WarpPhysics.capture = False`` to launch kernels one by one (a failed capture falls back too).
* The Warp CPU device runs kernels on one thread, so ``nthread`` is accepted and ignored.
"""

from __future__ import annotations

import warnings

import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp

from runlab.sim.model import SimModel
from runlab.sim.state import RANDOMISED_FIELDS, PhysicsParams, PhysicsState

NCONMAX = 64  # contacts per world: 2x the ~28 of a double stance, the rest for falls
NJMAX = 320  # rows per world: 4 per contact at NCONMAX + 29 friction-loss (if rows) + 29 limits


def _numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


class WarpPhysics:
    """``num_envs`` worlds stepped together by ``mujoco_warp`` on one Warp device."""

    capture: bool = True  # replay the substep loop as a Warp graph (see the module docstring)

    def __init__(
        self,
        sim: SimModel,
        num_envs: int,
        decimation: int,
        nthread: int | None = None,
        device: str = "cpu",
    ):
        del nthread  # Warp's CPU backend is single threaded; kept for CpuPhysics parity
        self.sim = sim
        self.num_envs = num_envs
        self.decimation = decimation
        self.device = wp.get_device(device)
        self._torch_device = wp.device_to_torch(self.device)
        base = sim.model
        with wp.ScopedDevice(self.device):
            self.model = mjw.put_model(base, batch_sizes={f: num_envs for f in RANDOMISED_FIELDS})
            self.data = mjw.make_data(base, nworld=num_envs, nconmax=NCONMAX, njmax=NJMAX)
            self._sched = wp.zeros((decimation, num_envs, base.nu), dtype=float)
        self._sched_rows = [self._sched[k] for k in range(decimation)]
        # Host copies of the batched fields: set_params edits rows, then copies whole arrays.
        self._host = {f: getattr(self.model, f).numpy() for f in RANDOMISED_FIELDS}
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
        self._joints = sim.num_joints
        self._friction_geoms = np.append(sim.foot_geoms, sim.floor_geom)
        self.delay = np.zeros(num_envs, dtype=np.int64)
        self._use_previous = torch.zeros(decimation, num_envs, 1, dtype=torch.bool)
        self._use_previous = self._use_previous.to(self._torch_device)
        d, tdev = self.data, self._torch_device
        self._t = {
            name: wp.to_torch(getattr(d, name))
            for name in (
                "qpos",
                "qvel",
                "ctrl",
                "actuator_force",
                "sensordata",
                "qacc_warmstart",
                "xfrc_applied",
            )
        }
        self._t["sched"] = wp.to_torch(self._sched)
        c = torch.as_tensor(sim.foot_contact_adr, device=tdev)
        v = torch.as_tensor(sim.foot_vel_adr, device=tdev)
        self._contact_idx = c
        self._force_idx = c[:, None] + torch.arange(1, 4, device=tdev)
        self._vel_idx = v[:, None] + torch.arange(3, device=tdev)
        self._graph = None

    # -- synchronisation between torch's and Warp's streams (no-ops on the CPU) ----------------
    def _torch_done(self) -> None:
        if self.device.is_cuda:
            torch.cuda.current_stream(self._torch_device).synchronize()

    def _warp_done(self) -> None:
        if self.device.is_cuda:
            wp.synchronize_device(self.device)

    def _tensor(self, x) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32).to(self._torch_device)

    # -- parameters ---------------------------------------------------------------------------
    def set_params(self, env_ids: np.ndarray, params: PhysicsParams) -> None:
        ids = _numpy(env_ids).astype(np.int64).reshape(-1)
        nom, host = self._nominal, self._host
        mass = _numpy(params.mass_scale).astype(np.float64)[:, None]
        kp = nom["gain"] * _numpy(params.kp_scale).astype(np.float64)[:, None]
        host["body_mass"][ids] = nom["mass"] * mass
        host["body_inertia"][ids] = nom["inertia"] * mass[..., None]
        host["actuator_gainprm"][ids, :, 0] = kp
        host["actuator_biasprm"][ids, :, 1] = -kp
        kd = _numpy(params.kd_scale).astype(np.float64)[:, None]
        host["actuator_biasprm"][ids, :, 2] = nom["bias2"] * kd
        fl = _numpy(params.motor_friction_scale).astype(np.float64)[:, None]
        host["dof_frictionloss"][ids] = nom["frictionloss"] * fl
        if len(self._dampers):  # the same slip speed, the friction scaled
            d = np.ix_(ids, self._dampers)
            host["actuator_biasprm"][(*d, 2)] = nom["damper_bias2"] * fl
            host["actuator_forcerange"][d] = nom["damper_range"] * fl[:, :, None]
        friction = _numpy(params.friction).astype(np.float64)[:, None]
        host["geom_friction"][ids[:, None], self._friction_geoms[None, :], 0] = friction
        self._warp_done()  # a replayed graph may still be reading the model
        for name in RANDOMISED_FIELDS:
            getattr(self.model, name).assign(host[name])
        self.delay[ids] = _numpy(params.delay_substeps).astype(np.int64)
        use_previous = np.arange(self.decimation)[:, None] < self.delay[None, :]
        self._use_previous.copy_(torch.as_tensor(use_previous[..., None]))

    def set_wrench(self, wrench) -> None:
        """(N, 6) world-frame [force, torque] on the base body, held until changed or reset."""
        w = self._tensor(wrench)
        self._warp_done()
        self._t["xfrc_applied"][:, self.sim.base_body] = w.to(self._t["xfrc_applied"].dtype)
        self._torch_done()

    # -- state --------------------------------------------------------------------------------
    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        tdev, t = self._torch_device, self._t
        ids = torch.as_tensor(_numpy(env_ids).astype(np.int64).reshape(-1), device=tdev)
        reset = torch.zeros(self.num_envs, dtype=torch.bool, device=tdev)
        reset[ids] = True
        qpos_t = self._tensor(qpos)
        self._warp_done()
        kept_force, kept_sens = t["actuator_force"].clone(), t["sensordata"].clone()
        self._torch_done()
        with wp.ScopedDevice(self.device):
            mjw.reset_data(self.model, self.data, reset=wp.from_torch(reset))
        self._warp_done()
        t["qpos"][ids] = qpos_t
        t["qvel"][ids] = self._tensor(qvel)
        t["ctrl"][ids, : self._joints] = qpos_t[:, torch.as_tensor(self.sim.qpos_adr, device=tdev)]
        self._torch_done()
        with wp.ScopedDevice(self.device):
            mjw.forward(self.model, self.data)
        self._warp_done()
        keep = ~reset
        t["actuator_force"][keep] = kept_force[keep]
        t["sensordata"][keep] = kept_sens[keep]
        self._torch_done()

    _STATE = ("qpos", "qvel", "ctrl", "qacc_warmstart")

    def get_state(self) -> np.ndarray:
        """Each world's qpos, qvel, ctrl and solver warm start (N, size), for exact resume."""
        self._warp_done()
        return torch.cat([self._t[k] for k in self._STATE], -1).double().cpu().numpy()

    def restore_state(self, state: np.ndarray) -> None:
        self._torch_done()
        x = torch.as_tensor(state).to(self._torch_device)
        start = 0
        for k in self._STATE:
            width = self._t[k].shape[-1]
            self._t[k].copy_(x[:, start : start + width].to(self._t[k].dtype))
            start += width
        self._torch_done()

    def step(self, targets: np.ndarray, previous: np.ndarray) -> None:
        """Advance every environment one control step: the first ``delay`` physics steps still
        see ``previous`` targets (control latency), the rest see ``targets``."""
        tgt, prev = self._tensor(targets), self._tensor(previous)
        self._warp_done()  # the last replay may still read the schedule
        pd = self._t["sched"][..., : self._joints]  # the dampers' ctrl stays 0
        pd.copy_(torch.where(self._use_previous, prev[None], tgt[None]))
        self._torch_done()
        with wp.ScopedDevice(self.device):
            self._launch()

    def _launch(self) -> None:
        if self._graph is None and self.capture:
            try:
                with wp.ScopedCapture(device=self.device) as capture:
                    self._substeps()  # recorded, not run
                self._graph = capture.graph
            except Exception as exc:  # any capture failure: launch eagerly
                warnings.warn(
                    f"Warp graph capture failed ({exc}); launching kernels eagerly", stacklevel=3
                )
                self.capture = False
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._substeps()

    def _substeps(self) -> None:
        for row in self._sched_rows:
            wp.copy(self.data.ctrl, row)
            mjw.step(self.model, self.data)

    def read(self, device: torch.device | str = "cpu") -> PhysicsState:
        self._warp_done()
        t = self._t
        sens = t["sensordata"]

        def out(x: torch.Tensor) -> torch.Tensor:
            return x.to(device=device, dtype=torch.float32, copy=True)

        return PhysicsState(
            qpos=out(t["qpos"]),
            qvel=out(t["qvel"]),
            joint_torque=out(t["actuator_force"][:, : self._joints]),  # the PD's
            foot_contact=(sens[:, self._contact_idx] > 0.5).to(device),
            foot_force=out(sens[:, self._force_idx]),
            foot_vel=out(sens[:, self._vel_idx]),
        )

    def close(self) -> None:
        self._warp_done()
        self._graph = None
        self.data = None
        self.model = None
