"""Batched generator runtime for a simulator: one motion state per environment.

Each ``step`` advances every environment by one control tick (50 Hz) under its own command;
``reset`` restarts chosen environments (from given frames or the data's standing frame) without
touching the others. Scaling is folded in, so callers deal in raw radians and m/s only.
"""

from __future__ import annotations

from pathlib import Path

import torch

from runlab.models.checkpoint import Generator, load_generator
from runlab.models.data import COMMAND_DIM, MOTION_DIM, NUM_JOINTS


class CMGRuntime:
    def __init__(
        self, gen: Generator, num_envs: int, device: str | torch.device = "cpu", seed: int = 0
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.device = torch.device(device)
        self.model = gen.model.to(self.device).eval()
        self.norm = gen.normalizer.to(self.device)
        # the scalings as one fused multiply-add each: at batch 1 the step is overhead-bound
        n = self.norm
        self._cmd_scale = 2.0 / (n.cmd_max - n.cmd_min)
        self._cmd_shift = -1.0 - n.cmd_min * self._cmd_scale
        self.standing = gen.standing.to(self.device, torch.float32)
        self.num_envs = num_envs
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self._z = torch.empty((num_envs, MOTION_DIM), device=self.device)
        self.motion = torch.empty((num_envs, MOTION_DIM), device=self.device)
        self.reset()

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, num_envs: int, device: str | torch.device = "cpu", seed: int = 0
    ) -> CMGRuntime:
        return cls(load_generator(path, device), num_envs, device, seed)

    @torch.inference_mode()
    def reset(
        self, env_ids: torch.Tensor | None = None, frames: torch.Tensor | None = None
    ) -> None:
        """Restart ``env_ids`` (all when None) at ``frames`` (k, 58) raw, or at standing."""
        ids = (
            torch.arange(self.num_envs, device=self.device)
            if env_ids is None
            else torch.as_tensor(env_ids, device=self.device, dtype=torch.long)
        )
        if frames is None:
            frames = self.standing.expand(len(ids), MOTION_DIM)
        frames = torch.as_tensor(frames, device=self.device, dtype=torch.float32)
        if frames.shape != (len(ids), MOTION_DIM):
            raise ValueError(
                f"reset frames must be ({len(ids)}, {MOTION_DIM}), got {tuple(frames.shape)}"
            )
        self.motion[ids] = frames
        self._z[ids] = self.norm.motion(frames)

    @torch.inference_mode()
    def step(self, commands: torch.Tensor) -> torch.Tensor:
        """Advance all environments under ``commands`` (N, 3) raw; returns motion (N, 58) raw."""
        c = torch.as_tensor(commands, device=self.device, dtype=torch.float32)
        if c.shape != (self.num_envs, COMMAND_DIM):
            raise ValueError(
                f"commands must be ({self.num_envs}, {COMMAND_DIM}), got {tuple(c.shape)}"
            )
        u = torch.addcmul(self._cmd_shift, c, self._cmd_scale)  # == self.norm.command(c)
        self._z = self.model.step(self._z, u, self.generator)
        self.motion = torch.addcmul(self.norm.mean, self._z, self.norm.std)  # norm.motion_inv
        return self.motion

    @property
    def q_ref(self) -> torch.Tensor:
        return self.motion[:, :NUM_JOINTS]

    @property
    def qd_ref(self) -> torch.Tensor:
        return self.motion[:, NUM_JOINTS:]
