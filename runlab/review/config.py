"""The review configuration (``assets/review.toml``): view settings as data, overridable by key."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml
from runlab.config_schema import Schema, file_label
from runlab.overrides import Overrides, apply_overrides

REVIEW_CONFIG = "review.toml"


@dataclass(frozen=True)
class ReviewConfig:
    raw: dict[str, Any]

    def section(self, name: str) -> dict[str, Any]:
        if name not in self.raw:
            raise ConfigError(f"{REVIEW_CONFIG} has no [{name}] section")
        return self.raw[name]

    def color(self, name: str) -> tuple[int, int, int, int]:
        rgba = self.section("colors").get(name)
        if rgba is None or len(rgba) != 4:
            raise ConfigError(f"{REVIEW_CONFIG}: colors.{name} must be [r, g, b, a]")
        return tuple(int(c) for c in rgba)  # type: ignore[return-value]

    @property
    def hash(self) -> str:
        return config_hash(self.raw)


def review_schema() -> Schema:
    return Schema(load_toml(REVIEW_CONFIG), file_label(REVIEW_CONFIG), example="clips.count=10")


def load_review_config(overrides: Overrides = None) -> ReviewConfig:
    """``assets/review.toml`` with ``--set`` overrides; an unknown key is an error, so a typo
    never silently changes nothing."""
    return ReviewConfig(apply_overrides(load_toml(REVIEW_CONFIG), overrides, review_schema()))
