"""Velocity commands: uniform in the paper's box, redrawn during episodes.

Redrawing mid-episode (every U(a, b) seconds per environment) is what exposes the policy to
walk–run transitions; a small share of exact zeros teaches standing still.
"""

from __future__ import annotations

import torch

from runlab.sim.curriculum import shrink_box


class CommandSampler:
    def __init__(
        self,
        cfg: dict,
        num_envs: int,
        control_dt: float,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
    ):
        self.lo = torch.tensor([cfg["vx"][0], cfg["vy"][0], cfg["wz"][0]], dtype=torch.float32)
        self.hi = torch.tensor([cfg["vx"][1], cfg["vy"][1], cfg["wz"][1]], dtype=torch.float32)
        self.resample_steps = (
            round(cfg["resample_s"][0] / control_dt),
            round(cfg["resample_s"][1] / control_dt),
        )
        self.standing_fraction = float(cfg.get("standing_fraction", 0.0))
        self.level = 1.0  # the command curriculum's share of the box (runlab.sim.curriculum)
        self.gen = generator  # a CPU generator: the draws do not depend on the device
        self.device = torch.device(device)
        self.command = torch.zeros((num_envs, 3), device=self.device)
        self.countdown = torch.zeros(num_envs, dtype=torch.long, device=self.device)

    def draw(self, env_ids: torch.Tensor) -> None:
        k = len(env_ids)
        if k == 0:
            return
        lo, hi = shrink_box(self.lo, self.hi, self.level)
        u = torch.rand((k, 3), generator=self.gen)
        cmd = lo + u * (hi - lo)
        still = torch.rand(k, generator=self.gen) < self.standing_fraction
        cmd[still] = 0.0
        self.command[env_ids] = cmd.to(self.device)
        a, b = self.resample_steps
        steps = torch.randint(a, b + 1, (k,), generator=self.gen)
        self.countdown[env_ids] = steps.to(self.device)

    def tick(self) -> torch.Tensor:
        """One control step; environments whose timer ran out get a new command."""
        self.countdown -= 1
        due = torch.nonzero(self.countdown <= 0).flatten()
        self.draw(due)
        return due
