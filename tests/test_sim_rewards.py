"""Each reward term against a value computed by hand, and the weighting/ablation plumbing."""

from __future__ import annotations

import math

import pytest
import torch

from runlab.sim import rewards as R


def t(*rows):
    return torch.tensor(rows, dtype=torch.float32)


def test_tracking_terms_match_hand_values():
    q, q_ref = t([0.1, -0.2]), t([0.0, 0.0])
    # ‖q − q_ref‖² = 0.01 + 0.04 = 0.05
    assert R.qpos_tracking(q, q_ref, 0.6).item() == pytest.approx(math.exp(-0.6 * 0.05))
    assert R.qvel_tracking(t([1.0, 2.0]), t([0.0, 1.0]), 0.5).item() == pytest.approx(
        math.exp(-1.0)
    )
    v, c = t([1.0, 0.1]), t([1.5, -0.1])
    assert R.lin_vel_tracking(v, c, 2.0).item() == pytest.approx(math.exp(-2 * (0.25 + 0.04)))
    assert R.ang_vel_tracking(
        torch.tensor([0.2]), torch.tensor([0.5]), 1.0
    ).item() == pytest.approx(math.exp(-0.09))


def test_regularisation_terms_match_hand_values():
    dead = torch.tensor([False, True])
    assert R.alive(dead).tolist() == [1.0, 0.0]
    assert R.termination(dead).tolist() == [0.0, 1.0]
    assert R.orientation(t([0.1, 0.2, -0.97])).item() == pytest.approx(0.05)
    assert R.ang_vel_xy(t([1.0, -2.0, 5.0])).item() == pytest.approx(5.0)
    assert R.energy(t([2.0, -3.0]), t([0.5, 1.0])).item() == pytest.approx(1.0 + 3.0)
    a, a1, a2 = t([1.0, 0.0]), t([0.5, 0.5]), t([0.0, 0.0])
    assert R.action_rate(a, a1).item() == pytest.approx(0.25 + 0.25)
    # a − 2a1 + a2 = (0, −1)
    assert R.action_smoothness(a, a1, a2).item() == pytest.approx(1.0)
    assert R.joint_acc(t([100.0, -200.0])).item() == pytest.approx(50_000.0)
    lo, hi = torch.tensor([-1.0, -1.0, -1.0]), torch.tensor([1.0, 1.0, 1.0])
    assert R.joint_limits(t([-1.5, 0.0, 1.2]), lo, hi).item() == 2.0
    dev = R.joint_deviation(t([0.3, -0.2, 9.0]), torch.zeros(3), torch.tensor([0, 1]))
    assert dev.item() == pytest.approx(0.5)


def test_feet_terms_count_only_contact_and_excess_force():
    vel = torch.tensor([[[0.3, 0.4, 5.0], [1.0, 0.0, 0.0]]])  # vertical speed is not sliding
    contact = torch.tensor([[True, False]])
    assert R.feet_slide(vel, contact).item() == pytest.approx(0.5)
    force = torch.tensor([[[0.0, 0.0, 600.0], [30.0, 40.0, 0.0]]])
    assert R.feet_force(force, 500.0).item() == pytest.approx(100.0)


def _inputs(n: int = 2) -> R.RewardInputs:
    z = torch.zeros((n, 29))
    return R.RewardInputs(
        q=z,
        qd=z,
        qdd=z,
        q_ref=z,
        qd_ref=z,
        v_xy=torch.zeros((n, 2)),
        wz=torch.zeros(n),
        command=torch.zeros((n, 3)),
        gravity_b=torch.tensor([[0, 0, -1.0]] * n),
        omega_b=torch.zeros((n, 3)),
        torque=z,
        action=z,
        action_prev=z,
        action_prev2=z,
        terminated=torch.zeros(n, dtype=torch.bool),
        foot_vel=torch.zeros((n, 2, 3)),
        foot_contact=torch.zeros((n, 2), dtype=torch.bool),
        foot_force=torch.zeros((n, 2, 3)),
    )


def _spec(**weights) -> R.RewardSpec:
    from runlab.config import load_toml

    cfg = load_toml("sim/rewards.toml")
    spec = R.reward_spec_from_config(
        cfg, 500.0, -torch.ones(29), torch.ones(29), torch.zeros(29), torch.tensor([0])
    )
    return R.RewardSpec(**{**spec.__dict__, "weights": {**spec.weights, **weights}})


def test_perfect_tracking_standing_still_earns_every_positive_weight():
    spec = _spec()
    terms = R.reward_terms(_inputs(), spec)
    total = R.total_reward(terms, spec)
    # exp(0) for qpos, qvel, lin_vel, ang_vel, plus alive; every penalty is exactly zero
    assert total.tolist() == pytest.approx([1.0 + 0.2 + 2.0 + 0.5 + 1.0] * 2)


def test_zero_weight_drops_the_term_and_unknown_terms_are_refused():
    spec = _spec(qpos=0.0, lin_vel=0.0)
    terms = R.reward_terms(_inputs(), spec)
    assert "qpos" not in terms and "lin_vel" not in terms and "qvel" in terms
    with pytest.raises(KeyError, match="bogus"):
        R.reward_terms(_inputs(), _spec(bogus=1.0))
