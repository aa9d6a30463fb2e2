"""What a configuration may hold, so a ``--set`` override is checked before anything runs.

A schema is a *template*: the configuration file's own values merged with the defaults of the
typed objects (dataclasses) the stage loads them into, so a key the file leaves to a default is
still a key. A leaf's expected type is the type of its template value; ``None`` accepts any
value. A table whose keys are names the user picks (joint patterns, variant names) is ``Open``,
with one template for all of its values.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Open:
    """A table of free keys; every value is checked against ``value`` (``None``: any value)."""

    value: Any = None


@dataclass(frozen=True)
class Schema:
    """A template plus the file (or files, by top-level key) it describes, named in messages."""

    template: dict[str, Any]
    file: str
    files: Mapping[str, str] = field(default_factory=dict)
    example: str = "section.key=value"

    def file_for(self, path: tuple[str, ...]) -> str:
        return self.files.get(path[0], self.file) if path else self.file


def file_label(name: str | Path) -> str:
    """How messages name a configuration file: ``assets/<name>``, or the path given."""
    return str(name) if Path(name).is_absolute() else f"assets/{name}"


def template_of(cls: type) -> dict[str, Any]:
    """A dataclass's defaults as a template; fields without a default are not settings."""
    out: dict[str, Any] = {}
    for f in fields(cls):
        if f.default is not MISSING:
            value = f.default
        elif f.default_factory is not MISSING:
            value = f.default_factory()
        else:
            continue
        out[f.name] = _plain(value)
    return out


def _plain(value: Any) -> Any:
    if is_dataclass(value) and not isinstance(value, type):
        return template_of(type(value))
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def merge(*templates: Any) -> Any:
    """The union of templates: tables by key, lists of tables into one table of every key seen;
    on a leaf the later template wins, and ``Open`` wins over a plain table."""
    out: Any = None
    for t in templates:
        out = t if out is None else _merge2(out, t)
    return out


def _merge2(a: Any, b: Any) -> Any:
    if isinstance(b, Open):
        if b.value is None and isinstance(a, dict) and a:
            return Open(merge(*a.values()))
        return b
    if isinstance(a, Open):
        return a if isinstance(b, dict) else b
    if isinstance(a, dict) and isinstance(b, dict):
        out = dict(a)
        for key, value in b.items():
            out[key] = _merge2(out[key], value) if key in out else value
        return out
    if isinstance(a, list) and isinstance(b, list):
        items = [*a, *b]
        if any(isinstance(i, dict) for i in items):
            return [merge(*(i for i in items if isinstance(i, dict)))]
        return b or a
    return a if b is None else b


def dotted_keys(template: Any, prefix: str = "") -> list[str]:
    """Every table and setting of a template as a dotted name (not inside lists or open tables)."""
    out: list[str] = []
    if isinstance(template, dict):
        for key, value in template.items():
            name = f"{prefix}{key}"
            out.append(name)
            out.extend(dotted_keys(value, f"{name}."))
    return out
