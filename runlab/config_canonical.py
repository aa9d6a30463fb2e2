"""A configuration's identity: its typed values with every default filled in.

A run name or a stage's up-to-date signature hashes this, not the file's text or its parsed keys,
so writing down a documented key at its default value neither renames a run nor reruns a stage,
while a changed value does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import Any

from runlab.config import config_hash


def canonical(value: Any) -> Any:
    """Plain JSON-ready values of a typed configuration: a dataclass as every field of it (the
    defaults too; a ``raw`` copy of the file is left out: the fields are what it means), or what
    its ``canonical()`` method returns where the typed object keeps the file's dict."""
    own = getattr(value, "canonical", None)
    if callable(own) and not isinstance(value, type):
        return canonical(own())
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: canonical(getattr(value, f.name)) for f in fields(value) if f.name != "raw"}
    if isinstance(value, Mapping):
        return {str(k): canonical(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [canonical(v) for v in value]
    return value


def canonical_hash(config: Any) -> str:
    """sha256 of :func:`canonical`: the hash of a configuration's meaning."""
    return config_hash(canonical(config))
