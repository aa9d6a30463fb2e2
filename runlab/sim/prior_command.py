"""The command the prior is conditioned on: the user's command, or pulled toward the measured speed.

The CMG runs open loop: it produces a gait for the commanded speed whatever the robot does. A
robot that lags behind the command (the G1 tracking the prior topples backwards from rest) then
gets steps meant for a body already moving at that speed. With a speed feedback gain K the prior
is conditioned on ``command + K · (v_filtered − command)``, each axis kept between 0 and the
command: the generator steps for a speed between what was asked and what the robot does, and
never for more than was asked. At the fixed point (the robot moving at the command) it is the
command itself, so a policy that walks at the command sees exactly the paper's prior. K = 0 is
the paper's open-loop prior; K = 1 a prior that steps at the robot's own speed (standing while
the robot stands), which the residual has to get moving.

Not in the RuN paper; measured in docs/experiments/2026-12-22-prior-speed-feedback.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from runlab.config import ConfigError


@dataclass(frozen=True)
class PriorSpeedFeedback:
    gain: float = 0.0  # K: 0 open loop (the paper), 1 the prior follows the measured speed
    filter_s: float = 0.1  # time constant of the first-order low-pass on the measured speed

    def __post_init__(self) -> None:
        if not 0.0 <= self.gain <= 1.0:
            raise ConfigError(f"prior_speed_feedback must lie in [0, 1], got {self.gain}")
        if self.filter_s < 0.0:
            raise ConfigError(f"prior_speed_filter_s must be >= 0, got {self.filter_s}")

    @property
    def enabled(self) -> bool:
        return self.gain > 0.0

    def filtered(self, previous: torch.Tensor, measured: torch.Tensor, dt: float) -> torch.Tensor:
        """One step of the low-pass on (N, 3) heading-frame (vx, vy, ωz)."""
        alpha = dt / (self.filter_s + dt)
        return previous + alpha * (measured - previous)

    def command(self, command: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """(N, 3) the prior's conditioning: ``command + K · (speed − command)``, each axis kept
        between 0 and the command. The prior slows down for a robot that lags; it never asks for
        more than the command, nor for motion at a standing command, so a drift cannot feed
        itself (a robot drifting at 0.2 m/s would otherwise get steps that keep it drifting)."""
        blended = command + self.gain * (speed - command)
        lo, hi = (
            torch.minimum(command, torch.zeros_like(command)),
            torch.maximum(command, torch.zeros_like(command)),
        )
        return torch.minimum(torch.maximum(blended, lo), hi)
