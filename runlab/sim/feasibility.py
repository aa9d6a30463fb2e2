"""Is a reference physically feasible? The simulator's PD controller tracks it with zero residual.

This is the residual policy's starting point: the action is zero, so the joint targets are the
reference itself. A reference the controller cannot follow without falling (a centre of mass
behind the heels, soles not flat, gains too soft to hold the pose) has to be undone by the
residual before it can be refined. ``track_references`` runs a batch of references (CMG
rollouts per command, or store clips) in the policy's own physics, with or without domain
randomisation, and reports per reference: time to fall, base drift, tracking error and which
joints sat at their effort limit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from runlab.models.checkpoint import Generator
from runlab.models.inference import CMGRuntime
from runlab.sim import frames
from runlab.sim.config import SimConfig
from runlab.sim.model import SimModel, build_sim_model, lowest_foot_point
from runlab.sim.physics_cpu import CpuPhysics
from runlab.sim.randomization import sample_params
from runlab.sim.state import PhysicsParams, PhysicsState

SATURATION_FRACTION = 0.99  # |τ| at or above this share of the effort limit counts as saturated
TRACKING_WINDOW_S = 1.0  # tracking error is averaged over the first second (before any fall)


@dataclass(frozen=True)
class TrackingResult:
    """Per reference (N rows); times in seconds, distances in metres."""

    duration_s: float  # how long each reference was tracked at most
    time_to_fall: np.ndarray  # (N,) the fall time, or ``duration_s`` when it never fell
    fell: np.ndarray  # (N,) bool
    drift_xy: np.ndarray  # (N, 2) base displacement in the start heading frame at the end / fall
    reference_xy: np.ndarray  # (N, 2) displacement the reference asks for (command or clip root)
    tracking_error: np.ndarray  # (N,) mean |q − q_ref| (rad) over the first second
    saturation: np.ndarray  # (N, 29) share of control steps each joint sat at its effort limit
    joint_names: tuple[str, ...]

    @property
    def drift_error(self) -> np.ndarray:
        """(N,) distance between where the base went and where the reference asked it to go."""
        return np.linalg.norm(self.drift_xy - self.reference_xy, axis=1)

    def saturated_joints(self, i: int, min_share: float = 0.05) -> list[str]:
        """Joints of reference ``i`` that sat at their limit for at least ``min_share`` of steps."""
        order = np.argsort(-self.saturation[i])
        return [self.joint_names[j] for j in order if self.saturation[i, j] >= min_share]

    def row(self, i: int) -> dict:
        return {
            "time_to_fall_s": float(self.time_to_fall[i]),
            "fell": bool(self.fell[i]),
            "drift_m": [float(x) for x in self.drift_xy[i]],
            "drift_error_m": float(self.drift_error[i]),
            "tracking_error_rad": float(self.tracking_error[i]),
            "saturated": self.saturated_joints(i),
        }


@dataclass(frozen=True)
class BaseStart:
    """How each reference's base starts (N rows): orientation with its yaw removed (w x y z) and
    velocity, linear in the start heading frame and angular in the base frame. Default: upright
    and at rest (CMG references, which have no root)."""

    quat: np.ndarray  # (N, 4)
    velocity: np.ndarray  # (N, 6)

    @staticmethod
    def at_rest(n: int) -> BaseStart:
        return BaseStart(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), np.zeros((n, 6)))


def spawn_state(
    sim: SimModel,
    frame: np.ndarray,
    margin: float,
    quat: np.ndarray | None = None,
    base_velocity: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """qpos, qvel of the G1 at the origin in joint pose ``frame`` (58,), base orientation ``quat``
    (upright when None), the lowest sole point ``margin`` above the floor, joint velocities from
    the frame and the base moving at ``base_velocity`` (6,) (at rest when None)."""
    m = sim.model
    d = mujoco.MjData(m)
    qpos = np.zeros(m.nq)
    qpos[2] = 0.8
    qpos[3:7] = [1.0, 0.0, 0.0, 0.0] if quat is None else quat
    qpos[sim.qpos_adr] = frame[:29]
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    qpos[2] = 0.8 - lowest_foot_point(m, d, sim.foot_geoms) + margin
    qvel = np.zeros(m.nv)
    if base_velocity is not None:
        qvel[:6] = base_velocity
    qvel[sim.dof_adr] = frame[29:58]
    return qpos, qvel


def track_references(
    cfg: SimConfig,
    references: np.ndarray,
    reference_xy: np.ndarray | None = None,
    base_start: BaseStart | None = None,
    randomize: bool = False,
    seed: int = 0,
    sim: SimModel | None = None,
    nthread: int | None = None,
    residual: Callable[[PhysicsState, int], np.ndarray] | None = None,
    draw_ids: np.ndarray | None = None,
) -> TrackingResult:
    """Track ``references`` (N, T, 58) raw ``[q, q̇]`` at the control rate with zero residual,
    or with ``residual(state, t)`` (N, 29) radians added to step t's targets: a scripted feedback
    law in the residual's place, to ask what a correction of that form does on this prior.

    Each reference starts from its first frame (base as ``base_start`` says; upright and at rest
    by default), the lowest sole point just above the floor; step t's joint target is frame
    t + 1 clipped to the joint limits (what the environment does with a zero action). A
    reference has fallen when the base drops below ``episode.min_base_height`` or tilts past
    ``episode.max_tilt_deg`` (the environment's termination). ``reference_xy`` (N, 2) is the
    displacement each reference asks for over its length, for the drift error. ``draw_ids``
    (N,) gives robots the same randomised physics when their ids agree (common random numbers
    for comparing feedback laws); by default every robot has its own draw.
    """
    refs = np.asarray(references, dtype=np.float64)
    if refs.ndim != 3 or refs.shape[2] != 58 or refs.shape[1] < 2:
        raise ValueError(f"references must be (N, T >= 2, 58), got {refs.shape}")
    n, t_len = refs.shape[:2]
    sim = sim or build_sim_model(cfg)
    episode = cfg.sim["episode"]
    min_height = float(episode["min_base_height"])
    min_up = float(np.cos(np.deg2rad(episode["max_tilt_deg"])))
    physics = CpuPhysics(sim, n, cfg.decimation, nthread)
    try:
        gen = torch.Generator().manual_seed(seed)
        rand = {**cfg.randomization, "enabled": bool(randomize)}
        floor_mu = float(sim.model.geom_friction[sim.floor_geom, 0])
        if draw_ids is None:
            params = sample_params(rand, n, sim.nominal_mass, cfg.physics_dt, gen, floor_mu)
        else:
            ids_draw = torch.as_tensor(np.asarray(draw_ids), dtype=torch.long)
            drawn = sample_params(
                rand, int(ids_draw.max()) + 1, sim.nominal_mass, cfg.physics_dt, gen, floor_mu
            )
            params = PhysicsParams(
                **{k: getattr(drawn, k)[ids_draw] for k in PhysicsParams.__dataclass_fields__}
            )
        ids = np.arange(n)
        physics.set_params(ids, params)
        base = base_start or BaseStart.at_rest(n)
        margin = float(episode["spawn_height_margin"])
        start = [spawn_state(sim, refs[i, 0], margin, base.quat[i], base.velocity[i]) for i in ids]
        qpos0 = np.stack([s[0] for s in start])
        physics.set_state(ids, qpos0, np.stack([s[1] for s in start]))
        lower, upper = sim.g1.lower, sim.g1.upper
        effort = sim.actuation.effort
        alive = np.ones(n, dtype=bool)
        fall_step = np.full(n, t_len - 1)
        drift = np.zeros((n, 2))
        err_sum = np.zeros(n)
        err_steps = max(1, min(t_len - 1, round(TRACKING_WINDOW_S / cfg.control_dt)))
        sat = np.zeros((n, 29))
        steps = np.zeros(n)
        previous = np.clip(refs[:, 0, :29], lower, upper)
        state = physics.read()
        for t in range(1, t_len):
            wanted = refs[:, t, :29] if residual is None else refs[:, t, :29] + residual(state, t)
            target = np.clip(wanted, lower, upper)
            physics.step(target, previous)
            previous = target
            state = physics.read()
            qpos = state.qpos.double().numpy()
            quat = state.qpos[:, 3:7]
            up = -frames.projected_gravity(quat)[:, 2].numpy()
            down = (qpos[:, 2] < min_height) | (up < min_up) | ~np.isfinite(qpos).all(1)
            tau = np.abs(state.joint_torque.double().numpy())
            sat[alive] += tau[alive] >= SATURATION_FRACTION * effort
            steps[alive] += 1
            if t <= err_steps:
                err_sum += np.abs(qpos[:, 7:] - refs[:, t, :29]).mean(1) * alive
            drift[alive] = qpos[alive, :2] - qpos0[alive, :2]
            newly = alive & down
            fall_step[newly] = t
            alive &= ~down
            if not alive.any():
                break
    finally:
        physics.close()
    duration = (t_len - 1) * cfg.control_dt
    fell = ~alive
    return TrackingResult(
        duration_s=duration,
        time_to_fall=np.where(fell, fall_step * cfg.control_dt, duration),
        fell=fell,
        drift_xy=drift,
        reference_xy=np.zeros((n, 2)) if reference_xy is None else np.asarray(reference_xy),
        tracking_error=err_sum / err_steps,
        saturation=sat / np.maximum(steps, 1)[:, None],
        joint_names=sim.g1.joint_names,
    )


def poses_hold(frames: np.ndarray, seconds: float) -> np.ndarray:
    """(K,) whether each pose (K, 58), held still, stands ``seconds`` under zero residual with
    randomisation off: the CMG's check of its standing frame."""
    from runlab.sim.config import load_sim_config
    from runlab.sim.model import build_sim_model

    cfg = load_sim_config(["randomization.enabled=false"])
    steps = max(2, round(seconds / cfg.control_dt))
    refs = np.concatenate([constant_references(f, 1, steps) for f in np.asarray(frames)])
    return ~track_references(cfg, refs, sim=build_sim_model(cfg), nthread=1).fell


def constant_references(frame: np.ndarray, n: int, steps: int) -> np.ndarray:
    """(n, steps, 58): one pose held still (its velocities zeroed)."""
    f = np.asarray(frame, dtype=np.float64).copy()
    f[29:] = 0.0
    return np.broadcast_to(f, (n, steps, 58)).copy()


@torch.inference_mode()
def cmg_references(
    generator: Generator, commands: np.ndarray, steps: int, seed: int = 0
) -> np.ndarray:
    """(N, steps, 58): the generator rolled out from its standing frame under fixed ``commands``
    (N, 3), the first frame being the standing frame itself."""
    cmd = torch.as_tensor(np.asarray(commands), dtype=torch.float32)
    runtime = CMGRuntime(generator, len(cmd), seed=seed)
    runtime.reset()
    out = np.empty((len(cmd), steps, 58))
    out[:, 0] = runtime.motion.double().numpy()
    for t in range(1, steps):
        out[:, t] = runtime.step(cmd).double().numpy()
    return out


def commanded_displacement(commands: np.ndarray, seconds: float | np.ndarray) -> np.ndarray:
    """(N, 2) where a base moving at the command (vx, vy, ωz) from heading 0 ends after
    ``seconds`` (one value, or one per command; the arc of a turn), for the drift error of CMG
    references."""
    c = np.asarray(commands, dtype=np.float64)
    vx, vy, wz = c[:, 0], c[:, 1], c[:, 2]
    t = np.asarray(seconds, dtype=np.float64)
    small = np.abs(wz) < 1e-6
    w = np.where(small, 1.0, wz)
    sin_t, cos_t = np.sin(w * t), np.cos(w * t)
    x = np.where(small, vx * t, (vx * sin_t - vy * (1 - cos_t)) / w)
    y = np.where(small, vy * t, (vx * (1 - cos_t) + vy * sin_t) / w)
    return np.stack([x, y], axis=1)


def clip_references(
    joint_pos: list[np.ndarray],
    joint_vel: list[np.ndarray],
    root_pos: list[np.ndarray],
    root_quat: list[np.ndarray],
    fps: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, BaseStart]:
    """Store clips (lists of per-clip arrays at the control rate) as one reference batch.

    Returns references (N, T_max, 58) with short clips held at their last pose, each clip's
    frame count (N,), the root displacement each clip asks for in its start heading frame
    (N, 2), and the base start: the first frame's tilt and the root velocity at frame 0."""
    n = len(joint_pos)
    t_max = max(len(q) for q in joint_pos)
    refs = np.empty((n, t_max, 58))
    lengths = np.array([len(q) for q in joint_pos])
    xy = np.zeros((n, 2))
    quat = np.zeros((n, 4))
    vel = np.zeros((n, 6))
    for i in range(n):
        q, qd = np.asarray(joint_pos[i], np.float64), np.asarray(joint_vel[i], np.float64)
        k = len(q)
        refs[i, :k, :29], refs[i, :k, 29:] = q, qd
        refs[i, k:, :29], refs[i, k:, 29:] = q[-1], 0.0
        pos = np.asarray(root_pos[i], np.float64)
        w = torch.as_tensor(np.asarray(root_quat[i][:1], np.float64))
        heading = float(frames.yaw(w)[0])
        c, s = np.cos(heading), np.sin(heading)
        to_heading = np.array([[c, s], [-s, c]])
        xy[i] = to_heading @ (pos[-1, :2] - pos[0, :2])
        yaw_inv = np.array([np.cos(heading / 2), 0.0, 0.0, -np.sin(heading / 2)])
        quat[i] = _quat_mul(yaw_inv, np.asarray(root_quat[i][0], np.float64))
        if k > 1:
            v = (pos[1] - pos[0]) * fps
            vel[i, :2] = to_heading @ v[:2]
            vel[i, 2] = v[2]
    return refs, lengths, xy, BaseStart(quat / np.linalg.norm(quat, axis=1, keepdims=True), vel)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )
