"""Train / validation / test splits: by subject or clip content, non-empty at any size, stable
under renames, mirrors with their originals, one rule for the store and the CMG."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pyarrow as pa
import pytest

from runlab.config import ConfigError
from runlab.datasets.splits import (
    SPLITS,
    SplitMember,
    assign_splits,
    minimum_sizes,
    splits_of,
)
from runlab.datasets.store_config import SplitSettings, load_store_config, store_config_from_raw

SALTS = [f"salt-{i}" for i in range(40)]


def _settings(unit: str = "clip", salt: str | None = None) -> SplitSettings:
    base = load_store_config().split
    return replace(base, unit=unit, salt=salt or base.salt)


def _clips(n: int, folder: str = "flat", subject: str | None = "flat") -> list[SplitMember]:
    return [SplitMember(f"{folder}/clip{i:02d}", f"{i:064x}", subject) for i in range(n)]


def _with_mirrors(members: list[SplitMember], hashed: bool = True) -> list[SplitMember]:
    mirrors = [
        SplitMember(m.clip_id + "#mirror", m.content if hashed else "", m.subject, m.clip_id)
        for m in members
    ]
    return members + mirrors


@pytest.mark.parametrize("n", [3, 4, 17])
@pytest.mark.parametrize("unit", ["clip", "auto"])
def test_every_split_gets_a_clip_at_small_sizes(n, unit):
    for salt in SALTS:
        got = assign_splits(_clips(n), _settings(unit, salt))
        counts = Counter(got.splits)
        assert all(counts[name] >= 1 for name in SPLITS), (salt, counts)
        assert got.unit == "clip"  # one flat folder is one subject: auto splits by clip
        assert counts["train"] >= minimum_sizes(_settings(unit, salt), n)["train"]


def test_seventeen_clips_in_one_folder_train_on_most():
    """The case that used to leave the test split empty: 17 clips in one flat folder."""
    for salt in SALTS:
        counts = Counter(assign_splits(_clips(17), _settings("auto", salt)).splits)
        assert counts["train"] >= 10 and counts["val"] >= 1 and counts["test"] >= 1, counts


def test_subjects_stay_together_and_auto_picks_subjects_when_there_are_enough():
    members = [
        SplitMember(f"CMU/{s:02d}/{s:02d}_{c:02d}", f"{s}-{c}".ljust(64, "0"), f"{s:02d}")
        for s in range(12)
        for c in range(4)
    ]
    for unit in ("subject", "auto"):
        got = assign_splits(members, _settings(unit))
        assert got.unit == "subject"
        by_subject: dict[str, set[str]] = {}
        for m, name in zip(members, got.splits, strict=True):
            by_subject.setdefault(str(m.subject), set()).add(name)
        assert all(len(v) == 1 for v in by_subject.values()), by_subject
        assert sum(got.units.values()) == 12 and all(got.units[n] >= 1 for n in SPLITS)
    # Fewer subjects than 1 / smallest fraction (10 at 80 / 10 / 10): auto splits by clip.
    few = [m for m in members if int(str(m.subject)) < 6]
    assert assign_splits(few, _settings("auto")).unit == "clip"
    assert assign_splits(few, _settings("subject")).unit == "subject"


def test_renaming_or_moving_files_keeps_every_split():
    members = _with_mirrors(_clips(40, "CMU/01"))
    moved = [
        SplitMember(
            m.clip_id.replace("CMU/01", "renamed/elsewhere"),
            m.content,
            m.subject,
            m.mirror_of.replace("CMU/01", "renamed/elsewhere") if m.mirror_of else None,
        )
        for m in members
    ]
    for salt in SALTS[:10]:
        s = _settings("clip", salt)
        assert assign_splits(members, s).splits == assign_splits(moved, s).splits


def test_adding_clips_moves_no_clip_of_a_large_set():
    members = _clips(600)
    s = _settings("clip")
    before = assign_splits(members, s).splits
    after = assign_splits([*members, *_clips(620)[600:]], s).splits[:600]
    assert sum(a != b for a, b in zip(before, after, strict=True)) <= 3


def test_too_few_units_is_one_line_naming_what_is_needed_and_found():
    with pytest.raises(ConfigError) as err:
        assign_splits(_with_mirrors(_clips(2)), _settings("clip"))
    text = str(err.value)
    assert "\n" not in text and "at least 3 clips" in text and "found 2 clips" in text
    two_subjects = [SplitMember(f"D/{s}/c{c}", f"{s}{c}", s) for s in "AB" for c in range(5)]
    with pytest.raises(ConfigError) as err:
        assign_splits(two_subjects, _settings("subject"))
    text = str(err.value)
    assert "\n" not in text and "at least 3 subjects" in text and "found 2 subjects (A, B)" in text
    # auto falls back to clips, of which there are enough
    assert Counter(assign_splits(two_subjects, _settings("auto")).splits)["test"] >= 1


@pytest.mark.parametrize("hashed", [True, False])
def test_mirrors_follow_their_originals(hashed):
    members = _with_mirrors(_clips(17), hashed=hashed)
    for salt in SALTS[:10]:
        got = dict(
            zip(
                (m.clip_id for m in members),
                assign_splits(members, _settings("clip", salt)).splits,
                strict=True,
            )
        )
        for m in members:
            if m.mirror_of:
                assert got[m.clip_id] == got[m.mirror_of]
        # a mirror is not a unit of its own: the same clip counts with or without mirrors
        alone = assign_splits(members[:17], _settings("clip", salt)).splits
        assert tuple(got[m.clip_id] for m in members[:17]) == alone


def test_store_and_cmg_splits_agree():
    from runlab.models.data import Clip, ClipArrays, split_clips, split_settings

    members = _with_mirrors(_clips(17, "flat"))
    table = pa.table(
        {
            "clip_id": [m.clip_id for m in members],
            "mirror_of": [m.mirror_of for m in members],
            "source_sha256": [m.content for m in members],
            "subject": [m.subject for m in members],
        }
    )
    store_side = splits_of(table, load_store_config().split)
    z = np.zeros((4, 29))
    clips = ClipArrays(
        tuple(
            Clip(
                m.clip_id,
                z,
                z,
                np.zeros((4, 3)),
                None,
                m.mirror_of or "",
                str(m.subject),
                m.content,
            )
            for m in members
        ),
        50.0,
        tuple(f"j{i}" for i in range(29)),
    )
    split = split_clips(clips)  # the CMG's defaults: the store's salt, fractions and unit
    cmg_side = {c.clip_id: name for name in SPLITS for c in getattr(split, name).clips}
    assert [cmg_side[m.clip_id] for m in members] == list(store_side)
    other = split_clips(clips, settings=split_settings(seed=1))
    assert all(len(getattr(other, name)) > 0 for name in SPLITS)


def test_split_settings_are_checked_where_they_are_set():
    from runlab.models.config import load_cmg_config

    cfg = load_cmg_config("cmg.toml", ["data.split_unit=subject", "data.test_fraction=0.2"])
    assert cfg.data.split_unit == "subject" and cfg.data.test_fraction == 0.2
    with pytest.raises(ConfigError, match="split_unit must be one of"):
        load_cmg_config("cmg.toml", ["data.split_unit=person"])
    with pytest.raises(ConfigError, match="test_fraction > 0"):
        load_cmg_config("cmg.toml", ["data.test_fraction=0"])
    raw = load_store_config().raw
    with pytest.raises(ConfigError, match="split unit must be one of"):
        store_config_from_raw({**raw, "split": {**raw["split"], "unit": "person"}})
    with pytest.raises(ConfigError, match="sum to"):
        store_config_from_raw({**raw, "split": {**raw["split"], "train": 0.9}})


def test_a_tiny_store_trains_on_every_split_or_says_why(tmp_path):
    from runlab.models.store_adapter import load_store_split
    from runlab.models.synthetic import synthetic_clips, write_store
    from runlab.robot import load_g1

    names = load_g1().joint_names
    version = write_store(tmp_path / "three", synthetic_clips(3, duration=1.0, joint_names=names))
    split = load_store_split(tmp_path / "three", version)
    assert [len(getattr(split, n)) for n in SPLITS] == [1, 1, 1]
    version = write_store(tmp_path / "two", synthetic_clips(2, duration=1.0, joint_names=names))
    with pytest.raises(ConfigError, match=r"at least 3 clips.*found 2 clips"):
        load_store_split(tmp_path / "two", version)
