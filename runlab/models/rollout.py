"""Open-loop generation: a generator run autoregressively on command sequences, in raw units."""

from __future__ import annotations

import numpy as np
import torch

from runlab.models.checkpoint import Generator


@torch.inference_mode()
def rollout(
    gen: Generator,
    start: np.ndarray,
    commands: np.ndarray,
    seed: int = 0,
    chunk: int = 4096,
) -> np.ndarray:
    """Generate from ``start`` (B, 58) under ``commands`` (B, T, 3): returns (B, T + 1, 58).

    Frame 0 is the start; frame k + 1 is the prediction from frame k and command k.
    """
    start = np.asarray(start, np.float32)
    commands = np.asarray(commands, np.float32)
    if start.ndim != 2 or commands.ndim != 3 or commands.shape[0] != start.shape[0]:
        raise ValueError(
            f"start (B, 58) and commands (B, T, 3) expected, got {start.shape} and {commands.shape}"
        )
    out = np.empty((start.shape[0], commands.shape[1] + 1, start.shape[1]), np.float32)
    norm = gen.normalizer
    g = torch.Generator().manual_seed(seed)
    for lo in range(0, start.shape[0], chunk):
        hi = min(lo + chunk, start.shape[0])
        z = norm.motion(torch.from_numpy(start[lo:hi]))
        c_all = norm.command(torch.from_numpy(commands[lo:hi]))
        out[lo:hi, 0] = start[lo:hi]
        for t in range(commands.shape[1]):
            z = gen.model.step(z, c_all[:, t], g)
            out[lo:hi, t + 1] = norm.motion_inv(z).numpy()
    return out
