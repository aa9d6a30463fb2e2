"""Configuration as data: TOML files under ``assets/`` and a stable hash of their content."""

from __future__ import annotations

import hashlib
import json
import tomllib
from pathlib import Path
from typing import Any

from runlab.paths import ASSETS


class ConfigError(ValueError):
    """A configuration file is missing or does not have the expected form."""


def load_toml(name: str | Path) -> dict[str, Any]:
    """Load ``assets/<name>`` (or an absolute path) as a dict."""
    path = Path(name)
    if not path.is_absolute():
        path = ASSETS / path
    if not path.is_file():
        raise ConfigError(f"configuration file not found: {path}")
    with path.open("rb") as f:
        try:
            return tomllib.load(f)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: invalid TOML: {exc}") from exc


def config_hash(config: Any) -> str:
    """sha256 of a canonical JSON form, so key order and formatting do not matter."""
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()
