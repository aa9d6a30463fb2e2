"""Deterministic episodes of a policy in the environment: the arrays evaluation works on.

Every environment runs one episode from reset under its command schedule; steps after its first
fall are masked out (the environment restarts it, but that second episode is not recorded).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from rich.progress import Progress

from runlab.sim.env import G1Env

ActFn = Callable[[object], torch.Tensor]


@dataclass
class Episodes:
    """(N, T, ...) arrays; ``valid[i, t]`` is False after environment i's episode ended."""

    valid: np.ndarray
    fell: np.ndarray  # (N,)
    arrays: dict[str, np.ndarray]
    terms: dict[str, np.ndarray]
    fps: float

    @property
    def lengths(self) -> np.ndarray:
        return self.valid.sum(1)

    def returns(self) -> np.ndarray:
        return (self.arrays["reward"] * self.valid).sum(1)


_FIELDS = (
    "qpos", "qvel", "joint_torque", "q_ref", "qd_ref", "command", "velocity", "action",
    "joint_target", "reward",
)  # fmt: skip


def policy_act_fn(policy: torch.nn.Module) -> ActFn:
    """Deterministic actions from an rsl_rl model, its recurrent state reset first."""
    policy.eval()
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset()

    def act(obs) -> torch.Tensor:
        with torch.inference_mode():
            return policy(obs)

    return act


def run_episodes(
    env: G1Env,
    act: ActFn,
    steps: int,
    keep_observations: bool = False,
    progress: Progress | None = None,
    label: str = "episodes",
) -> Episodes:
    env.reset_all()
    n = env.num_envs
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    valid = np.zeros((n, steps), dtype=bool)
    rec: dict[str, list[np.ndarray]] = {k: [] for k in _FIELDS}
    if keep_observations:
        rec["actor_obs"], rec["critic_obs"] = [], []
    terms: dict[str, list[np.ndarray]] = {}
    task = progress.add_task(label, total=steps) if progress else None
    obs = env.get_observations()
    for t in range(steps):
        if keep_observations:
            rec["actor_obs"].append(obs["actor"].cpu().numpy())
            rec["critic_obs"].append(obs["critic"].cpu().numpy())
        obs, _, dones, _ = env.step(act(obs))
        r = env.last_record
        valid[:, t] = alive
        for k in _FIELDS:
            rec[k].append(getattr(r, k).cpu().numpy())
        for k, v in r.terms.items():
            terms.setdefault(k, []).append(v.cpu().numpy())
        ended = dones.cpu().numpy().astype(bool) & alive
        fell |= ended & r.terminated.cpu().numpy().astype(bool)
        alive &= ~ended
        if progress is not None and task is not None:
            progress.advance(task)
        if not alive.any():
            valid = valid[:, : t + 1]
            break
    if progress is not None and task is not None:
        progress.remove_task(task)
    arrays = {k: np.stack(v, 1) for k, v in rec.items()}
    return Episodes(
        valid, fell, arrays, {k: np.stack(v, 1) for k, v in terms.items()}, 1 / env.control_dt
    )
