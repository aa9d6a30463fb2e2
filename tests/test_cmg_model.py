"""The CMG's mixture-of-experts layers, the model and the CVAE baseline."""

from __future__ import annotations

import torch

from runlab.models.baseline_vae import ConditionalVAE
from runlab.models.cmg import CMG
from runlab.models.config import BaselineConfig, CMGModelConfig
from runlab.models.moe import MoELinear


def test_output_blending_equals_weight_blending():
    torch.manual_seed(0)
    layer = MoELinear(5, 19, 23).double()
    x = torch.randn(64, 19, dtype=torch.float64)
    gate = torch.softmax(torch.randn(64, 5, dtype=torch.float64), dim=-1)
    out = layer(x, gate)
    ref = layer.forward_weight_blend(x, gate)
    assert out.shape == (64, 23)
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)


def test_one_hot_gate_selects_one_expert():
    torch.manual_seed(1)
    layer = MoELinear(3, 4, 2)
    x = torch.randn(8, 4)
    gate = torch.zeros(8, 3)
    gate[:, 2] = 1.0
    torch.testing.assert_close(layer(x, gate), x @ layer.weight[2] + layer.bias[2])


def test_cmg_shapes_and_gate_is_a_distribution():
    model = CMG(CMGModelConfig(hidden=32, experts=3, gate_hidden=16))
    m, c = torch.randn(10, 58), torch.rand(10, 3) * 2 - 1
    out = model(m, c)
    assert out.shape == (10, 58)
    g = model.gating(m, c)
    torch.testing.assert_close(g.sum(-1), torch.ones(10))
    assert (g > 0).all()
    assert len(model.layers) == 3


def test_cmg_depends_on_the_command():
    model = CMG(CMGModelConfig(hidden=32, experts=3, gate_hidden=16))
    m = torch.randn(4, 58)
    a = model(m, torch.full((4, 3), -1.0))
    b = model(m, torch.full((4, 3), 1.0))
    assert not torch.allclose(a, b)


def test_baseline_vae_step_train_and_prior_sampling():
    model = ConditionalVAE(BaselineConfig(hidden=32, latent=4))
    m, c, t = torch.randn(6, 58), torch.zeros(6, 3), torch.randn(6, 58)
    pred, kl = model.step_train(m, c, t, torch.Generator().manual_seed(0))
    assert pred.shape == (6, 58) and kl.item() >= 0
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    torch.testing.assert_close(model.step(m, c, g1), model.step(m, c, g2))
