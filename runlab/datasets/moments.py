"""Feature means and variances that merge exactly: (count, mean, M2) with Chan's parallel update.

Each clip's moments are stored once; a version's (or a split's) statistics are the merge of its
clips', so z-scoring with training statistics never needs a pass over the frames.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Moments:
    count: int
    mean: np.ndarray  # (D,) float64
    m2: np.ndarray  # (D,) float64: sum of squared deviations from the mean

    @classmethod
    def empty(cls, dim: int) -> Moments:
        return cls(0, np.zeros(dim), np.zeros(dim))

    @classmethod
    def of(cls, values: np.ndarray) -> Moments:
        """Moments of the rows of ``values`` (N, D), computed in float64 (two-pass, stable)."""
        x = np.asarray(values, dtype=np.float64)
        if x.ndim != 2:
            raise ValueError(f"expected (N, D) values, got shape {x.shape}")
        if x.shape[0] == 0:
            return cls.empty(x.shape[1])
        mean = x.mean(axis=0)
        return cls(int(x.shape[0]), mean, ((x - mean) ** 2).sum(axis=0))

    def merge(self, other: Moments) -> Moments:
        """Chan et al. (1979): combine two disjoint samples' moments."""
        if self.mean.shape != other.mean.shape:
            raise ValueError(
                f"cannot merge moments of dims {self.mean.shape} and {other.mean.shape}"
            )
        if other.count == 0:
            return self
        if self.count == 0:
            return other
        n = self.count + other.count
        delta = other.mean - self.mean
        mean = self.mean + delta * (other.count / n)
        m2 = self.m2 + other.m2 + delta**2 * (self.count * other.count / n)
        return Moments(n, mean, m2)

    @property
    def variance(self) -> np.ndarray:
        """Population variance (ddof 0); NaN for an empty sample."""
        return self.m2 / self.count if self.count else np.full_like(self.mean, np.nan)

    def std(self, floor: float = 0.0) -> np.ndarray:
        return np.maximum(np.sqrt(self.variance), floor)


def merge_all(items: Iterable[Moments], dim: int) -> Moments:
    out = Moments.empty(dim)
    for m in items:
        out = out.merge(m)
    return out
