"""Checkpoint selection that also asks whether long rollouts keep moving.

The 24-step validation loss says nothing about what a first-order generator does after ten
seconds, and the epochs of one run differ in that: one epoch's model keeps stepping under every
command, the next settles into a still pose under one of them. So each candidate epoch is also
rolled out from the data's standing frame under a fixed set of validation commands, and an epoch
whose rollouts diverge or freeze (the eval's own rules, runlab.models.stability) loses to one whose
rollouts do not, whatever their validation losses. The commands are either drawn at random from the
command box (each component zero a third of the time, so straight lines and turning in place are
common) or the evaluation's command grid: the grid is the operating envelope the generator is
specified for, and it holds commands only, no held-out data. Equally stable epochs are ranked by
the 24-step validation loss or by FD_frame on the validation split (runlab.models.realism), the
realism number the report uses, computed on clips the test split does not hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from runlab.models.checkpoint import Generator
from runlab.models.config import CMGConfig
from runlab.models.data import ClipArrays
from runlab.models.realism import split_fd
from runlab.models.rollout import rollout
from runlab.models.stability import SpeedReference, diverged, frozen, grid, speed_reference


def validation_commands(count: int, low: np.ndarray, high: np.ndarray, seed: int) -> np.ndarray:
    """(count, 3) commands uniform in the box, each component zero with probability 1/3."""
    rng = np.random.default_rng(seed)
    commands = rng.uniform(low, high, size=(count, 3))
    commands[rng.random((count, 3)) < 1 / 3] = 0.0
    return np.clip(commands, np.minimum(low, 0.0), np.maximum(high, 0.0))


@dataclass(frozen=True)
class StabilityCheck:
    commands: np.ndarray  # (C, 3)
    steps: int
    speed: SpeedReference
    lower: np.ndarray  # joint range, rad
    upper: np.ndarray
    cfg: CMGConfig

    @classmethod
    def build(
        cls, train: ClipArrays, cfg: CMGConfig, lower: np.ndarray, upper: np.ndarray
    ) -> StabilityCheck:
        sc = cfg.train.selection
        box = cfg.normalization
        if sc.command_set == "grid":
            commands = grid(cfg.eval)
        else:
            low, high = np.asarray(box.command_box_min), np.asarray(box.command_box_max)
            commands = validation_commands(sc.commands, low, high, sc.seed)
        window = int(cfg.eval.freeze_window_s * cfg.fps)
        speed = speed_reference(train, window)
        return cls(commands, int(sc.seconds * cfg.fps), speed, lower, upper, cfg)

    def __call__(self, gen: Generator, seed: int = 0) -> dict[str, float]:
        """Rollouts from standing: how many diverge, and how many of the judged ones freeze."""
        div, frz, judged = judge_from_standing(
            gen, self.commands, self.steps, self.speed, self.lower, self.upper, self.cfg, seed
        )
        return {
            "val_diverged": float(div.sum()),
            "val_frozen": float((frz & judged & ~div).sum()),
            "val_judged": float(judged.sum()),
        }


def judge_from_standing(
    gen: Generator,
    commands: np.ndarray,
    steps: int,
    speed: SpeedReference,
    lower: np.ndarray,
    upper: np.ndarray,
    cfg: CMGConfig,
    seed: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(diverged, frozen, judged) per command, each held for ``steps`` from the standing frame."""
    start = np.repeat(gen.standing.numpy()[None].astype(np.float64), len(commands), 0)
    traj = rollout(gen, start, np.repeat(commands[:, None, :], steps, axis=1), seed=seed)
    norm = gen.normalizer
    z = (traj - norm.mean.numpy()) / norm.std.numpy()
    div = diverged(traj, z, lower, upper, cfg.eval)
    frz, judged = frozen(traj, commands, speed, cfg.fps, cfg.eval)
    return div, frz, judged


def validation_realism(gen: Generator, val: ClipArrays, cfg: CMGConfig, seed: int) -> dict:
    """FD_frame of rollouts of the validation clips against those clips, with its floor."""
    fd = split_fd(gen, val, cfg, seed)
    return {"val_fd": fd.fd, "val_fd_floor": fd.floor, "val_fd_ratio": fd.ratio}
