"""Known BVH skeletons (``assets/formats/bvh_skeletons.toml``): recognition, units, name map."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from runlab.config import ConfigError, load_toml

CONFIG = "formats/bvh_skeletons.toml"
REQUIRED_TARGETS = ("pelvis", "left_hip", "right_hip")


@dataclass(frozen=True)
class BvhSkeleton:
    name: str
    detect: tuple[str, ...]
    unit_to_m: float
    names: dict[str, str]  # BVH joint -> SMPL joint
    subject_pattern: str = ""
    rest_pose: dict[str, tuple[float, float, float]] = field(default_factory=dict)  # degrees

    def matches(self, joint_names: set[str]) -> bool:
        return set(self.detect) <= joint_names

    def subject(self, path: Path) -> str:
        match = re.search(self.subject_pattern, path.stem) if self.subject_pattern else None
        return match.group(1) if match and match.groups() else path.parent.name

    def source_joint(self, target: str) -> str:
        return next(src for src, dst in self.names.items() if dst == target)


def _angles(values: Any) -> tuple[float, float, float]:
    """Three rotation angles in degrees (a ValueError for any other count)."""
    x, y, z = (float(a) for a in values)
    return x, y, z


def _skeleton(name: str, spec: dict[str, Any]) -> BvhSkeleton:
    where = f"{CONFIG}: [{name}]"
    try:
        skel = BvhSkeleton(
            name=name,
            detect=tuple(spec["detect"]),
            unit_to_m=float(spec["unit_to_m"]),
            names=dict(spec["names"]),
            subject_pattern=str(spec.get("subject_pattern", "")),
            rest_pose={k: _angles(v) for k, v in spec.get("rest_pose", {}).items()},
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: missing or malformed entry ({exc!r})") from exc
    if not skel.detect or skel.unit_to_m <= 0:
        raise ConfigError(f"{where}: needs a non-empty detect list and a positive unit_to_m")
    targets = list(skel.names.values())
    if len(set(targets)) != len(targets):
        raise ConfigError(f"{where}.names: two BVH joints map to one SMPL joint")
    missing = [t for t in REQUIRED_TARGETS if t not in targets]
    if missing:
        raise ConfigError(f"{where}.names: must map a joint to each of {missing}")
    if any(len(v) != 3 for v in skel.rest_pose.values()):
        raise ConfigError(f"{where}.rest_pose: each entry is three angles in degrees")
    return skel


@cache
def skeletons() -> dict[str, BvhSkeleton]:
    return {name: _skeleton(name, spec) for name, spec in load_toml(CONFIG).items()}


def detect_skeleton(joint_names: tuple[str, ...] | list[str]) -> BvhSkeleton | None:
    present = set(joint_names)
    return next((s for s in skeletons().values() if s.matches(present)), None)
