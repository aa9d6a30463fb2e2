"""Feature scaling: z-scores with a std floor, min-max commands, exact round trips."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from runlab.models.normalization import Normalizer


def _fit():
    rng = np.random.default_rng(0)
    motion = rng.normal(2.0, 3.0, (500, 58))
    motion[:, 5] = 0.7  # a constant channel
    cmd = np.column_stack(
        [rng.uniform(0.2, 3.0, 500), rng.uniform(-0.1, 0.1, 500), rng.uniform(-0.2, 0.2, 500)]
    )
    return Normalizer.fit(motion, cmd, 0.1, (0.0, -0.3, -0.5), (2.5, 0.3, 0.5)), motion, cmd


def test_round_trip():
    norm, motion, cmd = _fit()
    m = torch.tensor(motion[:20], dtype=torch.float32)
    c = torch.tensor(cmd[:20], dtype=torch.float32)
    torch.testing.assert_close(norm.motion_inv(norm.motion(m)), m, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(norm.command_inv(norm.command(c)), c, rtol=1e-5, atol=1e-5)


def test_std_floor_and_command_range():
    norm, motion, _ = _fit()
    assert norm.std[5].item() == pytest.approx(0.1)
    z = norm.motion(torch.tensor(motion, dtype=torch.float32))
    assert abs(z[:, 0].mean().item()) < 1e-3 and abs(z[:, 0].std().item() - 1) < 1e-2
    # training vx reaches 3.0 (kept), vy/ωz ranges are widened to the command grid's box
    np.testing.assert_allclose(norm.cmd_min.numpy(), [0.0, -0.3, -0.5], atol=1e-6)
    assert norm.cmd_max[0].item() > 2.9
    edges = norm.command(torch.stack([norm.cmd_min, norm.cmd_max]))
    torch.testing.assert_close(edges, torch.tensor([[-1.0] * 3, [1.0] * 3]))


def test_state_dict_round_trip():
    norm, _, _ = _fit()
    again = Normalizer.from_state_dict(norm.state_dict())
    for a, b in zip(norm.tensors(), again.tensors(), strict=True):
        assert torch.equal(a, b)
