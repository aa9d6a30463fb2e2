"""Train / validation / test membership by clip, from a hash of the original clip's id.

Hashing (rather than shuffling) keeps a clip in its split when other clips are added or removed,
and keying on ``mirror_of`` keeps a mirrored copy in the split of its original, so the test set
never contains the reflection of a training clip.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np
import pyarrow as pa

from runlab.datasets.store_config import SplitSettings, load_store_config

SPLITS: tuple[str, ...] = ("train", "val", "test")


def split_key(clip_id: str, mirror_of: str | None) -> str:
    """The id that decides the split: the original clip's."""
    return mirror_of or clip_id


def unit_hash(key: str, salt: str) -> float:
    """A deterministic number in [0, 1) from ``key``."""
    digest = hashlib.sha256(f"{salt}\0{key}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def split_of(
    clip_id: str, mirror_of: str | None = None, settings: SplitSettings | None = None
) -> str:
    s = settings or load_store_config().split
    u = unit_hash(split_key(clip_id, mirror_of), s.salt)
    if u < s.train:
        return "train"
    return "val" if u < s.train + s.val else "test"


def splits_of(clips: pa.Table, settings: SplitSettings | None = None) -> np.ndarray:
    """(n_clips,) split name of each clip row."""
    ids = clips["clip_id"].to_pylist()
    originals = clips["mirror_of"].to_pylist()
    return np.array(
        [split_of(c, m, settings) for c, m in zip(ids, originals, strict=True)], dtype=object
    )


def check_split(name: str | Sequence[str] | None) -> tuple[str, ...] | None:
    if name is None:
        return None
    names = (name,) if isinstance(name, str) else tuple(name)
    bad = [n for n in names if n not in SPLITS]
    if bad:
        raise ValueError(f"unknown split {bad}; known: {', '.join(SPLITS)}")
    return names
