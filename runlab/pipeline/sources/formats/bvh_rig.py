"""Which joint of a BVH rig is which body joint, in what unit, in what rest pose.

BVH files in the wild name their joints in a handful of families (Mixamo and LAFAN1: ``LeftUpLeg``
``LeftLeg`` ``LeftFoot``; Biovision and MocapBank: ``LeftHip`` ``LeftKnee`` ``LeftAnkle``; CMU:
``LHipJoint`` then ``LeftUpLeg``), often behind a namespace (``mixamorig:``), and the families
disagree (Mixamo's ``LeftShoulder`` is the collar, MocapBank's the shoulder). So names find only the
joints whose names do not collide: the pelvis, the ankles and the wrists (and the head); the rest
comes from the hierarchy: the knee and hip are the ankle's nearest ancestors with a bone of their
own, the elbow and shoulder the wrist's, the collar the shoulder's parent when it is still on that
side, the chest (SMPL's spine3) the joint where the arms meet, and the spine joints lie between it
and the pelvis. A toe is the ankle's first descendant with a bone (an ``End Site`` will do).

The length unit is the standard one that makes the leg (hip to ankle, along the bones) an adult's
length; the up axis is the one the head is above the pelvis along, over the clip; the rest pose is
read from the bone directions of the zero pose. ``assets/formats/bvh_skeletons.toml`` names the
families (how each is recognised, its subject pattern) and the aliases; a user mapping file
(``retarget --bvh-map``) overrides any of it.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from runlab.config import ConfigError, load_toml
from runlab.pipeline.errors import MotionFileError
from runlab.pipeline.sources.formats.bvh_parse import BvhFile

CONFIG = "formats/bvh_skeletons.toml"
SIDES = ("left", "right")
# Joints the retargeter needs (assets/retarget/g1.toml bodies and the foot contacts).
_LIMB = ("hip", "knee", "ankle", "foot", "shoulder", "elbow", "wrist")
# The pelvis and the hips give the heading and the legs the unit: without them nothing reads.
# What else a retarget needs is its body map's business (runlab/pipeline/retarget/clip_job.py).
REQUIRED = ("pelvis", "left_hip", "right_hip", "left_ankle", "right_ankle")
KNOWN_JOINTS = (
    "pelvis", "spine1", "spine2", "spine3", "neck", "head",
    *(f"{s}_{j}" for s in SIDES for j in ("collar", *_LIMB)),
)  # fmt: skip
UP_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class RigMapping:
    """A user's mapping file: joint names, and optionally the unit and the up axis."""

    names: dict[str, str]  # BVH joint -> body joint
    unit_to_m: float | None = None
    up_axis: str | None = None  # "y", "-z", ...
    path: str = ""

    @property
    def key(self) -> str:
        """Part of a clip's skip key: a changed mapping retargets its clips again."""
        body = json.dumps([self.names, self.unit_to_m, self.up_axis], sort_keys=True)
        return "bvh-map#" + hashlib.sha256(body.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Rig:
    """What the reader assumed about a file's skeleton, for the retarget summary."""

    family: str  # a [families] entry, "unknown naming" or "mapping file"
    prefix: str  # namespace stripped from the joint names ("" if none)
    names: dict[str, str]  # BVH joint -> body joint, for the joints found
    unit: str
    unit_to_m: float
    up_axis: str  # BVH axis that points up, e.g. "+y"
    rest_pose: str
    subject_pattern: str = ""
    notes: list[str] = field(default_factory=list)

    def describe(self) -> dict[str, Any]:
        return {
            "rig": self.family,
            "prefix": self.prefix,
            "unit": self.unit,
            "unit_to_m": self.unit_to_m,
            "up_axis": self.up_axis,
            "rest_pose": self.rest_pose,
            "mapped": {v: k for k, v in self.names.items()},
            **({"notes": self.notes} if self.notes else {}),
        }


# -- configuration ------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Family:
    name: str
    description: str
    signature: tuple[str, ...]  # normalised joint names that identify it
    subject_pattern: str


@dataclass(frozen=True)
class _Vocabulary:
    families: tuple[_Family, ...]
    aliases: dict[str, tuple[str, ...]]  # body joint (side-free) -> normalised stems
    units: dict[str, float]
    leg_m: float
    leg_tolerance: float


@cache
def vocabulary() -> _Vocabulary:
    raw = load_toml(CONFIG)
    where = f"assets/{CONFIG}"
    try:
        families = tuple(
            _Family(
                name,
                str(spec.get("description", "")),
                tuple(normalise(n) for n in spec["signature"]),
                str(spec.get("subject_pattern", "")),
            )
            for name, spec in raw["families"].items()
        )
        aliases = {k: tuple(normalise(v) for v in vs) for k, vs in raw["aliases"].items()}
        units = {k: float(v) for k, v in raw["units"].items()}
        size = raw["size"]
        vocab = _Vocabulary(
            families, aliases, units, float(size["leg_m"]), float(size["leg_tolerance"])
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: missing or malformed entry ({exc!r})") from exc
    missing = {"pelvis", "ankle", "wrist", "toe", "head"} - set(vocab.aliases)
    if missing:
        raise ConfigError(f"{where} [aliases]: needs {sorted(missing)}")
    return vocab


def load_mapping(path: str | Path) -> RigMapping:
    """A mapping file (TOML): ``[names]`` BVH joint = body joint, optional ``unit_to_m`` and
    ``up_axis``. Checked before any clip is read: one ConfigError line naming the file."""
    path = Path(path).resolve()  # relative to the working folder, not to assets/
    if not path.is_file():
        raise ConfigError(f"BVH mapping file {path} does not exist")
    raw = load_toml(path)
    unknown_keys = set(raw) - {"names", "unit_to_m", "up_axis"}
    if unknown_keys:
        raise ConfigError(
            f"{path}: unknown keys {sorted(unknown_keys)} (names, unit_to_m, up_axis)"
        )
    names = raw.get("names", {})
    if not isinstance(names, dict) or not all(isinstance(v, str) for v in names.values()):
        raise ConfigError(f"{path}: [names] must map BVH joint names to body joint names")
    bad = sorted(v for v in names.values() if v not in KNOWN_JOINTS)
    if bad:
        raise ConfigError(f"{path} [names]: {bad} are not body joints; use {list(KNOWN_JOINTS)}")
    values = list(names.values())
    twice = sorted({v for v in values if values.count(v) > 1})
    if twice:
        raise ConfigError(f"{path} [names]: {twice} given to more than one BVH joint")
    unit = raw.get("unit_to_m")
    if unit is not None and not float(unit) > 0:
        raise ConfigError(f"{path}: unit_to_m must be positive, got {unit}")
    up = raw.get("up_axis")
    if up is not None and _parse_axis(str(up)) is None:
        raise ConfigError(f"{path}: up_axis {up!r} is not one of x, y, z, -x, -y, -z")
    return RigMapping(dict(names), None if unit is None else float(unit), up, str(path))


# -- names ----------------------------------------------------------------------------------------
def strip_namespace(name: str) -> str:
    return re.split(r"[:|]", name)[-1]


def normalise(name: str) -> str:
    """Lower case, namespace and separators removed: ``mixamorig:Left_UpLeg`` -> ``leftupleg``."""
    return re.sub(r"[^a-z0-9]", "", strip_namespace(name).lower())


def side_and_stem(name: str) -> tuple[str | None, str]:
    """``LeftUpLeg`` -> ("left", "upleg"); ``LHipJoint`` -> ("left", "hipjoint"); ``l_knee``,
    ``Knee_L``, ``knee.l`` likewise; a name with no side token -> (None, normalised)."""
    bare = strip_namespace(name)
    flat = normalise(bare)
    for side in SIDES:
        if flat.startswith(side):
            return side, flat[len(side) :]
        if flat.endswith(side):
            return side, flat[: -len(side)]
    match = re.fullmatch(r"([LR])(?=[A-Z_.\s])[_.\s]?(.+)", bare) or re.fullmatch(
        r"([lr])[_.\s](.+)", bare
    )
    if match:
        return SIDES[match.group(1).lower() == "r"], normalise(match.group(2))
    match = re.fullmatch(r"(.+?)[_.\s]([LlRr])", bare)
    if match:
        return SIDES[match.group(2).lower() == "r"], normalise(match.group(1))
    return None, flat


# -- geometry of the zero pose --------------------------------------------------------------------
def _zero_pose(bvh: BvhFile) -> np.ndarray:
    """Joint positions (J, 3) with every rotation zero, root at the origin (file units)."""
    pos = np.zeros((len(bvh.joints), 3))
    for j, joint in enumerate(bvh.joints):
        if joint.parent >= 0:
            pos[j] = pos[joint.parent] + joint.offset
    return pos


def _bone(bvh: BvhFile, j: int) -> float:
    return float(np.linalg.norm(bvh.joints[j].offset))


def _ancestors(bvh: BvhFile, j: int) -> list[int]:
    out = []
    while bvh.joints[j].parent >= 0:
        j = bvh.joints[j].parent
        out.append(j)
    return out


def _parse_axis(text: str) -> tuple[int, float] | None:
    match = re.fullmatch(r"([+-]?)([xyz])", text.strip().lower())
    if not match:
        return None
    return UP_AXES[match.group(2)], -1.0 if match.group(1) == "-" else 1.0


class _Finder:
    """Finds the body joints of one file (names where they do not collide, then the hierarchy)."""

    def __init__(self, bvh: BvhFile, vocab: _Vocabulary, given: dict[str, str]):
        self.bvh, self.vocab = bvh, vocab
        self.index = {j.name: i for i, j in enumerate(bvh.joints)}
        self.found: dict[str, int] = {v: self.index[k] for k, v in given.items() if k in self.index}
        self.sided = [side_and_stem(j.name) for j in bvh.joints]
        # A bone shorter than this is a helper (a roll or twist joint, CMU's zero-length
        # LHipJoint at the pelvis): the walk up a limb skips it.
        self.min_bone = 0.02 * max((_bone(bvh, j) for j in range(len(bvh.joints))), default=0.0)

    def by_alias(self, joint: str, side: str | None) -> int | None:
        stems = self.vocab.aliases[joint]
        for stem in stems:  # the aliases' order is their priority
            for j, (s, st) in enumerate(self.sided):
                if s == side and st == stem and not self.bvh.joints[j].end_site:
                    return j
        return None

    def up_chain(self, j: int) -> int | None:
        """The nearest ancestor of j whose bone to its child on the way to j is not a helper."""
        child = j
        for a in _ancestors(self.bvh, j):
            if _bone(self.bvh, child) >= self.min_bone:
                return a
            child = a
        return None

    def first_bone_below(self, j: int) -> int | None:
        """The first descendant of j (depth first, joints before end sites) with a real bone."""
        children = [k for k, jt in enumerate(self.bvh.joints) if jt.parent == j]
        children.sort(key=lambda k: self.bvh.joints[k].end_site)
        for k in children:
            if _bone(self.bvh, k) >= self.min_bone:
                return k
        for k in children:
            below = self.first_bone_below(k)
            if below is not None:
                return below
        return None

    def run(self) -> dict[str, int]:
        f = self.found
        for side in SIDES:
            for joint, alias in (("ankle", "ankle"), ("wrist", "wrist")):
                key = f"{side}_{joint}"
                if key not in f and (j := self.by_alias(alias, side)) is not None:
                    f[key] = j
            ankle, wrist = f.get(f"{side}_ankle"), f.get(f"{side}_wrist")
            if ankle is not None:
                if f"{side}_foot" not in f:
                    toe = self.by_alias("toe", side)
                    if toe is None or ankle not in _ancestors(self.bvh, toe):
                        toe = self.first_bone_below(ankle)
                    if toe is not None:
                        f[f"{side}_foot"] = toe
                self._walk_up(side, ankle, ("knee", "hip"))
            if wrist is not None:
                self._walk_up(side, wrist, ("elbow", "shoulder"))
                shoulder = f.get(f"{side}_shoulder")
                collar = self.bvh.joints[shoulder].parent if shoulder is not None else -1
                if f"{side}_collar" not in f and collar >= 0 and self.sided[collar][0] == side:
                    f[f"{side}_collar"] = collar
        if "pelvis" not in f:
            hips = [f.get(f"{s}_hip") for s in SIDES]
            if None not in hips:
                f["pelvis"] = self._common_ancestor(*hips)  # type: ignore[arg-type]
            elif (j := self.by_alias("pelvis", None)) is not None:
                f["pelvis"] = j
        self._spine()
        return f

    def _walk_up(self, side: str, start: int, joints: tuple[str, ...]) -> None:
        j: int | None = start
        for joint in joints:
            key = f"{side}_{joint}"
            if key in self.found:
                j = self.found[key]
                continue
            j = self.up_chain(j) if j is not None else None
            if j is None or self.sided[j][0] != side:
                return
            self.found[key] = j

    def _trunk(self, pelvis: int) -> list[int]:
        """Side-free joints up from the pelvis, towards the head where the trunk branches."""
        head = self.found.get("head")
        chain: list[int] = []
        j = pelvis
        while True:
            kids = [k for k, jt in enumerate(self.bvh.joints) if jt.parent == j and
                    not jt.end_site and self.sided[k][0] is None]  # fmt: skip
            if not kids:
                return chain
            toward = [
                k for k in kids if head is not None and k in {head, *_ancestors(self.bvh, head)}
            ]
            j = (toward or kids)[0]
            chain.append(j)

    def _common_ancestor(self, a: int, b: int) -> int:
        up = {a, *_ancestors(self.bvh, a)}
        return next(k for k in [b, *_ancestors(self.bvh, b)] if k in up)

    def _spine(self) -> None:
        f = self.found
        tops = [f.get(f"{s}_collar", f.get(f"{s}_shoulder")) for s in SIDES]
        if "spine3" not in f and None not in tops:
            meet = self._common_ancestor(*tops)  # type: ignore[arg-type]
            f["spine3"] = self.bvh.joints[meet].parent if meet in tops else meet
        if "head" not in f and (j := self.by_alias("head", None)) is not None:
            f["head"] = j
        if "spine3" not in f and "pelvis" in f:  # no arms: the top of the spine below the neck
            chain = self._trunk(f["pelvis"])
            stop = next((i for i, j in enumerate(chain) if self.sided[j][1].startswith("neck")
                         or j == f.get("head")), len(chain))  # fmt: skip
            trunk = [j for j in chain[:stop] if _bone(self.bvh, j) >= self.min_bone]
            if trunk:
                f["spine3"] = trunk[-1]
        chest, pelvis = f.get("spine3"), f.get("pelvis")
        head = f.get("head")
        if "neck" not in f and head is not None and chest is not None:
            above = _ancestors(self.bvh, head)
            between = above[: above.index(chest)] if chest in above else []
            if between:  # the joint right below the chest's child on the way to the head
                f["neck"] = between[-1]
        if chest is None or pelvis is None or pelvis not in _ancestors(self.bvh, chest):
            return
        spine = list(reversed(_ancestors(self.bvh, chest)))
        spine = spine[spine.index(pelvis) + 1 :]  # pelvis .. chest, both excluded
        spine = [j for j in spine if _bone(self.bvh, j) >= self.min_bone]
        if spine and "spine1" not in f:
            f["spine1"] = spine[0]
        if len(spine) >= 2 and "spine2" not in f:
            f["spine2"] = spine[len(spine) // 2]


def _family(bvh: BvhFile, vocab: _Vocabulary) -> tuple[_Family | None, str]:
    names = {normalise(n) for n in bvh.names}
    complete = [fam for fam in vocab.families if all(s in names for s in fam.signature)]
    if complete:
        best = max(complete, key=lambda fam: len(fam.signature))
        return best, best.name
    return None, "unknown naming (joints found from the hierarchy)"


def _prefix(bvh: BvhFile) -> str:
    prefixes = {n[: len(n) - len(strip_namespace(n))] for n in bvh.names}
    return prefixes.pop() if len(prefixes) == 1 else ""


def _unit(bvh: BvhFile, found: dict[str, int], vocab: _Vocabulary, path: Path) -> tuple[str, float]:
    """The standard unit that makes the mean leg length closest to an adult's."""
    legs = []
    for side in SIDES:
        ankle, hip = found.get(f"{side}_ankle"), found.get(f"{side}_hip")
        if ankle is None or hip is None:
            continue
        chain = [ankle, *_ancestors(bvh, ankle)]
        legs.append(sum(_bone(bvh, j) for j in chain[: chain.index(hip)]))
    leg = float(np.mean(legs)) if legs else 0.0
    if leg <= 0:
        raise MotionFileError(path, None, "no leg to measure the length unit by (hip to ankle)")
    name, metres = min(vocab.units.items(), key=lambda u: abs(np.log(leg * u[1] / vocab.leg_m)))
    if abs(np.log(leg * metres / vocab.leg_m)) > np.log(vocab.leg_tolerance):
        raise MotionFileError(
            path, None, f"no standard unit makes its legs ({leg:.4g} file units, hip to ankle) "
            f"a human's ~{vocab.leg_m} m: give unit_to_m in a --bvh-map file",
        )  # fmt: skip
    return name, metres


def _up_axis(bvh: BvhFile, found: dict[str, int], path: Path) -> tuple[int, float]:
    """The BVH axis the head (or chest) is above the pelvis along, averaged over the clip (y,
    the format's convention, unless another axis is at least twice as far up)."""
    from runlab.pipeline.sources.formats.bvh import forward_kinematics, local_transforms

    top = found.get("head", found.get("spine3"))
    pelvis = found.get("pelvis")
    if top is None or pelvis is None:
        return 1, 1.0  # BVH's own convention: y up
    step = max(1, len(bvh.frames) // 200)
    parents = np.array([j.parent for j in bvh.joints])
    pos, _ = forward_kinematics(parents, *local_transforms(bvh, bvh.frames[::step]))
    up = (pos[:, top] - pos[:, pelvis]).mean(axis=0)
    if not np.linalg.norm(up) > 0:
        raise MotionFileError(path, None, "the head never leaves the pelvis: no up axis")
    axis = int(np.argmax(np.abs(up)))
    if axis != 1 and abs(up[axis]) < 2.0 * abs(up[1]):
        axis = 1  # BVH's convention unless another axis clearly wins
    return axis, float(np.sign(up[axis]))


def _rest_pose(bvh: BvhFile, found: dict[str, int], up: np.ndarray) -> str:
    """T-pose, A-pose, arms down, or what the zero pose is, from its bone directions."""
    pos = _zero_pose(bvh)

    def below_horizontal(a: str, b: str) -> float | None:
        if a not in found or b not in found:
            return None
        d = pos[found[b]] - pos[found[a]]
        n = np.linalg.norm(d)
        return None if n == 0 else float(np.degrees(np.arcsin(np.clip(-(d @ up) / n, -1, 1))))

    legs = [below_horizontal(f"{s}_hip", f"{s}_ankle") for s in SIDES]
    arms = [below_horizontal(f"{s}_shoulder", f"{s}_elbow") for s in SIDES]
    if None in legs or None in arms:
        return "unknown (limbs missing)"
    leg, arm = float(np.mean(legs)), float(np.mean(arms))  # type: ignore[arg-type]
    if leg < 65:
        return (
            f"not a standing pose (legs {90 - leg:.0f} deg from down; the scale fit sets a "
            "T-pose from the bone directions)"
        )
    if arm < 20:
        kind = "T-pose"
    elif arm < 70:
        kind = "A-pose"
    else:
        kind = "arms down"
    return f"{kind} (arms {arm:.0f} deg below horizontal)"


def not_mapped(path: Path, joints: tuple[str, ...] | list[str], missing: list[str]):
    """The one-line error for a rig whose body joints could not all be found."""
    return MotionFileError(
        path, None, f"BVH skeleton not mapped: could not find {missing} among its joints "
        f"({', '.join(joints[:6])}, ...); name them in a --bvh-map file (README)",
    )  # fmt: skip


def recognise(bvh: BvhFile, mapping: RigMapping | None = None) -> Rig:
    """The rig of ``bvh``; a MotionFileError naming the body joints it could not find."""
    vocab = vocabulary()
    given = dict(mapping.names) if mapping else {}
    absent = sorted(k for k in given if k not in bvh.names)
    if absent:
        raise MotionFileError(
            bvh.path,
            None,
            f"the mapping file {mapping.path} names joints the file lacks: {absent}",  # type: ignore[union-attr]
        )
    found = _Finder(bvh, vocab, given).run()
    missing = [j for j in REQUIRED if j not in found]
    if missing:
        raise not_mapped(bvh.path, bvh.names, missing)
    values = list(found.values())
    twice = sorted({bvh.names[j] for j in values if values.count(j) > 1})
    if twice:
        raise MotionFileError(bvh.path, None, f"BVH joints {twice} matched two body joints each")
    family, family_name = _family(bvh, vocab)
    if mapping is not None:
        family_name = f"mapping file {mapping.path}" + (f" over {family.name}" if family else "")
    if mapping is not None and mapping.unit_to_m is not None:
        unit, metres = "mapping file", mapping.unit_to_m
    else:
        unit, metres = _unit(bvh, found, vocab, bvh.path)
    if mapping is not None and mapping.up_axis is not None:
        axis, sign = _parse_axis(mapping.up_axis)  # type: ignore[misc]
    else:
        axis, sign = _up_axis(bvh, found, bvh.path)
    up = np.zeros(3)
    up[axis] = sign
    return Rig(
        family=family_name,
        prefix=_prefix(bvh),
        names={bvh.names[j]: joint for joint, j in found.items()},
        unit=unit,
        unit_to_m=metres,
        up_axis=("+" if sign > 0 else "-") + "xyz"[axis],
        rest_pose=_rest_pose(bvh, found, up),
        subject_pattern=family.subject_pattern if family else "",
    )
