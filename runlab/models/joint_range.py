"""Keep a generator's joint positions inside the robot's joint range.

The retargeter stores every frame inside the MJCF range (it clamps there: 2.7 % of the default
store's training ankle-roll frames are within 0.02 rad of the bound), so a generated pose
outside it is both unreachable for the robot and out of the training distribution; fed back
autoregressively it drifts further. Bounding the output to the range the data lives in keeps
long rollouts on the data's support. Works in z units on the whole 58-d frame (velocities are left
unbounded), is part of the model (training rollouts, inference, ONNX all see it) and is saved
with its weights.
"""

from __future__ import annotations

import torch
from torch import nn

UNBOUNDED = 1e6  # finite, so ONNX Min/Max and float16 casts stay well defined


class JointRangeBound(nn.Module):
    low: torch.Tensor  # buffers
    high: torch.Tensor

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("low", torch.full((dim,), -UNBOUNDED))
        self.register_buffer("high", torch.full((dim,), UNBOUNDED))

    @torch.no_grad()
    def set_range(self, low: torch.Tensor, high: torch.Tensor) -> None:
        """Bounds (dim,) in the model's own (z) units; entries beyond ±UNBOUNDED mean none."""
        low = torch.as_tensor(low, dtype=self.low.dtype).clamp(-UNBOUNDED, UNBOUNDED)
        high = torch.as_tensor(high, dtype=self.high.dtype).clamp(-UNBOUNDED, UNBOUNDED)
        if low.shape != self.low.shape or high.shape != self.high.shape:
            raise ValueError(f"joint range bounds must be ({self.low.numel()},)")
        if bool((low > high).any()):
            raise ValueError("joint range: a lower bound is above its upper bound")
        self.low.copy_(low)
        self.high.copy_(high)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.minimum(torch.maximum(x, self.low), self.high)


def z_bounds(
    lower: torch.Tensor, upper: torch.Tensor, mean: torch.Tensor, std: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Raw joint limits (J,) as z-unit bounds on a (D,) frame whose first J entries are q."""
    j = lower.numel()
    low = torch.full_like(mean, -UNBOUNDED)
    high = torch.full_like(mean, UNBOUNDED)
    low[:j] = (lower.to(mean) - mean[:j]) / std[:j]
    high[:j] = (upper.to(mean) - mean[:j]) / std[:j]
    return low, high
