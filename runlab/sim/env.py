"""The batched G1 residual-policy environment (rsl_rl ``VecEnv``).

One control step: the policy's action is added to the frozen CMG's next reference (or to the
default pose for the direct-tracking and no-prior variants), clipped to the joint limits and held
by the PD actuators for ``decimation`` physics steps (with the sampled latency); then rewards,
terminations, resets of finished environments, command redraws and the CMG's next step. The
physics backend is swappable (C MuJoCo threads or MuJoCo Warp); everything else here is shared.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from runlab.config import ConfigError
from runlab.control import COMMAND_AXES, command_box, frame_rate
from runlab.joints import MOTION_DIM, NUM_JOINTS
from runlab.models.checkpoint import Generator
from runlab.models.inference import CMGRuntime
from runlab.robot import match_joints
from runlab.sim import frames
from runlab.sim.assist import AssistConfig, assist_wrench
from runlab.sim.balance import BalanceGains, state_feedback
from runlab.sim.commands import CommandSampler
from runlab.sim.config import SimConfig
from runlab.sim.curriculum import CommandCurriculum, CurriculumConfig
from runlab.sim.gait_start import GaitBank, GaitStartConfig
from runlab.sim.model import SimModel, build_sim_model, lowest_foot_point
from runlab.sim.observations import ObservationInputs, actor_observation, critic_observation
from runlab.sim.randomization import sample_params
from runlab.sim.rewards import (
    RewardInputs,
    RewardSpec,
    reward_spec_from_config,
    reward_terms,
    total_reward,
)
from runlab.sim.state import PhysicsParams, PhysicsState
from runlab.sim.variants import Variant

ACTION_CLIP = 10.0  # raw policy outputs beyond this are clipped before scaling
RATE_TOLERANCE_HZ = 1e-6
BOX_TOLERANCE = 1e-5  # the generator's box is stored as float32


def check_generator_fits(cfg: SimConfig, generator: Generator | None) -> None:
    """The simulator must step at the generator's rate and the store's, and command only what
    the generator was trained on: otherwise its reference runs at the wrong speed or is asked
    for motion it never saw. One ``ConfigError`` line naming both values."""
    control_hz = 1.0 / cfg.control_dt
    meta = generator.meta if generator is not None else {}
    rates = {
        "the CMG run's fps": meta.get("fps"),
        "the clip store's frame rate": meta.get("store_fps", frame_rate()),
    }
    for what, hz in rates.items():
        if hz is not None and abs(float(hz) - control_hz) > RATE_TOLERANCE_HZ:
            raise ConfigError(
                f"simulator control rate {control_hz:g} Hz (assets/sim/g1.toml [physics] "
                f"1 / (timestep * decimation)) differs from {what}, {float(hz):g} Hz"
            )
    if generator is None:
        return
    lo, hi = command_box(cfg.sim["commands"])
    trained_lo = generator.normalizer.cmd_min.tolist()
    trained_hi = generator.normalizer.cmd_max.tolist()
    for axis, a, b, ta, tb in zip(COMMAND_AXES, lo, hi, trained_lo, trained_hi, strict=True):
        if a < ta - BOX_TOLERANCE or b > tb + BOX_TOLERANCE:
            raise ConfigError(
                f"simulator command box {axis} [{a:g}, {b:g}] (assets/sim/g1.toml [commands]) "
                f"is not within the box the CMG was trained on, {axis} [{ta:g}, {tb:g}]"
            )


@dataclass
class StepRecord:
    """What one step produced, for evaluation and MCAP logging (tensors, N environments)."""

    qpos: torch.Tensor
    qvel: torch.Tensor
    joint_torque: torch.Tensor
    q_ref: torch.Tensor
    qd_ref: torch.Tensor
    command: torch.Tensor
    velocity: torch.Tensor  # (vx, vy) heading frame, ωz
    action: torch.Tensor
    joint_target: torch.Tensor
    reward: torch.Tensor
    terminated: torch.Tensor
    time_out: torch.Tensor
    terms: dict[str, torch.Tensor] = field(default_factory=dict)


class G1Env(VecEnv):
    def __init__(
        self,
        cfg: SimConfig,
        generator: Generator | None,
        variant: Variant,
        num_envs: int,
        seed: int = 0,
        backend: str = "cpu",
        nthread: int | None = None,
        device: str = "cpu",
        sim: SimModel | None = None,
    ):
        check_generator_fits(cfg, generator)  # before anything is built
        self.cfg = cfg.raw
        self.sim_cfg = cfg
        self.variant = variant
        self.num_envs = num_envs
        self.num_actions = NUM_JOINTS
        self.device = device
        dev = self.dev = torch.device(device)
        self.max_episode_length = cfg.episode_steps
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=dev)
        self.control_dt = cfg.control_dt
        self.gen = torch.Generator().manual_seed(seed)
        self.sim = sim or build_sim_model(cfg)
        self.physics = _make_physics(backend, self.sim, num_envs, cfg.decimation, nthread)
        g1 = self.sim.g1
        if generator is None and variant.use_cmg:
            raise ValueError(f"variant {variant.name} needs a CMG checkpoint")
        self.cmg = (
            CMGRuntime(generator, num_envs, device=dev, seed=seed)
            if generator is not None
            else None
        )
        standing = (
            generator.standing.float()
            if generator is not None
            else torch.as_tensor(
                np.r_[g1.default_qpos("default")[7:], np.zeros(NUM_JOINTS)]
            ).float()
        )

        def f32(values: Any) -> torch.Tensor:
            return torch.as_tensor(values, dtype=torch.float32, device=dev)

        self.q_default = f32(g1.default_qpos("default")[7:])
        self.lower = f32(g1.lower)
        self.upper = f32(g1.upper)
        self.action_scale = f32(self.sim.actuation.action_scale)
        self.balance = BalanceGains.from_dict(cfg.raw.get("balance")) if variant.balance else None
        self.assist = AssistConfig.from_dict(cfg.sim.get("assist"))
        # Set by the trainer from the assist's schedule; 0 (no assist) for every other user.
        self.assist_scale = 0.0
        self._assist_applied = False
        self.reward_spec = self._reward_spec()
        self.reward_dt = self.control_dt if cfg.rewards.get("dt_scale", False) else 1.0
        self.command_schedule = None
        self.totals = {"reward": 0.0, "steps": 0}  # running sums the trainer reads and clears
        self.commands = CommandSampler(
            cfg.sim["commands"], num_envs, self.control_dt, self.gen, device=dev
        )
        self.curriculum = CommandCurriculum(
            CurriculumConfig.from_dict(cfg.sim["commands"].get("curriculum")),
            num_envs,
            self.control_dt,
        )
        self.commands.level = self.curriculum.level
        episode = cfg.sim["episode"]
        self._spawn_margin = float(episode["spawn_height_margin"])
        self.min_height = float(episode["min_base_height"])
        self.min_up = float(np.cos(np.deg2rad(episode["max_tilt_deg"])))
        self._spawn_data = mujoco.MjData(self.sim.model)
        # Without the prior the robot starts in the default pose (the CMG still runs from its
        # standing frame, only for the reference that E_qpos is measured against).
        robot_start = (
            standing
            if variant.use_cmg
            else torch.as_tensor(
                np.r_[g1.default_qpos("default")[7:], np.zeros(NUM_JOINTS)]
            ).float()
        )
        self.start_qpos, self.start_qvel = self._standing_state(robot_start)
        self.start_motion = standing.to(dev)
        self.gait_start = GaitStartConfig.from_dict(episode.get("gait_start"))
        self.gait_bank = (
            GaitBank.build(
                generator,
                self.commands.lo,
                self.commands.hi,
                self.gait_start,
                self.control_dt,
                seed=seed,
            )
            if generator is not None and variant.use_cmg and self.gait_start.fraction > 0
            else None
        )
        # buffers
        n = num_envs
        self.action = torch.zeros((n, NUM_JOINTS), device=dev)
        self.action_prev = torch.zeros((n, NUM_JOINTS), device=dev)
        self.action_prev2 = torch.zeros((n, NUM_JOINTS), device=dev)
        self.target = torch.zeros((n, NUM_JOINTS), device=dev)
        self.qd_prev = torch.zeros((n, NUM_JOINTS), device=dev)
        self.ref = torch.zeros((n, MOTION_DIM), device=dev)
        self.prior_feedback = variant.prior_feedback
        self.prior_speed = torch.zeros((n, 3), device=dev)  # low-passed (vx, vy, ωz) for the prior
        self.episode_sums: dict[str, torch.Tensor] = {}
        self.episode_return = torch.zeros(n, device=dev)
        self.finished: list[dict] = []  # per finished episode: return, length, fell
        self.params = {
            name: torch.zeros(n, dtype=torch.long if name == "delay_substeps" else torch.float32)
            for name in PhysicsParams.__dataclass_fields__
        }
        self.reset_all()

    # -- setup ----------------------------------------------------------------------------------
    def _reward_spec(self) -> RewardSpec:
        rewards = self.sim_cfg.rewards
        dev = match_joints(self.sim.g1.joint_names, self.sim_cfg.sim["joint_deviation"]["joints"])
        spec = reward_spec_from_config(
            rewards,
            self.sim_cfg.sim["feet"]["force_threshold"],
            self.sim.g1.lower,
            self.sim.g1.upper,
            self.q_default,
            dev,
        )
        weights = dict(spec.weights)
        if not self.variant.use_cmg:
            weights["qpos"] = weights["qvel"] = 0.0
        for name, w in self.variant.reward_weights.items():
            if name not in weights:
                raise KeyError(f"variant {self.variant.name}: unknown reward term {name!r}")
            weights[name] = float(w)
        tensors = {
            k: v.to(self.dev) for k, v in spec.__dict__.items() if isinstance(v, torch.Tensor)
        }
        return RewardSpec(**{**spec.__dict__, **tensors, "weights": weights})

    def _spawn_height(self, q: np.ndarray) -> float:
        """Base height putting the lowest foot ``spawn_height_margin`` above the floor, upright."""
        m = self.sim.model
        d = self._spawn_data
        d.qpos[:] = 0.0
        d.qpos[2], d.qpos[3] = 0.8, 1.0
        d.qpos[self.sim.qpos_adr] = q
        mujoco.mj_kinematics(m, d)
        low = lowest_foot_point(m, d, self.sim.foot_geoms)
        return 0.8 - low + self._spawn_margin

    def _standing_state(self, motion: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """The reset state: the prior's standing frame, feet just touching the floor."""
        m = self.sim.model
        qpos = np.zeros(m.nq)
        qpos[3] = 1.0
        qpos[self.sim.qpos_adr] = motion[:NUM_JOINTS].double().numpy()
        qpos[2] = self._spawn_height(qpos[self.sim.qpos_adr])
        qvel = np.zeros(m.nv)
        return qpos, qvel

    def _start_states(self, ids: torch.Tensor) -> tuple[np.ndarray, np.ndarray, torch.Tensor]:
        """Reset states of ``ids`` (commands already drawn): standing, or with probability
        ``gait_start.fraction`` during training, a frame of the prior's gait for the command with
        the commanded base velocity. Returns qpos (k, nq), qvel (k, nv), CMG frames (k, 58)."""
        k = len(ids)
        qpos = np.repeat(self.start_qpos[None], k, 0)
        qvel = np.repeat(self.start_qvel[None], k, 0)
        motion = self.start_motion.expand(k, MOTION_DIM).clone()
        if self.gait_bank is None or self.command_schedule is not None:
            return qpos, qvel, motion
        pick = torch.rand(k, generator=self.gen) < self.gait_start.fraction
        if not bool(pick.any()):
            return qpos, qvel, motion
        cmd = self.commands.command[ids].cpu()[pick]
        frames = self.gait_bank.sample(cmd, self.gen)
        rows = pick.numpy()
        q = frames[:, :NUM_JOINTS].double().numpy()
        qpos[np.ix_(rows.nonzero()[0], self.sim.qpos_adr)] = q
        qpos[rows, 2] = [self._spawn_height(qi) for qi in q]
        qvel[rows, 0:2] = cmd[:, :2].double().numpy()  # heading = world x at reset
        qvel[rows, 5] = cmd[:, 2].double().numpy()
        qvel[rows, 6:] = frames[:, NUM_JOINTS:].double().numpy()
        motion[pick.to(motion.device)] = frames.to(motion.device)
        return qpos, qvel, motion

    # -- VecEnv ---------------------------------------------------------------------------------
    def get_observations(self) -> TensorDict:
        return self._obs

    def set_command_schedule(self, schedule) -> None:
        """Fixed commands for evaluation: ``schedule(steps (N,)) -> (N, 3)`` replaces the random
        redraws (None restores them); takes effect from the next reset."""
        self.command_schedule = schedule

    def _next_commands(self) -> None:
        if self.command_schedule is None:
            self.commands.tick()
        else:
            cmd = self.command_schedule(self.episode_length_buf)
            # A copy: resets draw into the sampler's tensor in place, and a schedule may return
            # one constant table, which those draws would otherwise overwrite.
            self.commands.command = cmd.to(self.dev, torch.float32, copy=True)

    def reset_all(self) -> None:
        ids = torch.arange(self.num_envs)
        self._reset(ids)
        if self.command_schedule is not None:
            self._next_commands()
        self._state = self.physics.read(self.dev)
        if self.prior_feedback.enabled:
            self.prior_speed = _measured_speed(_kinematics(self._state))
        self._advance_reference(ids_reset=ids)
        self._obs = self._observe(self._state)

    def _reset(self, ids: torch.Tensor) -> None:
        if len(ids) == 0:
            return
        k = len(ids)
        params = sample_params(
            self.sim_cfg.randomization,
            k,
            self.sim.nominal_mass,
            self.sim_cfg.physics_dt,
            self.gen,
            float(self.sim.model.geom_friction[self.sim.floor_geom, 0]),
        )
        idx = ids.cpu().numpy()
        self.physics.set_params(idx, params)
        for name in self.params:  # kept on the CPU with the generator that drew them
            self.params[name][idx] = getattr(params, name).to(self.params[name].dtype)
        self.commands.draw(ids)
        qpos, qvel, motion = self._start_states(ids)
        self.physics.set_state(idx, qpos, qvel)
        if self.cmg is not None:
            self.cmg.reset(ids, motion)
        q0 = torch.as_tensor(qpos[:, self.sim.qpos_adr], dtype=torch.float32, device=self.dev)
        self.target[ids] = q0
        self.action[ids] = 0.0
        self.action_prev[ids] = 0.0
        self.action_prev2[ids] = 0.0
        self.qd_prev[ids] = 0.0
        self.episode_length_buf[ids] = 0
        self.episode_return[ids] = 0.0
        for v in self.episode_sums.values():
            v[ids] = 0.0

    def _advance_reference(self, ids_reset: torch.Tensor | None = None) -> None:
        """The CMG's next frame under the current command: the reference of the next action."""
        if self.cmg is None:
            rest = torch.cat([self.q_default, torch.zeros_like(self.q_default)])
            self.ref[:] = rest.expand(self.num_envs, MOTION_DIM)
            return
        command = self.commands.command
        if self.prior_feedback.enabled:
            command = self.prior_feedback.command(command, self.prior_speed)
        self.prior_command = command  # what the generator was conditioned on
        self.ref = self.cmg.step(command).clone()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        a = actions.detach().to(self.dev, torch.float32).clamp(-ACTION_CLIP, ACTION_CLIP)
        q_ref, qd_ref = self.ref[:, :NUM_JOINTS], self.ref[:, NUM_JOINTS:]
        base = q_ref if self.variant.residual else self.q_default.expand_as(a)
        if self.balance is not None:
            s = self._state  # the state the policy observed
            base = base + state_feedback(
                self.balance, s.qpos, s.qvel, s.foot_contact, self.commands.command
            )
        target = torch.clamp(base + self.action_scale * a, self.lower, self.upper)
        self._apply_assist()
        self.physics.step(target, self.target)
        self.target = target
        state = self.physics.read(self.dev)
        self.action_prev2, self.action_prev, self.action = self.action_prev, self.action, a
        self.episode_length_buf += 1

        kin = _kinematics(state)
        if self.prior_feedback.enabled:  # kept at zero for the paper's open-loop prior
            self.prior_speed = self.prior_feedback.filtered(
                self.prior_speed, _measured_speed(kin), self.control_dt
            )
        q, qd = state.qpos[:, 7:], state.qvel[:, 6:]
        qdd = (qd - self.qd_prev) / self.control_dt
        self.qd_prev = qd
        terminated = (state.qpos[:, 2] < self.min_height) | (-kin["gravity_b"][:, 2] < self.min_up)
        terminated |= ~torch.isfinite(state.qpos).all(-1)
        time_out = self.episode_length_buf >= self.max_episode_length
        terms = reward_terms(
            RewardInputs(
                q=q,
                qd=qd,
                qdd=qdd,
                q_ref=q_ref,
                qd_ref=qd_ref,
                v_xy=kin["v_heading"],
                wz=kin["wz"],
                command=self.commands.command,
                gravity_b=kin["gravity_b"],
                omega_b=kin["omega_b"],
                torque=state.joint_torque,
                action=a,
                action_prev=self.action_prev,
                action_prev2=self.action_prev2,
                terminated=terminated,
                foot_vel=state.foot_vel,
                foot_contact=state.foot_contact,
                foot_force=state.foot_force,
            ),
            self.reward_spec,
        )
        reward = total_reward(terms, self.reward_spec) * self.reward_dt
        reward = torch.nan_to_num(reward, nan=0.0, posinf=0.0, neginf=0.0)
        self.last_record = StepRecord(
            qpos=state.qpos,
            qvel=state.qvel,
            joint_torque=state.joint_torque,
            q_ref=q_ref.clone(),
            qd_ref=qd_ref.clone(),
            command=self.commands.command.clone(),
            velocity=torch.cat([kin["v_heading"], kin["wz"][:, None]], -1),
            action=a,
            joint_target=target,
            reward=reward,
            terms=terms,
            terminated=terminated,
            time_out=time_out & ~terminated,
        )
        dones = terminated | time_out
        if self.command_schedule is None and self.curriculum.record(terminated):
            self.commands.level = self.curriculum.level  # applies from the next draw
        extras = self._bookkeeping(terms, reward, dones, terminated)
        extras["time_outs"] = time_out & ~terminated
        done_ids = torch.nonzero(dones).flatten()
        self._reset(done_ids)
        self._next_commands()
        if len(done_ids):
            state = self.physics.read(self.dev)
            if self.prior_feedback.enabled:
                self.prior_speed[done_ids] = _measured_speed(_kinematics(state))[done_ids]
        self._advance_reference()
        self._state = state
        self._obs = self._observe(state)
        return self._obs, reward, dones, extras

    # -- helpers --------------------------------------------------------------------------------
    def _apply_assist(self) -> None:
        """The training assist's wrench from the observed state (zeroed once when it ends)."""
        if not self.assist.enabled or (self.assist_scale <= 0.0 and not self._assist_applied):
            return
        s = self._state
        wrench = assist_wrench(
            self.assist,
            max(0.0, float(self.assist_scale)),
            s.qpos[:, 3:7],
            s.qvel[:, 3:6],
            s.qvel[:, :3],
            self.commands.command,
            self.sim.nominal_mass,
        )
        self.physics.set_wrench(wrench)
        self._assist_applied = self.assist_scale > 0.0

    def _bookkeeping(self, terms, reward, dones, terminated) -> dict:
        for name, value in terms.items():
            if name not in self.episode_sums:
                self.episode_sums[name] = torch.zeros(self.num_envs, device=self.dev)
            self.episode_sums[name] += self.reward_spec.weights[name] * value * self.reward_dt
        self.episode_return += reward
        self.totals["reward"] += float(reward.sum())
        self.totals["steps"] += self.num_envs
        log: dict[str, torch.Tensor] = {}
        ids = torch.nonzero(dones).flatten()
        if len(ids):
            seconds = self.episode_length_buf[ids].float() * self.control_dt
            for name, value in self.episode_sums.items():
                log[f"Episode_Reward/{name}"] = (value[ids] / seconds).mean()
            log["Episode_Termination/fell"] = terminated[ids].float().mean()
            log["Curriculum/command_level"] = torch.tensor(self.curriculum.level)
            for i in ids.tolist():
                self.finished.append(
                    {
                        "return": float(self.episode_return[i]),
                        "length": int(self.episode_length_buf[i]),
                        "fell": bool(terminated[i]),
                    }
                )
        return {"log": log}

    def _observe(self, state) -> TensorDict:
        kin = _kinematics(state)
        x = ObservationInputs(
            omega_b=kin["omega_b"],
            gravity_b=kin["gravity_b"],
            command=self.commands.command,
            q=state.qpos[:, 7:],
            qd=state.qvel[:, 6:],
            last_action=self.action,
            v_b=kin["v_b"],
            q_ref=self.ref[:, :NUM_JOINTS],
            qd_ref=self.ref[:, NUM_JOINTS:],
        )
        actor = actor_observation(x, self.q_default, self.variant.actor_reference)
        asym = self.variant.asymmetric
        if asym and not self.variant.use_cmg:
            critic = torch.cat([actor, kin["v_b"]], -1)  # no prior to show the critic
        else:
            critic = critic_observation(x, self.q_default, actor, asym)
        obs = TensorDict({"actor": actor, "critic": critic}, batch_size=[self.num_envs])
        return obs.to(self.device)

    def reward_spec_active(self) -> list[str]:
        """The reward terms this variant computes (non-zero weights)."""
        return [k for k, w in self.reward_spec.weights.items() if w != 0.0]

    # -- exact resume -----------------------------------------------------------------------
    _BUFFERS = (
        "action",
        "action_prev",
        "action_prev2",
        "target",
        "qd_prev",
        "ref",
        "episode_length_buf",
        "episode_return",
        "prior_speed",
    )

    def state_dict(self) -> dict:
        """Everything the next step depends on, as tensors (``torch.load(weights_only=True)``)."""
        out = {name: getattr(self, name).clone() for name in self._BUFFERS}
        out["episode_sums"] = {k: v.clone() for k, v in self.episode_sums.items()}
        out["params"] = {k: v.clone() for k, v in self.params.items()}
        out["physics"] = torch.as_tensor(self.physics.get_state())
        out["command"] = self.commands.command.clone()
        out["countdown"] = self.commands.countdown.clone()
        out["rng"] = self.gen.get_state()
        out["curriculum"] = self.curriculum.state_dict()
        out["obs_actor"] = self._obs["actor"].clone()
        out["obs_critic"] = self._obs["critic"].clone()
        # The state the policy last observed: the balance feedback and the assist act on it.
        out["observed"] = {k: v.clone() for k, v in vars(self._state).items()}
        if self.cmg is not None:
            out["cmg_motion"] = self.cmg.motion.clone()
            out["cmg_z"] = self.cmg._z.clone()
            out["cmg_rng"] = self.cmg.generator.get_state()
        return out

    def load_state_dict(self, state: dict) -> None:
        dev = self.dev
        for name in self._BUFFERS:
            if name in state:  # states saved before a buffer existed keep its fresh value
                setattr(self, name, state[name].to(dev).clone())
        self.episode_sums = {k: v.to(dev).clone() for k, v in state["episode_sums"].items()}
        self.params = {k: v.clone() for k, v in state["params"].items()}
        ids = np.arange(self.num_envs)
        self.physics.set_params(ids, PhysicsParams(**self.params))
        self.physics.restore_state(state["physics"].cpu().numpy())
        self.commands.command = state["command"].to(dev).clone()
        self.commands.countdown = state["countdown"].to(dev).clone()
        self.gen.set_state(state["rng"])
        self.curriculum.load_state_dict(state["curriculum"])
        self.commands.level = self.curriculum.level
        if self.cmg is not None:
            self.cmg.motion = state["cmg_motion"].to(dev).clone()
            self.cmg._z = state["cmg_z"].to(dev).clone()
            self.cmg.generator.set_state(state["cmg_rng"])
        self._obs = TensorDict(
            {"actor": state["obs_actor"].to(dev), "critic": state["obs_critic"].to(dev)},
            batch_size=[self.num_envs],
        ).to(self.device)
        if "observed" in state:  # older checkpoints: the state read back from the physics
            self._state = PhysicsState(**{k: v.to(dev) for k, v in state["observed"].items()})
        else:
            self._state = self.physics.read(self.dev)
        self._assist_applied = self.assist.enabled

    def close(self) -> None:
        self.physics.close()


