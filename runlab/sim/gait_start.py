"""Reference state initialisation: some training episodes start mid-stride on the prior's motion.

From standing, a policy first has to learn to start a gait before it can learn to keep one, and
every fall sends it back to standing. Starting a share of the episodes inside the prior's own
steady gait for the drawn command (DeepMimic's reference state initialisation, here with the
CMG as the reference) shows it the middle of strides from the first iteration. The CMG has no root
trajectory, so the base starts upright, heading along x, with the commanded velocity, its height
putting the lowest foot on the floor.

The frames come from one batched rollout of the frozen CMG per grid command, made once when the
environment is built: ``warmup_s`` to leave the standing start, then ``keep_s`` of frames (all
phases of about one stride). Evaluation never uses it: its schedules start from standing.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from runlab.models.checkpoint import Generator
from runlab.models.inference import CMGRuntime


@dataclass(frozen=True)
class GaitStartConfig:
    fraction: float = 0.0  # share of training resets that start mid-gait (0: always standing)
    warmup_s: float = 2.0  # prior rollout from standing before frames are kept
    keep_s: float = 1.0  # frames kept per grid command
    grid: tuple[float, float, float] = (0.25, 0.15, 0.25)  # command grid step (vx, vy, ωz)

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"gait_start fraction must be in [0, 1], not {self.fraction}")
        if self.warmup_s < 0 or self.keep_s <= 0:
            raise ValueError(
                f"gait_start needs warmup_s >= 0 and keep_s > 0, not {self.warmup_s}, {self.keep_s}"
            )
        if len(self.grid) != 3 or min(self.grid) <= 0:
            raise ValueError(f"gait_start grid must be three positive steps, not {self.grid}")

    @staticmethod
    def from_dict(cfg: dict | None) -> GaitStartConfig:
        cfg = dict(cfg or {})
        unknown = set(cfg) - set(GaitStartConfig.__dataclass_fields__)
        if unknown:
            raise KeyError(f"unknown episode.gait_start keys: {sorted(unknown)}")
        grid = cfg.pop("grid", GaitStartConfig.grid)
        if not isinstance(grid, list | tuple) or len(grid) != 3:
            raise ValueError(f"episode.gait_start grid must be a list of 3 steps, not {grid!r}")
        bad = {k: v for k, v in cfg.items() if type(v) not in (int, float)}
        if bad or not all(type(g) in (int, float) for g in grid):
            raise ValueError(f"episode.gait_start values must be numbers, not {bad or grid}")
        return GaitStartConfig(
            grid=(float(grid[0]), float(grid[1]), float(grid[2])),
            **{k: float(v) for k, v in cfg.items()},
        )


def command_grid(lo: torch.Tensor, hi: torch.Tensor, steps: tuple[float, ...]) -> torch.Tensor:
    """(M, 3) every grid point of the box, its ends included."""
    axes = [
        torch.linspace(float(a), float(b), max(1, round(float(b - a) / s) + 1))
        for a, b, s in zip(lo, hi, steps, strict=True)
    ]
    return torch.cartesian_prod(*axes).reshape(-1, 3)


class GaitBank:
    """The prior's steady frames per grid command (M commands, K frames each)."""

    def __init__(self, commands: torch.Tensor, motion: torch.Tensor, grid: tuple[float, ...]):
        if commands.shape != (motion.shape[0], 3):
            raise ValueError(
                f"gait bank shapes disagree: commands {tuple(commands.shape)}, "
                f"motion {tuple(motion.shape)}"
            )
        self.commands, self.motion = commands, motion
        self.scale = torch.tensor(grid, dtype=torch.float32)

    @classmethod
    def build(
        cls,
        generator: Generator,
        lo: torch.Tensor,
        hi: torch.Tensor,
        cfg: GaitStartConfig,
        control_dt: float,
        seed: int = 0,
    ) -> GaitBank:
        commands = command_grid(lo, hi, cfg.grid)
        runtime = CMGRuntime(generator, len(commands), seed=seed)
        warm, keep = round(cfg.warmup_s / control_dt), max(1, round(cfg.keep_s / control_dt))
        frames = []
        for t in range(warm + keep):
            out = runtime.step(commands)
            if t >= warm:
                frames.append(out.clone())
        return cls(commands.float(), torch.stack(frames, 1), cfg.grid)

    def sample(self, commands: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        """(k, 58): for each command (k, 3), a frame of its nearest grid command at a random
        phase."""
        c = commands.detach().cpu().float()
        row = torch.cdist(c / self.scale, self.commands / self.scale).argmin(1)
        col = torch.randint(self.motion.shape[1], (len(c),), generator=gen)
        return self.motion[row, col]
