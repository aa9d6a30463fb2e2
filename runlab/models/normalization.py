"""Feature scaling fit on the training split only: z-score motion, min-max commands.

The std floor (docs/metrics.md: 0.1) keeps near-constant channels (wrists, a joint held at its
limit) from turning tiny generator noise into huge z-scores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class Normalizer:
    mean: torch.Tensor  # (58,)
    std: torch.Tensor  # (58,) already floored
    cmd_min: torch.Tensor  # (3,)
    cmd_max: torch.Tensor  # (3,)

    @classmethod
    def fit(
        cls,
        motion: np.ndarray,
        commands: np.ndarray,
        std_floor: float = 0.1,
        box_min: tuple[float, ...] | None = None,
        box_max: tuple[float, ...] | None = None,
    ) -> Normalizer:
        """Statistics in float64, stored as float32; the command range covers ``box`` too."""
        if motion.ndim != 2 or motion.shape[0] < 2:
            raise ValueError(f"need a (N>=2, D) motion array to fit, got {motion.shape}")
        m = np.asarray(motion, np.float64)
        lo = np.asarray(commands, np.float64).min(axis=0)
        hi = np.asarray(commands, np.float64).max(axis=0)
        if box_min is not None:
            lo = np.minimum(lo, box_min)
        if box_max is not None:
            hi = np.maximum(hi, box_max)
        hi = np.where(hi - lo < 1e-6, lo + 1.0, hi)
        f = torch.float32
        return cls(
            torch.tensor(m.mean(0), dtype=f),
            torch.tensor(np.maximum(m.std(0), std_floor), dtype=f),
            torch.tensor(lo, dtype=f),
            torch.tensor(hi, dtype=f),
        )

    def to(self, device: torch.device | str) -> Normalizer:
        return Normalizer(*(t.to(device) for t in self.tensors()))

    def tensors(self) -> tuple[torch.Tensor, ...]:
        return self.mean, self.std, self.cmd_min, self.cmd_max

    def motion(self, m: torch.Tensor) -> torch.Tensor:
        return (m - self.mean) / self.std

    def motion_inv(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.std + self.mean

    def command(self, c: torch.Tensor) -> torch.Tensor:
        """Min-max to [-1, 1] (not clipped: a command outside the training range stays visible)."""
        return 2.0 * (c - self.cmd_min) / (self.cmd_max - self.cmd_min) - 1.0

    def command_inv(self, u: torch.Tensor) -> torch.Tensor:
        return (u + 1.0) * 0.5 * (self.cmd_max - self.cmd_min) + self.cmd_min

    def motion_np(self, m: np.ndarray) -> np.ndarray:
        """z-scores in float64 (metrics)."""
        return (np.asarray(m, np.float64) - self.mean.double().numpy()) / self.std.double().numpy()

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {
            "mean": self.mean,
            "std": self.std,
            "cmd_min": self.cmd_min,
            "cmd_max": self.cmd_max,
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> Normalizer:
        missing = {"mean", "std", "cmd_min", "cmd_max"} - set(state)
        if missing:
            raise KeyError(f"normalizer state lacks {sorted(missing)}")
        return cls(state["mean"], state["std"], state["cmd_min"], state["cmd_max"])
