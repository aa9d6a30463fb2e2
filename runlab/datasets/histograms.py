"""Fixed-bin histograms: counts that add up exactly across clips and versions.

Counts carry an underflow and an overflow bin so that no sample is ever dropped: the stored list is
``[below lo, bin 0, ..., bin n-1, at or above hi]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BinSpec:
    lo: float
    hi: float
    bins: int

    def __post_init__(self) -> None:
        if not (self.hi > self.lo and self.bins > 0):
            raise ValueError(f"bad histogram bins: lo={self.lo} hi={self.hi} bins={self.bins}")

    @property
    def edges(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.bins + 1)

    @property
    def width(self) -> float:
        return (self.hi - self.lo) / self.bins

    def as_dict(self) -> dict[str, float | int]:
        return {"lo": self.lo, "hi": self.hi, "bins": self.bins}

    def bin_index(self, values: np.ndarray) -> np.ndarray:
        """Index into the stored counts (0 = underflow, bins + 1 = overflow) of each value."""
        values = np.asarray(values, dtype=np.float64)
        if not np.isfinite(values).all():
            raise ValueError("histogram values must be finite")
        idx = np.floor((values - self.lo) / self.width).astype(np.int64)
        return np.clip(idx, -1, self.bins) + 1

    def counts(self, values: np.ndarray) -> np.ndarray:
        """Stored counts (bins + 2,) of ``values``."""
        return np.bincount(self.bin_index(values).ravel(), minlength=self.bins + 2)


@dataclass(frozen=True)
class Histogram:
    """A histogram with its bins: ``counts`` are the n in-range bins; out-of-range kept apart."""

    name: str
    spec: BinSpec
    counts: np.ndarray  # (bins,)
    underflow: int
    overflow: int

    @classmethod
    def from_stored(cls, name: str, spec: BinSpec, stored: np.ndarray) -> Histogram:
        stored = np.asarray(stored, dtype=np.int64)
        if stored.shape != (spec.bins + 2,):
            raise ValueError(f"histogram {name}: {stored.shape[0]} counts for {spec.bins} bins + 2")
        return cls(name, spec, stored[1:-1].copy(), int(stored[0]), int(stored[-1]))

    @property
    def edges(self) -> np.ndarray:
        return self.spec.edges

    @property
    def total(self) -> int:
        return int(self.counts.sum()) + self.underflow + self.overflow

    def rarest_to_commonest(self) -> float:
        """min / max over the non-empty bins (1 is flat); 0 when the histogram is empty."""
        nonzero = self.counts[self.counts > 0]
        return float(nonzero.min() / nonzero.max()) if nonzero.size else 0.0

    def as_dict(self) -> dict[str, object]:
        return {
            "name": self.name,
            "edges": self.edges.tolist(),
            "counts": self.counts.tolist(),
            "underflow": self.underflow,
            "overflow": self.overflow,
            "total": self.total,
        }
