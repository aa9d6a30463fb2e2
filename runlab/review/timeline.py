"""The two timelines every review recording uses: ``time`` (seconds) and ``frame`` (index).

Everything time-varying is sent in columns against these (``send_columns``), one call per entity
for a whole clip, never one ``log`` call per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr

TIME = "time"
FRAME = "frame"


@dataclass(frozen=True)
class Timeline:
    t: np.ndarray  # (T,) seconds
    frame: np.ndarray | None = None  # (T,) frame numbers; default 0..T-1

    @classmethod
    def at_rate(cls, n: int, fps: float, start: float = 0.0) -> Timeline:
        if n < 1 or fps <= 0:
            raise ValueError(f"a timeline needs n >= 1 frames at a positive rate, got {n} @ {fps}")
        return cls(start + np.arange(n) / float(fps))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def frames(self) -> np.ndarray:
        return np.arange(len(self)) if self.frame is None else np.asarray(self.frame)

    def subset(self, index: np.ndarray) -> Timeline:
        """The rows ``index`` of this timeline (their frame numbers kept)."""
        return Timeline(np.asarray(self.t)[index], self.frames[index])

    def columns(self) -> list[rr.TimeColumn]:
        return [
            rr.TimeColumn(TIME, duration=np.asarray(self.t, dtype=np.float64)),
            rr.TimeColumn(FRAME, sequence=self.frames.astype(np.int64)),
        ]


def send_scalars(
    rec: rr.RecordingStream,
    path: str,
    timeline: Timeline,
    values: np.ndarray,
    names: list[str] | tuple[str, ...] | None = None,
) -> None:
    """A (T,) or (T, S) series as one column send; ``names`` label the S lines in the legend."""
    values = np.asarray(values, dtype=np.float64)
    if values.shape[0] != len(timeline):
        raise ValueError(f"{path}: {values.shape[0]} values for {len(timeline)} frames")
    rec.send_columns(path, indexes=timeline.columns(), columns=rr.Scalars.columns(scalars=values))
    if names:
        rec.log(path, rr.SeriesLines(names=list(names)), static=True)
