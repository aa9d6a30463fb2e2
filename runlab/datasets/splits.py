"""Train / validation / test membership: by subject or by clip, from hashes that survive renames.

Every clip belongs to a *unit* that goes to one split as a whole. With the unit ``subject`` a
unit is one mover (the ``subject`` column: AMASS's ``<dataset>/<subject>/<clip>`` folder, or a
BVH skeleton's subject pattern), so the test set holds people the generator never saw; with
``clip`` it is one source recording, keyed by the source file's content hash
(``source_sha256``), not its path, so renaming or moving files changes nothing. ``auto`` (the
default) splits by subject when the clips name enough subjects for every split to get a fair
share (at least ``1 / smallest fraction``: 10 at 80 / 10 / 10) and by clip otherwise, e.g. for
one flat folder of clips, which is one "subject". A mirrored copy carries its original's hash and
subject (and is resolved through ``mirror_of`` where it lacks them), so it always lands in its
original's split and the test set never holds the reflection of a training clip.

A unit's split comes from a salted hash of its key against the fractions, so it keeps its split
when other clips are added or removed. With few units that rule is noisy: 17 clips at
80 / 10 / 10 leave the test split empty with probability 0.9^17 = 0.17, and 6 subjects can come
out 2 / 1 / 3. So every split with a positive fraction gets at least one unit, and none ends more
than two binomial standard deviations below its expected size (``minimum_sizes``): a short split
takes the units whose hashes lie nearest its interval from the split furthest above its expected
size. That is deterministic and rarely needed for a large data set (with 30, 100 and 1000 clips,
in 8.5, 2.5 and 4.5 % of 200 salts, moving 1 to a few units), so additions almost never move a
unit. Fewer units than splits with a positive fraction is a ``ConfigError``.
"""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from runlab.config import ConfigError
from runlab.datasets.store_config import SPLIT_UNITS, SplitSettings, load_store_config

SPLITS: tuple[str, ...] = ("train", "val", "test")


@dataclass(frozen=True)
class SplitMember:
    """What decides one clip's split."""

    clip_id: str
    content: str = ""  # content hash of the clip's source (the store's source_sha256)
    subject: str | None = None
    mirror_of: str | None = None


@dataclass(frozen=True)
class SplitAssignment:
    """The split of each member, in the members' order, and how it was decided."""

    splits: tuple[str, ...]
    unit: str  # "subject" or "clip": the unit used (``auto`` resolved)
    units: dict[str, int]  # split -> number of units in it

    def as_dict(self) -> dict[str, object]:
        return {"unit": self.unit, "units": dict(self.units)}


def split_key(clip_id: str, mirror_of: str | None) -> str:
    """The id of the original clip (a mirrored copy's ``mirror_of``)."""
    return mirror_of or clip_id


