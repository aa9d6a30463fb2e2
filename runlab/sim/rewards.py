"""The RuN reward terms as pure functions of batched tensors.

Each function returns the unweighted term (N,); ``reward_terms`` evaluates the ones with a non-zero
weight and the environment sums weight·term. Kept free of simulator state so each term can be
checked against a hand computation and shared by every physics backend.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


def qpos_tracking(q: torch.Tensor, q_ref: torch.Tensor, sigma: float) -> torch.Tensor:
    return torch.exp(-sigma * (q - q_ref).square().sum(-1))


def qvel_tracking(qd: torch.Tensor, qd_ref: torch.Tensor, sigma: float) -> torch.Tensor:
    return torch.exp(-sigma * (qd - qd_ref).square().sum(-1))


def lin_vel_tracking(v_xy: torch.Tensor, c_xy: torch.Tensor, sigma: float) -> torch.Tensor:
    return torch.exp(-sigma * (v_xy - c_xy).square().sum(-1))


def ang_vel_tracking(wz: torch.Tensor, c_wz: torch.Tensor, sigma: float) -> torch.Tensor:
    return torch.exp(-sigma * (wz - c_wz).square())


def alive(terminated: torch.Tensor) -> torch.Tensor:
    return (~terminated).float()


def termination(terminated: torch.Tensor) -> torch.Tensor:
    return terminated.float()


def orientation(gravity_b: torch.Tensor) -> torch.Tensor:
    return gravity_b[:, :2].square().sum(-1)


def ang_vel_xy(omega_b: torch.Tensor) -> torch.Tensor:
    return omega_b[:, :2].square().sum(-1)


def energy(torque: torch.Tensor, qd: torch.Tensor) -> torch.Tensor:
    return (torque * qd).abs().sum(-1)


def action_rate(a: torch.Tensor, a_prev: torch.Tensor) -> torch.Tensor:
    return (a - a_prev).square().sum(-1)


def action_smoothness(a: torch.Tensor, a_prev: torch.Tensor, a_prev2: torch.Tensor) -> torch.Tensor:
    return (a - 2.0 * a_prev + a_prev2).square().sum(-1)


def joint_acc(qdd: torch.Tensor) -> torch.Tensor:
    return qdd.square().sum(-1)


def joint_limits(
    q: torch.Tensor, soft_lower: torch.Tensor, soft_upper: torch.Tensor
) -> torch.Tensor:
    return ((q < soft_lower) | (q > soft_upper)).float().sum(-1)


def joint_deviation(q: torch.Tensor, q_default: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    return (q[:, joints] - q_default[joints]).abs().sum(-1)


def feet_slide(foot_vel: torch.Tensor, contact: torch.Tensor) -> torch.Tensor:
    """Planar sole speed while in contact (N, 2, 3), (N, 2): sliding, not lifting, is penalised."""
    return (foot_vel[..., :2].norm(dim=-1) * contact.float()).sum(-1)


def feet_force(foot_force: torch.Tensor, threshold: float) -> torch.Tensor:
    return (foot_force.norm(dim=-1) - threshold).clamp(min=0.0).sum(-1)


@dataclass
class RewardInputs:
    """Everything the terms read at one control step (N environments)."""

    q: torch.Tensor
    qd: torch.Tensor
    qdd: torch.Tensor
    q_ref: torch.Tensor
    qd_ref: torch.Tensor
    v_xy: torch.Tensor  # heading frame
    wz: torch.Tensor
    command: torch.Tensor  # (N, 3)
    gravity_b: torch.Tensor
    omega_b: torch.Tensor
    torque: torch.Tensor
    action: torch.Tensor
    action_prev: torch.Tensor
    action_prev2: torch.Tensor
    terminated: torch.Tensor
    foot_vel: torch.Tensor
    foot_contact: torch.Tensor
    foot_force: torch.Tensor


@dataclass(frozen=True)
class RewardSpec:
    """Weights and constants from ``assets/sim/rewards.toml`` (after variant overrides)."""

    weights: dict[str, float]
    sigmas: dict[str, float]
    soft_lower: torch.Tensor
    soft_upper: torch.Tensor
    q_default: torch.Tensor
    deviation_joints: torch.Tensor
    force_threshold: float


def reward_spec_from_config(
    rewards: dict, force_threshold: float, lower, upper, q_default, deviation_joints
) -> RewardSpec:
    weights: dict[str, float] = {}
    sigmas: dict[str, float] = {}
    for section in ("imitation", "task"):
        for name, row in rewards[section].items():
            weights[name] = float(row["weight"])
            sigmas[name] = float(row["sigma"])
    weights.update({k: float(v) for k, v in rewards["regularization"].items()})
    # (rewards["dt_scale"] is applied by the environment, which knows the control step)
    lo = torch.as_tensor(lower, dtype=torch.float32)
    hi = torch.as_tensor(upper, dtype=torch.float32)
    mid, half = (lo + hi) / 2, (hi - lo) / 2 * float(rewards["limits"]["soft_fraction"])
    return RewardSpec(
        weights=weights,
        sigmas=sigmas,
        soft_lower=mid - half,
        soft_upper=mid + half,
        q_default=torch.as_tensor(q_default, dtype=torch.float32),
        deviation_joints=torch.as_tensor(deviation_joints, dtype=torch.long),
        force_threshold=float(force_threshold),
    )


def reward_terms(x: RewardInputs, spec: RewardSpec) -> dict[str, torch.Tensor]:
    """Unweighted terms, only those whose weight is non-zero (an ablation costs nothing)."""
    s = spec.sigmas
    table = {
        "qpos": lambda: qpos_tracking(x.q, x.q_ref, s["qpos"]),
        "qvel": lambda: qvel_tracking(x.qd, x.qd_ref, s["qvel"]),
        "lin_vel": lambda: lin_vel_tracking(x.v_xy, x.command[:, :2], s["lin_vel"]),
        "ang_vel": lambda: ang_vel_tracking(x.wz, x.command[:, 2], s["ang_vel"]),
        "alive": lambda: alive(x.terminated),
        "termination": lambda: termination(x.terminated),
        "orientation": lambda: orientation(x.gravity_b),
        "ang_vel_xy": lambda: ang_vel_xy(x.omega_b),
        "energy": lambda: energy(x.torque, x.qd),
        "action_rate": lambda: action_rate(x.action, x.action_prev),
        "action_smoothness": lambda: action_smoothness(x.action, x.action_prev, x.action_prev2),
        "joint_acc": lambda: joint_acc(x.qdd),
        "joint_limits": lambda: joint_limits(x.q, spec.soft_lower, spec.soft_upper),
        "joint_deviation": lambda: joint_deviation(x.q, spec.q_default, spec.deviation_joints),
        "feet_slide": lambda: feet_slide(x.foot_vel, x.foot_contact),
        "feet_force": lambda: feet_force(x.foot_force, spec.force_threshold),
    }
    unknown = set(spec.weights) - set(table)
    if unknown:
        raise KeyError(f"reward weights name unknown terms: {sorted(unknown)}")
    return {name: table[name]() for name, w in spec.weights.items() if w != 0.0}


def total_reward(terms: dict[str, torch.Tensor], spec: RewardSpec) -> torch.Tensor:
    out = None
    for name, value in terms.items():
        part = spec.weights[name] * value
        out = part if out is None else out + part
    if out is None:
        raise ValueError("every reward weight is zero")
    return out
