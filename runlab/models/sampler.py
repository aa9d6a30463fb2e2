"""Weighted window sampling from the velocity histogram: rare speeds are drawn more often.

RuN up-samples fast locomotion, which is sparse in AMASS. Each window gets the weight
``count(bin of its mean vx) ** -power`` (capped at ``max_ratio`` times the smallest), so every
speed bin is drawn about equally often when power = 1. The sampler owns its random generator, so
its state is saved with a checkpoint and a resumed run draws the same batches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass(frozen=True)
class Histogram:
    edges: np.ndarray
    counts: np.ndarray

    def as_dict(self) -> dict[str, list[float]]:
        return {"edges": self.edges.tolist(), "counts": self.counts.tolist()}

    def rare_to_common(self) -> float:
        nz = self.counts[self.counts > 0]
        return float(nz.min() / nz.max()) if nz.size else float("nan")


def histogram(values: np.ndarray, bin_width: float, weights: np.ndarray | None = None) -> Histogram:
    lo = np.floor(values.min() / bin_width) * bin_width
    hi = max(np.ceil(values.max() / bin_width) * bin_width, lo + bin_width)
    edges = np.arange(lo, hi + 0.5 * bin_width, bin_width)
    counts, _ = np.histogram(values, edges, weights=weights)
    return Histogram(edges, counts.astype(np.float64))


def velocity_weights(vx: np.ndarray, bin_width: float, power: float, max_ratio: float) -> np.ndarray:
    hist = histogram(vx, bin_width)
    idx = np.clip(np.digitize(vx, hist.edges) - 1, 0, len(hist.counts) - 1)
    w = hist.counts[idx] ** -power
    w = np.minimum(w, w.min() * max_ratio)
    return w / w.sum()


class WeightedWindowSampler:
    """Draws window indices with replacement from fixed weights, with a resumable generator."""

    def __init__(self, weights: np.ndarray, seed: int):
        self.weights = torch.as_tensor(weights, dtype=torch.float64)
        self.generator = torch.Generator().manual_seed(seed)

    def draw(self, n: int) -> np.ndarray:
        return torch.multinomial(self.weights, n, replacement=True,
                                 generator=self.generator).numpy()  # fmt: skip

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.generator.set_state(state["generator"])

    def report(self, vx: np.ndarray, bin_width: float) -> dict[str, object]:
        """Histogram of the windows before and after weighting (expected counts)."""
        before = histogram(vx, bin_width)
        after = histogram(vx, bin_width, weights=self.weights.numpy() * len(vx))
        return {"before": before.as_dict(), "after": after.as_dict(),
                "rare_to_common_before": before.rare_to_common(),
                "rare_to_common_after": after.rare_to_common()}  # fmt: skip
