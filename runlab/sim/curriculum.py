"""Command curriculum: the command box widens from standing as the policy stops falling.

A policy that must follow a 2.5 m/s running reference from its first step falls long before it
learns to balance. Measured for RuN: time to fall 1.1 -> 1.7 s after 460k steps on the full box;
1.1 -> 2.4 s after 768k steps with this curriculum, which let it stand 20 s at a zero command.
So commands are drawn from the box shrunk towards standing, ``c0 + level·(box − c0)``, and the
level moves in steps: up when the batch's time between falls over the last interval reached
``promote_s``, down when it fell under ``demote_s`` (legged_gym-style, but judged on falls,
which is what a residual policy on a motion prior fails at first).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class CurriculumConfig:
    start_level: float = 1.0  # 1.0: the full box from the first step (no curriculum)
    step: float = 0.1
    interval_s: float = 0.96  # control time per decision (each env stepped this long)
    promote_s: float = 6.0  # env-seconds per fall at or above which the box widens
    demote_s: float = 2.0  # ... below which it narrows again

    def __post_init__(self) -> None:
        if not 0.0 <= self.start_level <= 1.0:
            raise ValueError(f"curriculum start_level must be in [0, 1], not {self.start_level}")
        if not 0.0 < self.step <= 1.0:
            raise ValueError(f"curriculum step must be in (0, 1], not {self.step}")
        if self.interval_s <= 0:
            raise ValueError(f"curriculum interval_s must be positive, not {self.interval_s}")
        if not 0.0 <= self.demote_s <= self.promote_s:
            raise ValueError(
                "curriculum needs 0 <= demote_s <= promote_s, "
                f"not {self.demote_s}, {self.promote_s}"
            )

    @staticmethod
    def from_dict(cfg: dict | None) -> CurriculumConfig:
        cfg = dict(cfg or {})
        if not cfg.pop("enabled", True):
            return CurriculumConfig()
        unknown = set(cfg) - set(CurriculumConfig.__dataclass_fields__)
        if unknown:
            raise KeyError(f"unknown command curriculum keys: {sorted(unknown)}")
        bad = {k: v for k, v in cfg.items() if type(v) not in (int, float)}
        if bad:
            raise ValueError(f"command curriculum values must be numbers, not {bad}")
        return CurriculumConfig(**{k: float(v) for k, v in cfg.items()})

    @property
    def enabled(self) -> bool:
        return self.start_level < 1.0


def next_level(level: float, seconds: float, falls: int, cfg: CurriculumConfig) -> float:
    """The level after an interval of ``seconds`` env-seconds with ``falls`` falls."""
    per_fall = seconds / falls if falls else float("inf")
    if per_fall >= cfg.promote_s:
        level += cfg.step
    elif per_fall < cfg.demote_s:
        level -= cfg.step
    return float(min(1.0, max(cfg.start_level, round(level, 6))))


def shrink_box(
    lo: torch.Tensor, hi: torch.Tensor, level: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The box at ``level``: shrunk towards the standing command (0 clipped into the box)."""
    centre = torch.clamp(torch.zeros_like(lo), lo, hi)
    return centre + level * (lo - centre), centre + level * (hi - centre)


class CommandCurriculum:
    """Counts env-seconds and falls; every ``interval_s`` of control time it moves the level."""

    def __init__(self, cfg: CurriculumConfig, num_envs: int, control_dt: float):
        self.cfg = cfg
        self.level = cfg.start_level
        self.num_envs = num_envs
        self.control_dt = control_dt
        self.interval_steps = max(1, round(cfg.interval_s / control_dt))
        self.steps = 0
        self.falls: torch.Tensor | int = 0

    def record(self, terminated: torch.Tensor) -> bool:
        """One control step of the batch (``terminated``: (N,) bool falls); True when the level
        changed. Falls are summed on the tensors' device and read once per interval, so a CUDA
        batch is not synchronised every step."""
        if not self.cfg.enabled:
            return False
        self.steps += 1
        self.falls = self.falls + terminated.sum()
        if self.steps < self.interval_steps:
            return False
        seconds = self.steps * self.num_envs * self.control_dt
        old = self.level
        self.level = next_level(self.level, seconds, int(self.falls), self.cfg)
        self.steps, self.falls = 0, 0
        return self.level != old

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {
            "level": torch.tensor(self.level, dtype=torch.float64),
            "steps": torch.tensor(self.steps),
            "falls": torch.as_tensor(self.falls).cpu().clone(),
        }

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.level = float(state["level"])
        self.steps = int(state["steps"])
        self.falls = int(state["falls"])
