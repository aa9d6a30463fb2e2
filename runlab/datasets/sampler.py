"""Weighted sampling that up-samples rare speeds (RuN: "a distribution histogram of target
velocities to up-sample less frequent examples").

Each item (window) falls in a bin of the store's fixed speed histogram; its weight is
``count(bin) ** -alpha``, capped at ``max_weight_ratio`` times the smallest weight so that a
handful of outliers cannot dominate training. ``report`` gives the weights, the histogram before,
the expected and the empirically sampled histogram after, and their rarest/commonest ratios.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict, dataclass
from itertools import pairwise
from typing import Any

import numpy as np
from torch.utils.data import Sampler

from runlab.datasets.histograms import BinSpec


def bin_weights(counts: np.ndarray, alpha: float, max_weight_ratio: float) -> np.ndarray:
    """Per-bin weight: count^-alpha for non-empty bins (0 for empty), capped relative to the
    smallest weight."""
    counts = np.asarray(counts, dtype=np.float64)
    w = np.zeros_like(counts)
    nonzero = counts > 0
    w[nonzero] = counts[nonzero] ** -alpha
    if nonzero.any():
        w[nonzero] = np.minimum(w[nonzero], w[nonzero].min() * max_weight_ratio)
    return w


def ratio(counts: np.ndarray, support: np.ndarray) -> float:
    """Rarest over commonest count among the ``support`` bins (1 = flat)."""
    c = np.asarray(counts, dtype=np.float64)[support]
    return float(c.min() / c.max()) if c.size and c.max() > 0 else 0.0


@dataclass(frozen=True)
class SamplerReport:
    feature: str
    edges: list[float]  # in-range bin edges; counts below include under- and overflow
    bins: list[str]
    item_counts: list[int]
    bin_weights: list[float]
    expected_counts: list[float]
    sampled_counts: list[int]
    n_draws: int
    ratio_before: float  # rarest / commonest non-empty bin of the items
    ratio_after_expected: float
    ratio_after_sampled: float
    alpha: float
    max_weight_ratio: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _bin_labels(spec: BinSpec) -> list[str]:
    e = spec.edges
    return [f"<{e[0]:g}"] + [f"[{a:g},{b:g})" for a, b in pairwise(e)] + [f">={e[-1]:g}"]


class SpeedBalancedSampler(Sampler[int]):
    """Draws item indices with replacement, weighted to flatten the histogram of ``values``.

    Deterministic: epoch ``k`` of seed ``s`` always yields the same indices. Each ``__iter__``
    uses the current epoch and advances it; ``state_dict`` / ``load_state_dict`` resume exactly.
    """

    def __init__(
        self,
        values: np.ndarray,
        spec: BinSpec,
        *,
        alpha: float = 1.0,
        max_weight_ratio: float = 50.0,
        num_samples: int | None = None,
        seed: int = 0,
        feature: str = "speed",
    ):
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 1 or values.size == 0:
            raise ValueError("the sampler needs a non-empty 1-d array of per-item values")
        if alpha < 0 or max_weight_ratio < 1:
            raise ValueError(
                f"need alpha >= 0 and max_weight_ratio >= 1 ({alpha}, {max_weight_ratio})"
            )
        self.spec = spec
        self.feature = feature
        self.alpha = alpha
        self.max_weight_ratio = max_weight_ratio
        self.bin_of = spec.bin_index(values)
        self.counts = np.bincount(self.bin_of, minlength=spec.bins + 2)
        self.per_bin = bin_weights(self.counts, alpha, max_weight_ratio)
        weights = self.per_bin[self.bin_of]
        self.weights = weights / weights.sum()
        self.num_samples = int(num_samples or values.size)
        self.seed = int(seed)
        self.epoch = 0

    def __len__(self) -> int:
        return self.num_samples

    def indices(self, epoch: int, n: int | None = None) -> np.ndarray:
        rng = np.random.default_rng([self.seed, epoch])
        return rng.choice(self.weights.size, size=n or self.num_samples, p=self.weights)

    def __iter__(self) -> Iterator[int]:
        drawn = self.indices(self.epoch)
        self.epoch += 1
        return iter(drawn.tolist())

    def state_dict(self) -> dict[str, int]:
        return {"seed": self.seed, "epoch": self.epoch}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.seed, self.epoch = int(state["seed"]), int(state["epoch"])

    def report(self, n_draws: int = 200_000, epoch: int = 0) -> SamplerReport:
        """Histogram of the items, the weights, and what sampling makes of it."""
        support = self.counts > 0
        expected = self.counts * self.per_bin
        expected = expected / expected.sum() * n_draws
        drawn = self.indices(epoch, n_draws)
        sampled = np.bincount(self.bin_of[drawn], minlength=self.counts.size)
        return SamplerReport(
            feature=self.feature,
            edges=self.spec.edges.tolist(),
            bins=_bin_labels(self.spec),
            item_counts=self.counts.tolist(),
            bin_weights=(self.per_bin / self.per_bin[support].min()).tolist(),
            expected_counts=expected.tolist(),
            sampled_counts=sampled.tolist(),
            n_draws=n_draws,
            ratio_before=ratio(self.counts, support),
            ratio_after_expected=ratio(expected, support),
            ratio_after_sampled=ratio(sampled, support),
            alpha=self.alpha,
            max_weight_ratio=self.max_weight_ratio,
        )


def sampler_for(
    dataset, settings=None, spec: BinSpec | None = None, **kwargs: Any
) -> SpeedBalancedSampler:
    """A sampler over a ``WindowDataset``'s windows with the store's speed bins and settings."""
    from runlab.datasets.store_config import load_store_config

    cfg = load_store_config()
    s = settings or cfg.sampler
    bins = spec or cfg.bins[s.feature]
    values = dataset.window_speeds() if s.feature == "speed" else _feature(dataset, s.feature)
    opts = {
        "alpha": s.alpha,
        "max_weight_ratio": s.max_weight_ratio,
        "feature": s.feature,
        **kwargs,
    }
    return SpeedBalancedSampler(values, bins, **opts)


def _feature(dataset, name: str) -> np.ndarray:
    column = {"vx": 0, "vy": 1, "wz": 2}[name]
    return dataset.window_means(dataset.command[:, column].astype(np.float64))
