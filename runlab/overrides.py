"""The one ``--set section.key=value`` language of every stage, checked against a schema.

Keys are dotted paths of any depth. Values are TOML values (``4``, ``0.5``, ``true``, ``"x"``,
``[1, 2]``, ``{a = 1}``); JSON is accepted for tables and lists, and a bare word is a string
only where the setting is one. Every key must be in the schema and every value of its type, so
a typo or a wrong type is one ``ConfigError`` when the stage starts, never a dead key or a
failure deep inside a run.
"""

from __future__ import annotations

import copy
import difflib
import json
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from runlab.config import ConfigError
from runlab.config_schema import Open, Schema, dotted_keys

Overrides = Iterable[str] | Mapping[str, Any] | None


def parse_item(item: str, example: str = "section.key=value") -> tuple[tuple[str, ...], str]:
    """``a.b.c=text`` into the key path and the value text."""
    key, sep, text = item.partition("=")
    path = tuple(p.strip().strip('"') for p in key.strip().split("."))
    if not sep or not all(path):
        raise ConfigError(f"--set {item}: expected KEY=VALUE, e.g. --set {example}")
    return path, text.strip()


def parse_value(text: str, template: Any) -> Any:
    """A value as TOML, else JSON, else (where the setting is a string) the bare text."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        pass
    if isinstance(template, str):
        return text
    raise _Mismatch(_expected(template) if template is not None else "expected a TOML value")


class _Mismatch(Exception):
    """A value that does not fit its setting; the caller adds the key."""


def _expected(template: Any) -> str:
    if isinstance(template, bool):
        return "expected true or false"
    if isinstance(template, int):
        return "expected an integer"
    if isinstance(template, float):
        return "expected a number"
    if isinstance(template, str):
        return "expected a string"
    if isinstance(template, list):
        return "expected a list, e.g. [1, 2]"
    return "expected a table, e.g. {key = 1}"


def _typed(value: Any, template: Any, path: tuple[str, ...], schema: Schema, item: str) -> Any:
    """``value`` checked (and ints widened to floats) against ``template``."""
    where = ".".join(path)
    at = "" if where == item.partition("=")[0].strip() else f"{where}: "  # a part of the value

    def mismatch() -> ConfigError:
        return ConfigError(f"--set {item}: {at}{_expected(template)}")

    if template is None:
        return value
    if isinstance(template, Open):
        if not isinstance(value, dict):
            raise ConfigError(f"--set {item}: {at}expected a table, e.g. {{key = 1}}")
        return {k: _typed(v, template.value, (*path, k), schema, item) for k, v in value.items()}
    if isinstance(template, dict):
        if not isinstance(value, dict):
            raise mismatch()
        out = {}
        for k, v in value.items():
            if k not in template:
                raise _unknown((*path, k), schema, item)
            out[k] = _typed(v, template[k], (*path, k), schema, item)
        return out
    if isinstance(template, list):
        if not isinstance(value, list | tuple):
            raise mismatch()
        inner = template[0] if template else None
        return [_typed(v, inner, (*path, str(i)), schema, item) for i, v in enumerate(value)]
    if isinstance(template, bool):
        if not isinstance(value, bool):
            raise mismatch()
        return value
    if isinstance(template, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise mismatch()
        return value
    if isinstance(template, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise mismatch()
        return float(value)
    if isinstance(template, str) and not isinstance(value, str):
        raise mismatch()
    return value


def _unknown(path: tuple[str, ...], schema: Schema, item: str) -> ConfigError:
    dotted = ".".join(path)
    known = dotted_keys(schema.template)
    near = difflib.get_close_matches(dotted, known, n=3, cutoff=0.6)
    if not near:  # nothing close: the keys next to it
        parent = ".".join(path[:-1])
        near = [k for k in known if k.rpartition(".")[0] == parent][:8]
    hint = f"; nearest: {', '.join(near)}" if near else ""
    return ConfigError(f"--set {item}: {schema.file_for(path)} has no key {dotted!r}{hint}")


def _template_at(path: tuple[str, ...], schema: Schema, item: str) -> Any:
    """The template of the setting at ``path`` (below an open table: the table's value template)."""
    node: Any = schema.template
    for i, part in enumerate(path):
        if isinstance(node, Open):
            node = node.value
            continue
        if not isinstance(node, dict):
            where = ".".join(path[:i])
            raise ConfigError(f"--set {item}: {where} is a single setting, not a table")
        if part not in node:
            raise _unknown(path, schema, item)
        node = node[part]
    return node


def _items(overrides: Overrides, schema: Schema) -> list[tuple[str, tuple[str, ...], Any, bool]]:
    """(item as written, key path, value or its text, whether the value is still text)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):  # the Python API: dotted keys to values
        out = []
        for key, value in overrides.items():
            path, _ = parse_item(f"{key}=", schema.example)
            out.append((f"{key}={json.dumps(value, default=str)}", path, value, False))
        return out
    if isinstance(overrides, str):
        overrides = [overrides]
    return [(item, *parse_item(item, schema.example), True) for item in overrides]


def apply_overrides(raw: dict[str, Any], overrides: Overrides, schema: Schema) -> dict[str, Any]:
    """A copy of ``raw`` with every override checked against ``schema`` and set. A table value
    is merged into the table it names (an open table is replaced)."""
    out = copy.deepcopy(raw)
    for item, path, value, is_text in _items(overrides, schema):
        template = _template_at(path, schema, item)
        if is_text:
            try:
                value = parse_value(value, template)
            except _Mismatch as exc:
                raise ConfigError(f"--set {item}: {exc}") from None
            if isinstance(template, str) and not isinstance(value, str | list | dict):
                value = item.partition("=")[2].strip()  # a bare word TOML reads as a number
        value = _typed(value, template, path, schema, item)
        _set(out, path, value, merge_table=isinstance(template, dict))
    return out


def check_overrides(overrides: Overrides, schema: Schema) -> None:
    """Raise the ``ConfigError`` that applying ``overrides`` would, without a configuration."""
    apply_overrides({}, overrides, schema)


def _set(raw: dict[str, Any], path: tuple[str, ...], value: Any, merge_table: bool) -> None:
    node = raw
    for part in path[:-1]:
        if not isinstance(node.get(part), dict):
            node[part] = {}  # a table the file leaves to its defaults
        node = node[part]
    leaf = path[-1]
    if merge_table and isinstance(value, dict) and isinstance(node.get(leaf), dict):
        node[leaf] = deep_merge(node[leaf], value)
    else:
        node[leaf] = value


def deep_merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    """``top`` over ``base``, tables merged key by key at every depth (neither is modified)."""
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out
