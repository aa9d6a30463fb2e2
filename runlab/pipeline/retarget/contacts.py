"""Human foot contacts from joint heights and speeds, with hysteresis."""

from __future__ import annotations

import numpy as np


def hysteresis(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    """A boolean state that switches on where ``on`` holds and off where ``off`` holds."""
    state = np.zeros(on.shape[0], dtype=bool)
    current = bool(on[0])
    for t in range(on.shape[0]):
        if current and off[t]:
            current = False
        elif not current and on[t]:
            current = True
        state[t] = current
    return state


def drop_short_runs(mask: np.ndarray, min_frames: int) -> np.ndarray:
    out = mask.copy()
    for start, stop in runs(mask):
        if stop - start < min_frames:
            out[start:stop] = False
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, stop) intervals where ``mask`` is true."""
    padded = np.concatenate([[False], mask.astype(bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def foot_contacts(
    points: np.ndarray,
    fps: float,
    height_on: float,
    height_off: float,
    speed_on: float,
    speed_off: float,
    min_frames: int = 2,
    ground_percentile: float = 5.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Contact mask (T,) of one foot from its tracked points (T, P, 3), e.g. ankle and toe ball.

    Each point's ground height is a low percentile of its own height over the clip, so the rule
    needs no knowledge of the sole geometry. Returns the mask and the per-point ground heights.
    """
    heights = points[..., 2]
    ground = np.percentile(heights, ground_percentile, axis=0)
    rel = heights - ground
    vel = (
        np.gradient(points[..., :2], 1.0 / fps, axis=0) if len(points) > 1 else points[..., :2] * 0
    )
    speed = np.linalg.norm(vel, axis=-1)
    low = rel < height_on
    slow = speed < speed_on
    on = np.any(low & slow, axis=1)
    off = np.all(rel > height_off, axis=1) | np.all(speed > speed_off, axis=1)
    mask = hysteresis(on, off)
    return drop_short_runs(mask, min_frames), ground
