"""Generator metrics exactly as ``docs/metrics.md`` defines them: FD_frame, FD_win and L_rec.

Fréchet distances are computed in float64 and always come with their sample size N and the floor:
the same statistic between two disjoint halves of the reference data at the same N. Halves are
alternating time blocks of each clip (not alternating frames, whose neighbours are nearly equal and
would make the floor look better than any generator can be).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

WINDOW_FEATURES = ("mean", "std", "rms_vel", "rms_acc", "dom_freq")


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """||μa − μb||² + tr(Σa + Σb − 2 (Σa^½ Σb Σa^½)^½), float64, via symmetric eigensolves."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or min(len(a), len(b)) < 2:
        raise ValueError(f"need two (N>=2, D) samples of one dimension, got {a.shape}, {b.shape}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        return float("inf")
    mu = a.mean(0) - b.mean(0)
    ca, cb = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    ca, cb = np.atleast_2d(ca), np.atleast_2d(cb)
    w, v = np.linalg.eigh(ca)
    root_a = (v * np.sqrt(np.clip(w, 0, None))) @ v.T
    cross = np.linalg.eigvalsh(root_a @ cb @ root_a)
    trace = np.trace(ca) + np.trace(cb) - 2.0 * np.sqrt(np.clip(cross, 0, None)).sum()
    return float(mu @ mu + max(trace, 0.0))


@dataclass(frozen=True)
class FDResult:
    fd: float  # generated vs reference (mean over the two reference halves)
    floor: float  # reference half A vs half B
    n: int
    fd_a: float
    fd_b: float

    @property
    def ratio(self) -> float:
        return self.fd / self.floor if self.floor > 0 else float("inf")

    def as_dict(self) -> dict[str, float | int]:
        return {
            "fd": self.fd,
            "floor": self.floor,
            "ratio": self.ratio,
            "n": self.n,
            "fd_vs_half_a": self.fd_a,
            "fd_vs_half_b": self.fd_b,
        }


def fd_with_floor(
    generated: np.ndarray, ref_a: np.ndarray, ref_b: np.ndarray, n_max: int, seed: int = 0
) -> FDResult:
    """FD at one N on both sides: N = min(n_max, |gen|, |A|, |B|), drawn without replacement."""
    n = int(min(n_max, len(generated), len(ref_a), len(ref_b)))
    if n < 2:
        raise ValueError(f"too few samples for a Fréchet distance (N = {n})")
    rng = np.random.default_rng(seed)

    def draw(x: np.ndarray) -> np.ndarray:
        return x[rng.choice(len(x), n, replace=False)]

    g, a, b = draw(generated), draw(ref_a), draw(ref_b)
    fa, fb = frechet_distance(g, a), frechet_distance(g, b)
    return FDResult(0.5 * (fa + fb), frechet_distance(a, b), n, fa, fb)


def block_halves(length: int, block: int, offset: int = 0) -> np.ndarray:
    """Half label (0/1) of each index: alternating blocks of ``block`` frames."""
    return ((np.arange(length) + offset) // block) % 2


# --- windows ------------------------------------------------------------------------------------


def window_starts(length: int, window: int, stride: int) -> np.ndarray:
    return np.arange(0, length - window + 1, stride) if length >= window else np.zeros(0, int)


def window_features(q: np.ndarray, fps: float, window: int, stride: int) -> np.ndarray:
    """Per 1 s window and joint: mean and std of position, RMS velocity, RMS acceleration and
    dominant frequency (Hann-windowed FFT, zero-padded to 512, DC excluded). q (T, J) ->
    (W, 5 J), ordered feature-major (all joints' means, then all stds, ...)."""
    starts = window_starts(q.shape[0], window, stride)
    if starts.size == 0:
        return np.zeros((0, 5 * q.shape[1]))
    seg = np.stack([q[s : s + window] for s in starts]).astype(np.float64)  # (W, L, J)
    vel = np.diff(seg, axis=1) * fps
    acc = np.diff(seg, 2, axis=1) * fps * fps
    centred = (seg - seg.mean(1, keepdims=True)) * np.hanning(window)[None, :, None]
    spec = np.abs(np.fft.rfft(centred, n=512, axis=1))
    freqs = np.fft.rfftfreq(512, 1.0 / fps)
    dom = freqs[1 + np.argmax(spec[:, 1:], axis=1)]
    feats = [seg.mean(1), seg.std(1), np.sqrt((vel**2).mean(1)), np.sqrt((acc**2).mean(1)), dom]
    return np.concatenate(feats, axis=1)


@dataclass(frozen=True)
class FeatureScale:
    """z-scoring of window features with training statistics. Each feature's std is floored at
    10 % of the mean std of its kind across joints, so a joint the data never moves does not turn
    a generator's small motion of it into a huge z-score."""

    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, feats: np.ndarray, joints: int) -> FeatureScale:
        std = feats.std(0)
        kinds = std.reshape(len(WINDOW_FEATURES), joints)
        floor = np.repeat(0.1 * kinds.mean(1), joints)
        return cls(feats.mean(0), np.maximum(std, np.maximum(floor, 1e-6)))

    def __call__(self, feats: np.ndarray) -> np.ndarray:
        return (feats - self.mean) / self.std


# --- L_rec --------------------------------------------------------------------------------------


def command_cell(command: np.ndarray, vx: tuple, vy: tuple, wz: tuple) -> tuple[int, int, int]:
    """Nearest grid cell of a (3,) command."""
    return (
        int(np.argmin(np.abs(np.asarray(vx) - command[0]))),
        int(np.argmin(np.abs(np.asarray(vy) - command[1]))),
        int(np.argmin(np.abs(np.asarray(wz) - command[2]))),
    )


def l_rec(
    errors: dict[int, np.ndarray],
    cells: list[tuple[int, int, int]],
    min_segments: int,
    grid_cells: int,
) -> dict[str, object]:
    """Uniform average over command cells of the per-cell mean error at each horizon.

    ``errors[h]`` holds one per-joint-mean squared error per segment (rad²); ``cells`` the
    segments' cells. Cells with fewer than ``min_segments`` segments are skipped and counted.
    """
    by_cell: dict[tuple[int, int, int], list[int]] = defaultdict(list)
    for i, cell in enumerate(cells):
        by_cell[cell].append(i)
    kept = {c: idx for c, idx in by_cell.items() if len(idx) >= min_segments}
    out: dict[str, object] = {
        "segments": len(cells),
        "cells_used": len(kept),
        "cells_skipped": grid_cells - len(kept),
        "cells_too_few": len(by_cell) - len(kept),
    }
    for h, err in errors.items():
        out[f"h{h}"] = (
            float(np.mean([np.mean(err[idx]) for idx in kept.values()])) if kept else float("nan")
        )
    return out
