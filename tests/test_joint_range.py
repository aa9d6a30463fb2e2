"""The generators' joint-range bound: generated joint positions stay where the data lives."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from runlab.models.baseline_vae import ConditionalVAE
from runlab.models.checkpoint import Generator, load_generator
from runlab.models.cmg import CMG
from runlab.models.config import BaselineConfig, CMGModelConfig
from runlab.models.joint_range import UNBOUNDED, JointRangeBound, z_bounds
from runlab.models.normalization import Normalizer
from runlab.models.rollout import rollout
from runlab.robot import load_g1


def test_bound_clamps_only_outside_and_rejects_bad_ranges():
    b = JointRangeBound(4)
    x = torch.tensor([[-3.0, 0.5, 9.0, -1e9]])
    assert torch.equal(b(x)[0, :3], x[0, :3])  # unbounded by default (finite 1e6 sentinel)
    b.set_range(torch.tensor([-1.0, -1.0, -1.0, -1e12]), torch.tensor([1.0, 1.0, 1.0, 1e12]))
    np.testing.assert_array_equal(b(x).numpy(), [[-1.0, 0.5, 1.0, -UNBOUNDED]])
    with pytest.raises(ValueError, match="above its upper"):
        b.set_range(torch.ones(4), torch.zeros(4))
    with pytest.raises(ValueError, match=r"\(4,\)"):
        b.set_range(torch.zeros(3), torch.ones(3))


def _bounded_generator(kind: str) -> Generator:
    g1 = load_g1()
    torch.manual_seed(0)
    model = (
        CMG(CMGModelConfig(hidden=32, experts=3, gate_hidden=16, joint_range=True))
        if kind == "cmg"
        else ConditionalVAE(BaselineConfig(hidden=32, latent=4, joint_range=True))
    )
    rng = np.random.default_rng(0)
    q = rng.uniform(g1.lower, g1.upper, (400, 29)) * 0.3
    norm = Normalizer.fit(np.c_[q, rng.normal(0, 1, (400, 29))], rng.uniform(0, 2.5, (400, 3)))
    low, high = z_bounds(
        torch.as_tensor(g1.lower, dtype=torch.float32),
        torch.as_tensor(g1.upper, dtype=torch.float32),
        norm.mean.float(),
        norm.std.float(),
    )
    model.bound.set_range(low, high)
    with torch.no_grad():  # blow the output layer up so that the raw prediction leaves the range
        for p in model.parameters():
            p.mul_(20.0)
    return Generator(model.eval(), norm, torch.zeros(58), {"store_version": 0})


@pytest.mark.parametrize("kind", ["cmg", "baseline"])
def test_rollouts_stay_in_the_joint_range_and_survive_save_load_and_onnx(tmp_path, kind):
    from runlab.models.export import export_onnx

    g1 = load_g1()
    gen = _bounded_generator(kind)
    cmd = np.tile([[1.0, 0.2, -0.3]], (2, 40, 1))
    traj = rollout(gen, np.zeros((2, 58)), cmd)
    q = traj[:, 1:, :29]
    assert (q >= g1.lower - 1e-5).all() and (q <= g1.upper + 1e-5).all()
    on_bound = (q <= g1.lower + 1e-4) | (q >= g1.upper - 1e-4)
    assert on_bound.any()  # the test is only meaningful if the bound was needed
    assert np.abs(traj[:, 1:, 29:]).max() > 0  # velocities are not bounded to zero
    gen.save(tmp_path / "g.pt")
    again = rollout(load_generator(tmp_path / "g.pt"), np.zeros((2, 58)), cmd)
    np.testing.assert_array_equal(again, traj)
    info = export_onnx(tmp_path / "g.pt", tmp_path / "g.onnx")
    assert info["max_abs_diff"] < 1e-3 * max(1.0, float(np.abs(traj).max()))


def test_without_the_switch_a_model_has_no_bound():
    assert CMG(CMGModelConfig(hidden=8, experts=2, gate_hidden=8)).bound is None
    assert ConditionalVAE(BaselineConfig(hidden=8, latent=2)).bound is None
