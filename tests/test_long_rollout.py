"""The long free-rollout loss: it feeds predictions back and sees drift and dying gaits."""

from __future__ import annotations

import pytest
import torch

from runlab.config import ConfigError
from runlab.models.cmg import CMG
from runlab.models.config import CMGModelConfig, load_cmg_config
from runlab.models.long_rollout import free_rollout, tail_statistics_loss


def _gait(amplitude: float = 1.0, offset: float = 0.0, frames: int = 120) -> torch.Tensor:
    t = torch.arange(frames, dtype=torch.float32)[None, :, None] / 50.0
    phase = torch.linspace(0, 3, 58)[None, None, :]
    return offset + amplitude * torch.sin(2 * torch.pi * 1.8 * t + phase)


def test_free_rollout_feeds_its_own_predictions_back():
    torch.manual_seed(0)
    model = CMG(CMGModelConfig(hidden=16, experts=2, gate_hidden=8)).eval()
    start, cmd = torch.randn(3, 58), torch.rand(3, 5, 3)
    out = free_rollout(model, start, cmd)
    assert out.shape == (3, 5, 58)
    current = start
    for k in range(5):
        current = model.step(current, cmd[:, k])
        torch.testing.assert_close(out[:, k], current)


def test_gradient_reaches_the_model_through_the_whole_rollout():
    torch.manual_seed(0)
    model = CMG(CMGModelConfig(hidden=16, experts=2, gate_hidden=8))
    data = _gait(frames=12)[:3].expand(3, -1, -1)
    out = free_rollout(model, data[:, 0], torch.rand(3, 11, 3))
    tail_statistics_loss(out, data[:, 1:], tail=4).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())


def test_truncated_rollout_computes_the_same_motion_but_cuts_the_gradient():
    torch.manual_seed(0)
    model = CMG(CMGModelConfig(hidden=16, experts=2, gate_hidden=8))
    start = torch.randn(2, 58, requires_grad=True)
    cmd = torch.rand(2, 6, 3)
    full, cut = free_rollout(model, start, cmd), free_rollout(model, start, cmd, detach_every=3)
    torch.testing.assert_close(full, cut)
    (grad_full,) = torch.autograd.grad(full[:, -1].sum(), start)
    assert grad_full.abs().sum() > 0  # the last frame depends on the start ...
    (grad_cut,) = torch.autograd.grad(cut[:, -1].sum(), start, allow_unused=True, retain_graph=True)
    assert grad_cut is None or not grad_cut.any()  # ... but not through a chain cut in between
    (grad_first,) = torch.autograd.grad(cut[:, 2].sum(), start)  # within the first segment
    assert grad_first.abs().sum() > 0


def test_tail_statistics_are_phase_free_and_see_drift_and_decay():
    data = _gait()
    shifted_phase = _gait()[:, 13:].contiguous()  # same gait, another phase: about zero
    assert tail_statistics_loss(shifted_phase, data[:, 13:], 100) < 0.01
    assert tail_statistics_loss(data, data, 100) == 0
    drifted = tail_statistics_loss(_gait(offset=0.5), data, 100)
    dying = tail_statistics_loss(_gait(amplitude=0.3), data, 100)
    standing = tail_statistics_loss(torch.zeros_like(data), data, 100)
    assert drifted == pytest.approx(0.25, rel=1e-3)
    assert 0.1 < dying < standing  # std shrinks: the closer to standing still, the larger


def test_tolerance_ignores_small_differences_and_shrinks_large_ones():
    data = _gait()
    small = _gait(offset=0.1)  # within the dead zone: no loss, no gradient
    assert tail_statistics_loss(small, data, 100, tolerance=0.2) == 0
    assert tail_statistics_loss(_gait(offset=0.5), data, 100, tolerance=0.2) == pytest.approx(
        0.09, rel=1e-3
    )  # (0.5 - 0.2)^2
    standing = torch.zeros_like(data)
    assert (
        0
        < tail_statistics_loss(standing, data, 100, tolerance=0.2)
        < tail_statistics_loss(standing, data, 100)
    )  # a dead gait still costs
    assert tail_statistics_loss(small, data, 100, tolerance=0.0) == tail_statistics_loss(
        small, data, 100
    )


def test_config_rejects_a_tail_longer_than_the_rollout():
    with pytest.raises(ConfigError, match="long_rollout"):
        load_cmg_config("cmg.toml", ["train.long_rollout.every=4", "train.long_rollout.tail=500"])
    with pytest.raises(ConfigError, match="detach_every"):
        load_cmg_config("cmg.toml", ["train.long_rollout.detach_every=-1"])
    with pytest.raises(ConfigError, match="tolerance"):
        load_cmg_config("cmg.toml", ["train.long_rollout.tolerance=-0.1"])


def test_rollouts_longer_than_every_clip_name_the_setting(tmp_path):
    from runlab.models.data import DataError, split_clips
    from runlab.models.synthetic import synthetic_clips
    from runlab.models.train_cmg import Trainer
    from runlab.robot import load_g1

    cfg = load_cmg_config(
        "cmg.toml",
        ["model.hidden=16", "train.long_rollout.every=2", "train.long_rollout.steps=400"],
    )
    split = split_clips(synthetic_clips(6, duration=4.0, joint_names=load_g1().joint_names))
    with pytest.raises(DataError, match=r"train.long_rollout.steps = 400 .* 401 frames"):
        Trainer("cmg", cfg, split, 0, tmp_path, progress=False)
