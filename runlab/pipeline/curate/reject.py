"""Rejection rules: every rule a clip breaks becomes a stored reason, ``"<rule>: <why>"``.

Rejected clips stay in the store (``accepted = false``) so nothing is ever dropped silently and a
stricter or looser setting is one curate run away.
"""

from __future__ import annotations

import math
from typing import Any

from runlab.pipeline.curate.config import CurateConfig


def _number(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


def metric_reasons(row: dict[str, Any], config: CurateConfig) -> list[str]:
    reasons = []
    for rule in config.metric_rules:
        value = _number(row.get(rule.column))
        if value is None:
            if config.reject["missing_metric"] == "reject":
                reasons.append(f"{rule.column}: missing")
            continue
        if rule.max is not None and value > rule.max:
            reasons.append(f"{rule.column}: {value:.4g} > {rule.max:g} (max)")
        if rule.min is not None and value < rule.min:
            reasons.append(f"{rule.column}: {value:.4g} < {rule.min:g} (min)")
    return reasons


def reject_reasons(row: dict[str, Any], config: CurateConfig) -> list[str]:
    """All reasons to reject a curated clip row (empty: accepted)."""
    if row.get("status") != "ok":
        return [f"retarget_failed: {row.get('error') or 'no error recorded'}"]
    r = config.reject
    reasons = metric_reasons(row, config)
    duration = _number(row.get("duration"))
    if duration is not None and duration < r["min_duration_s"]:
        reasons.append(f"duration_s: {duration:.3g} < {r['min_duration_s']:g} (min)")
    speed = _number(row.get("speed_max"))
    if speed is not None and speed > r["max_speed_m_s"]:
        reasons.append(f"speed_max_m_s: {speed:.3g} > {r['max_speed_m_s']:g} (max)")
    if row.get("motion_class") not in r["allowed_classes"]:
        reasons.append(f"motion_class: {row.get('motion_class')} not in {r['allowed_classes']}")
    return reasons
