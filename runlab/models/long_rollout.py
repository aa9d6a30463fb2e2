"""A loss on long free rollouts: the generated motion's statistics against the data's.

Scheduled sampling over a one-stride window cannot see what a first-order generator does over
seconds: a slow drift of the mean pose (a stance that widens while turning in place, say) costs
almost nothing in 24 steps, yet after ten seconds it carries the state to a fixed point where the
legs stop. Over a long window the frame-by-frame error is meaningless (phases drift apart), but
the per-feature mean and standard deviation over the window's tail are phase-free, so they can be
compared with the data's for the same start frame and commands: a pose that drifts moves the
mean, a gait that dies out shrinks the standard deviation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from runlab.models.checkpoint import MotionModel


def free_rollout(
    model: MotionModel,
    start: torch.Tensor,
    command: torch.Tensor,
    *,
    noise: float = 0.0,
    generator: torch.Generator | None = None,
    detach_every: int = 0,
) -> torch.Tensor:
    """(B, T, D) predictions from ``start`` (B, D) under ``command`` (B, T, 3), each step fed
    the previous prediction (the generation path: prior samples for a CVAE). Gradients flow
    through the whole rollout, or through segments of ``detach_every`` steps (truncated
    back-propagation: the fed-back state is detached at every segment start)."""
    current, out = start, []
    for k in range(command.shape[1]):
        if detach_every > 0 and k and k % detach_every == 0:
            current = current.detach()
        x = current
        if noise > 0:
            x = x + noise * torch.randn(x.shape, generator=generator, dtype=x.dtype)
        current = model.step(x, command[:, k], generator)
        out.append(current)
    return torch.stack(out, dim=1)


def tail_statistics_loss(
    generated: torch.Tensor, data: torch.Tensor, tail: int, tolerance: float = 0.0
) -> torch.Tensor:
    """Mean squared difference of per-feature mean and std over the last ``tail`` frames
    (normalised units, (B, T, D) each), each difference first shrunk by ``tolerance``.

    The dead zone is there because one clip's 1.5 s tail is a noisy target: a good generator's
    statistics differ from it by a few tenths of a standard deviation through phase and
    step-to-step variability alone, and pulling those differences to zero trades realism for
    nothing. With a tolerance only the large differences a drift or a dying gait makes count.
    """
    g, d = generated[:, -tail:], data[:, -tail:]
    mean = _dead_zone(g.mean(1) - d.mean(1), tolerance)
    std = _dead_zone(g.std(1, unbiased=False) - d.std(1, unbiased=False), tolerance)
    return torch.mean(mean**2) + torch.mean(std**2)


def _dead_zone(x: torch.Tensor, tolerance: float) -> torch.Tensor:
    return x if tolerance <= 0 else torch.relu(x.abs() - tolerance)