def _measured_speed(kin: dict[str, torch.Tensor]) -> torch.Tensor:
    """(N, 3) heading-frame (vx, vy, ωz), the command's axes."""
    return torch.cat([kin["v_heading"][:, :2], kin["wz"][:, None]], -1)


def _kinematics(state) -> dict[str, torch.Tensor]:
    quat = state.qpos[:, 3:7]
    heading = frames.yaw(quat)
    v_world = state.qvel[:, :3]
    omega_b = state.qvel[:, 3:6]
    gravity_b = frames.projected_gravity(quat)
    # world z angular rate from the body rate: ω_world = R ω_b; its z row is -g_b · ω_b
    wz = -(gravity_b * omega_b).sum(-1)
    return {
        "gravity_b": gravity_b,
        "omega_b": omega_b,
        "v_b": frames.rotate_inverse(quat, v_world),
        "v_heading": frames.to_heading(v_world, heading),
        "wz": wz,
    }


def _make_physics(backend: str, sim: SimModel, num_envs: int, decimation: int, nthread):
    if backend == "cpu":
        from runlab.sim.physics_cpu import CpuPhysics

        return CpuPhysics(sim, num_envs, decimation, nthread)
    if backend.startswith("warp"):
        from runlab.sim.physics_warp import WarpPhysics

        device = backend.partition(":")[2] or "cpu"
        return WarpPhysics(sim, num_envs, decimation, nthread, device=device)
    raise ValueError(f"unknown physics backend {backend!r} (cpu, warp, warp:cuda)")