def unit_hash(key: str, salt: str) -> float:
    """A deterministic number in [0, 1) from ``key``."""
    digest = hashlib.sha256(f"{salt}\0{key}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def _intervals(s: SplitSettings) -> dict[str, tuple[float, float]]:
    return {
        "train": (0.0, s.train),
        "val": (s.train, s.train + s.val),
        "test": (s.train + s.val, 1.0),
    }


def _by_hash(u: float, s: SplitSettings) -> str:
    if u < s.train:
        return "train"
    return "val" if u < s.train + s.val else "test"


def split_of(
    clip_id: str, mirror_of: str | None = None, settings: SplitSettings | None = None
) -> str:
    """The hash rule alone for one key (the original clip's id): what a unit gets when the data
    fills every split by hash. :func:`assign_splits` is the split itself."""
    s = settings or load_store_config().split
    return _by_hash(unit_hash(split_key(clip_id, mirror_of), s.salt), s)


def required_splits(settings: SplitSettings) -> tuple[str, ...]:
    """The splits that must not be empty: those with a positive fraction."""
    return tuple(name for name in SPLITS if getattr(settings, name) > 0)


def minimum_sizes(settings: SplitSettings, units: int) -> dict[str, int]:
    """The fewest units each split may end up with: one for every split with a positive fraction,
    and no split more than two binomial standard deviations of the hash rule below its expected
    size (rounded to the nearest unit)."""
    least = {}
    for name in SPLITS:
        f = getattr(settings, name)
        spread = 2.0 * math.sqrt(units * f * (1.0 - f))
        least[name] = max(1, math.floor(f * units - spread + 0.5)) if f > 0 else 0
    if sum(least.values()) > units:
        least = {name: min(n, 1) for name, n in least.items()}
    return least


def auto_min_subjects(settings: SplitSettings) -> int:
    """Subjects ``auto`` needs to split by subject: one per ``1 / smallest positive fraction``."""
    smallest = min(getattr(settings, name) for name in required_splits(settings))
    return max(len(required_splits(settings)), math.ceil(round(1.0 / smallest, 9)))


def _originals(members: Sequence[SplitMember]) -> list[SplitMember]:
    by_id = {m.clip_id: m for m in members}
    out = []
    for m in members:
        orig = by_id.get(m.mirror_of, m) if m.mirror_of else m
        out.append(
            SplitMember(
                split_key(m.clip_id, m.mirror_of),
                orig.content or m.content,
                orig.subject or m.subject,
                None,
            )
        )
    return out


def resolve_unit(members: Sequence[SplitMember], settings: SplitSettings) -> str:
    """``settings.unit`` with ``auto`` decided for these clips."""
    if settings.unit not in SPLIT_UNITS:
        raise ConfigError(f"split unit must be one of {SPLIT_UNITS}, not {settings.unit!r}")
    if settings.unit != "auto":
        return settings.unit
    subjects = {m.subject for m in _originals(members) if m.subject}
    return "subject" if len(subjects) >= auto_min_subjects(settings) else "clip"


def unit_keys(members: Sequence[SplitMember], unit: str) -> list[str]:
    """Each member's unit: its subject's name, or its source's content hash (the original clip's
    id where no hash is known). Clips without a subject are their own units under ``subject``."""
    out = []
    for m in _originals(members):
        clip = f"clip:{m.content}" if m.content else f"id:{m.clip_id}"
        out.append(f"subject:{m.subject}" if unit == "subject" and m.subject else clip)
    return out


def assign_splits(
    members: Sequence[SplitMember],
    settings: SplitSettings | None = None,
    where: str = "assets/store.toml [split]",
) -> SplitAssignment:
    """The split of every member (module docstring): by unit hash, every required split filled."""
    s = settings or load_store_config().split
    unit = resolve_unit(members, s)
    keys = unit_keys(members, unit)
    units = sorted(set(keys))
    required = required_splits(s)
    if members and len(units) < len(required):
        noun = "subjects" if unit == "subject" else "clips"
        found = f"{len(units)} {noun}"
        if unit == "subject":
            found += f" ({', '.join(sorted(k.partition(':')[2] for k in units))})"
        raise ConfigError(
            f"{where}: a split by {unit} needs at least {len(required)} {noun}, one for each of "
            f"{', '.join(required)} (a mirrored copy counts with its original); found {found}"
            + (' - split by clip instead (unit "clip")' if unit == "subject" else "")
        )
    u = {k: unit_hash(k, s.salt) for k in units}
    assign = {k: _by_hash(u[k], s) for k in units}
    spans, least = _intervals(s), minimum_sizes(s, len(units))
    while True:
        counts = Counter(assign.values())
        short = [name for name in SPLITS if counts[name] < least[name]]
        donors = [d for d in SPLITS if counts[d] > least[d]]
        if not short or not donors:  # no donor is left only when every minimum is met
            break
        target = max(short, key=lambda n: (least[n] - counts[n], -SPLITS.index(n)))
        donor = max(
            (d for d in donors if d != target),
            key=lambda d: (counts[d] - getattr(s, d) * len(units), -SPLITS.index(d)),
        )
        lo, hi = spans[target]
        pick = min(
            (k for k in units if assign[k] == donor),
            key=lambda k: (max(lo - u[k], u[k] - hi, 0.0), k),
        )
        assign[pick] = target
    counts = Counter(assign.values())
    return SplitAssignment(
        tuple(assign[k] for k in keys), unit, {name: counts[name] for name in SPLITS}
    )


def members_of(clips: pa.Table) -> list[SplitMember]:
    """The split-relevant columns of clip rows (``source_sha256`` and ``subject`` if present)."""
    n = clips.num_rows
    names = set(clips.column_names)
    ids = clips["clip_id"].to_pylist()
    originals = clips["mirror_of"].to_pylist() if "mirror_of" in names else [None] * n
    content = clips["source_sha256"].to_pylist() if "source_sha256" in names else [""] * n
    subjects = clips["subject"].to_pylist() if "subject" in names else [None] * n
    return [
        SplitMember(c, h or "", s or None, m)
        for c, h, s, m in zip(ids, content, subjects, originals, strict=True)
    ]


def assign_table(
    clips: pa.Table, settings: SplitSettings | None = None, where: str = "assets/store.toml [split]"
) -> SplitAssignment:
    return assign_splits(members_of(clips), settings, where)


def splits_of(clips: pa.Table, settings: SplitSettings | None = None) -> np.ndarray:
    """(n_clips,) split name of each clip row, decided over these rows."""
    return np.array(assign_table(clips, settings).splits, dtype=object)


def check_split(name: str | Sequence[str] | None) -> tuple[str, ...] | None:
    if name is None:
        return None
    names = (name,) if isinstance(name, str) else tuple(name)
    bad = [n for n in names if n not in SPLITS]
    if bad:
        raise ValueError(f"unknown split {bad}; known: {', '.join(SPLITS)}")
    return names
