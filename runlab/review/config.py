"""The review configuration (``assets/review.toml``): view settings as data, overridable by key."""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml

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


def parse_value(text: str) -> Any:
    """A command-line value: JSON when it parses (numbers, lists, booleans), else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def load_review_config(overrides: list[str] | None = None) -> ReviewConfig:
    """``assets/review.toml`` with ``KEY=VALUE`` overrides; an unknown key is an error, so a typo
    never silently changes nothing."""
    raw = copy.deepcopy(load_toml(REVIEW_CONFIG))
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. clips.count=10")
        key, value = item.split("=", 1)
        *parents, leaf = key.strip().split(".")
        node = raw
        for part in parents:
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"--set {key}: {REVIEW_CONFIG} has no section {part!r}")
            node = node[part]
        if leaf not in node:
            raise ConfigError(f"--set {key}: {REVIEW_CONFIG} has no key {leaf!r}")
        node[leaf] = parse_value(value)
    return ReviewConfig(raw)
