"""What a training run's progress bar says besides the count: speed and the learning curve.

A long CPU run is left alone for hours, so one line has to answer "is it still learning?":
environment steps per second over the last iterations, the mean episode length and falls per
100 environment-seconds so far, and a sparkline of the episode length over the whole run.
"""

from __future__ import annotations

from typing import Any

from rich.progress import ProgressColumn, Task
from rich.text import Text

_BARS = "▁▂▃▄▅▆▇█"
RECENT = 20  # iterations the speed and the current values average over


def sparkline(values: list[float], width: int = 24) -> str:
    """``values`` in ``width`` equal bins (means), drawn between their own minimum and maximum."""
    values = [v for v in values if v == v]  # drop NaN
    if not values:
        return ""
    bins = min(width, len(values))
    means = []
    for b in range(bins):
        chunk = values[b * len(values) // bins : (b + 1) * len(values) // bins]
        means.append(sum(chunk) / len(chunk))
    lo, hi = min(means), max(means)
    span = hi - lo
    return "".join(
        _BARS[int((m - lo) / span * (len(_BARS) - 1))] if span > 0 else _BARS[0] for m in means
    )


def training_status(history: list[dict[str, Any]], env_seconds_per_iteration: float) -> str:
    """One line from a run's ``history.json`` rows (see ``runlab.policy.train``)."""
    if not history:
        return ""
    recent = history[-RECENT:]
    first = history[-RECENT - 1] if len(history) > RECENT else None
    steps = recent[-1]["env_steps"] - (first["env_steps"] if first else 0)
    wall = recent[-1]["wall_s"] - (first["wall_s"] if first else 0.0)
    speed = steps / wall if wall > 0 else 0.0
    lengths = [r["mean_episode_length_s"] for r in history if r.get("mean_episode_length_s")]
    now = [r for r in recent if r.get("episodes_finished")]
    episodes = sum(r["episodes_finished"] for r in now)
    falls = sum((r.get("fall_fraction") or 0.0) * r["episodes_finished"] for r in now)
    env_seconds = len(recent) * env_seconds_per_iteration
    parts = [f"{speed:,.0f} steps/s"]
    if lengths:
        parts.append(f"episode {lengths[-1]:.1f} s")
    if env_seconds:
        parts.append(f"falls/100 s {100.0 * falls / env_seconds:.1f}")
    if episodes == 0 and not lengths:
        parts.append("no episode ended yet")
    curve = sparkline(lengths)
    if curve:
        parts.append(f"length {curve}")
    return " · ".join(parts)


class StatusColumn(ProgressColumn):
    """Renders a task's ``status`` field (empty for tasks that have none)."""

    def render(self, task: Task) -> Text:
        return Text(str(task.fields.get("status", "")), style="cyan")
