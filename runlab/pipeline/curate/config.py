"""Curation settings from ``assets/curate.toml``, with ``--set key=value`` overrides."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml
from runlab.config_schema import Open, Schema, file_label, merge
from runlab.datasets.schema import CLIPS_SCHEMA
from runlab.overrides import Overrides, apply_overrides

CURATE_CONFIG = "curate.toml"
CLASSES = ("stand", "walk", "run", "turn", "mixed", "other")


@dataclass(frozen=True)
class MetricRule:
    column: str
    max: float | None = None
    min: float | None = None


@dataclass(frozen=True)
class CurateConfig:
    raw: dict[str, Any]
    # The simulator's configuration hash when the physics check is on: new gains re-curate.
    sim_hash: str = ""

    @property
    def hash(self) -> str:
        return config_hash({**self.raw, "sim": self.sim_hash} if self.sim_hash else self.raw)

    @property
    def command(self) -> dict[str, Any]:
        return self.raw["command"]

    @property
    def classify(self) -> dict[str, Any]:
        return self.raw["classify"]

    @property
    def reject(self) -> dict[str, Any]:
        return self.raw["reject"]

    @property
    def mirror(self) -> dict[str, Any]:
        return self.raw["mirror"]

    @property
    def max_frames(self) -> int:
        return int(self.raw["batch"]["max_frames"])

    @property
    def metric_rules(self) -> list[MetricRule]:
        highs, lows = self.reject.get("max", {}), self.reject.get("min", {})
        return [
            MetricRule(column, highs.get(column), lows.get(column))
            for column in sorted({*highs, *lows})
        ]


def curate_schema() -> Schema:
    """The file's keys; ``[reject.max]`` and ``[reject.min]`` take any clips column (checked in
    :func:`validate`) with a number."""
    optional = {"reject": {"max": Open(0.0), "min": Open(0.0)}}
    return Schema(
        merge(load_toml(CURATE_CONFIG), optional),
        file_label(CURATE_CONFIG),
        example="reject.max_speed_m_s=3.5",
    )


def validate(raw: dict[str, Any]) -> None:
    for section in ("command", "classify", "reject", "mirror", "batch"):
        if section not in raw:
            raise ConfigError(f"assets/{CURATE_CONFIG}: missing section [{section}]")
    bad = [c for c in raw["reject"].get("allowed_classes", []) if c not in CLASSES]
    if bad:
        raise ConfigError(f"[reject] allowed_classes {bad} are not classes {CLASSES}")
    if raw["reject"].get("missing_metric") not in ("pass", "reject"):
        raise ConfigError("[reject] missing_metric must be 'pass' or 'reject'")
    columns = set(CLIPS_SCHEMA.names)
    for bound in ("max", "min"):
        for column in raw["reject"].get(bound, {}):
            if column not in columns:
                near = ", ".join(difflib.get_close_matches(column, sorted(columns), 3)) or "-"
                raise ConfigError(
                    f"[reject.{bound}] {column!r} is not a clips column; nearest: {near}"
                )
    feas = raw["reject"].get("feasibility", {})
    if feas and not 0 <= float(feas.get("min_s", 0)) <= float(feas.get("max_s", 0)):
        raise ConfigError("[reject.feasibility] needs 0 <= min_s <= max_s")
    c = raw["classify"]
    if not 0 < c["run_max_duty"] < c["stand_min_duty"] <= 1:
        raise ConfigError("[classify] need 0 < run_max_duty < stand_min_duty <= 1")
    if not float(raw["command"]["cutoff_hz"]) > 0:
        raise ConfigError("[command] cutoff_hz must be positive")


def load_curate_config(overrides: Overrides = None) -> CurateConfig:
    """``assets/curate.toml`` with ``--set`` overrides (strings, or dotted keys to values)."""
    raw = apply_overrides(load_toml(CURATE_CONFIG), overrides, curate_schema())
    validate(raw)
    if raw["reject"].get("feasibility", {}).get("enabled", False):
        from runlab.pipeline.curate.feasibility import sim_settings_hash

        return CurateConfig(raw, sim_settings_hash())
    return CurateConfig(raw)
