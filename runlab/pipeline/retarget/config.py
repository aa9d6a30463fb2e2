"""The retarget configuration (``assets/retarget/g1.toml``) as typed objects."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml
from runlab.config_schema import Open, Schema, file_label, merge, template_of
from runlab.overrides import Overrides, apply_overrides

DEFAULT_CONFIG = "retarget/g1.toml"


@dataclass(frozen=True)
class BodyMapEntry:
    human: str
    robot: str
    chain_parent: str  # "" for the root
    scale_group: str
    position_cost: float
    orientation_cost: float
    foot: str | None = None  # "left" / "right" for the bodies that carry a sole


def _swap(name: str) -> str:
    return "right_" + name[5:] if name.startswith("left_") else name


@dataclass(frozen=True)
class RetargetConfig:
    raw: dict[str, Any]
    bodies: tuple[BodyMapEntry, ...]

    @property
    def hash(self) -> str:
        return config_hash(self.raw)

    def section(self, name: str) -> dict[str, Any]:
        try:
            return self.raw[name]
        except KeyError:
            raise ConfigError(f"retarget config has no [{name}] section") from None

    def body(self, human: str) -> BodyMapEntry:
        for entry in self.bodies:
            if entry.human == human:
                return entry
        raise KeyError(human)

    @property
    def feet(self) -> dict[str, BodyMapEntry]:
        return {b.foot: b for b in self.bodies if b.foot}


def retarget_schema(path: str | Path = DEFAULT_CONFIG) -> Schema:
    """The file's keys plus the settings the IK reads with a default (and the body map's)."""
    optional = {
        "ik": {"extrapolate_warm_start": True, "posture_joint_costs": Open(0.0)},
        "body": [template_of(BodyMapEntry)],
    }
    return Schema(merge(load_toml(path), optional), file_label(path), example="ik.max_iterations=4")


def load_retarget_config(
    path: str | Path = DEFAULT_CONFIG, overrides: Overrides = None
) -> RetargetConfig:
    """Load the TOML with ``--set`` overrides (``ik.max_iterations=4``, or a mapping of dotted
    keys to values), each checked against :func:`retarget_schema`."""
    raw = apply_overrides(load_toml(path), overrides, retarget_schema(path))
    return config_from_raw(raw, str(path))


def _check_import(raw: dict[str, Any], path: str) -> None:
    """The imported-motion settings, checked before any clip is read."""
    take = raw.get("import", {}).get("take_code", "")
    try:
        re.compile(take)
    except re.error as exc:
        raise ConfigError(f"{path}: [import] take_code {take!r} is not a regex: {exc}") from exc
    rep = raw.get("import_repair", {})
    for key in ("tolerance_m", "max_offset_m", "max_lift_m", "lift_smooth_s"):
        if key in rep and not float(rep[key]) >= 0:
            raise ConfigError(f"{path}: [import_repair] {key} must be >= 0, got {rep[key]!r}")
    lift, tolerance = float(rep.get("max_lift_m", 0)), float(rep.get("tolerance_m", 0))
    if rep.get("floor_lift") and lift <= tolerance:
        raise ConfigError(f"{path}: [import_repair] max_lift_m must exceed tolerance_m")


def config_from_raw(raw: dict[str, Any], path: str = "<config>") -> RetargetConfig:
    """Expand a raw config (mirror the left-side bodies, order chains parents-first)."""
    _check_import(raw, path)
    entries: list[BodyMapEntry] = []
    for spec in raw.get("body", []):
        try:
            entry = BodyMapEntry(**spec)
        except TypeError as exc:
            raise ConfigError(f"{path}: bad [[body]] entry {spec}: {exc}") from exc
        entries.append(entry)
        if raw.get("mirror_left_bodies") and entry.human.startswith("left_"):
            entries.append(
                BodyMapEntry(
                    human=_swap(entry.human),
                    robot=_swap(entry.robot),
                    chain_parent=_swap(entry.chain_parent),
                    scale_group=entry.scale_group,
                    position_cost=entry.position_cost,
                    orientation_cost=entry.orientation_cost,
                    foot="right" if entry.foot else None,
                )
            )
    names = [e.human for e in entries]
    for e in entries:
        if e.chain_parent and e.chain_parent not in names:
            raise ConfigError(f"{path}: body {e.human!r} hangs from unmapped {e.chain_parent!r}")
    # Parents before children, so chains can be accumulated in one pass.
    ordered: list[BodyMapEntry] = []
    while len(ordered) < len(entries):
        placed = {o.human for o in ordered}
        ready = [
            e
            for e in entries
            if e not in ordered and (not e.chain_parent or e.chain_parent in placed)
        ]
        if not ready:
            raise ConfigError(f"{path}: the body map's chains contain a cycle")
        ordered.extend(ready)
    return RetargetConfig(raw=raw, bodies=tuple(ordered))
