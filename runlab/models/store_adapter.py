"""The one adapter from the clip store to :class:`ClipArrays` and its train/val/test split.

Uses the store's own readers (``runlab.datasets.arrays.read_arrays``: columnar, accepted clips and
their mirrors) and its split (``runlab.datasets.splits``: by subject or by the source's content
hash), so with the default settings the generator trains and is evaluated on exactly the
membership every other stage sees.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d

from runlab.datasets.store_config import SplitSettings
from runlab.models.config import DataConfig
from runlab.models.data import Clip, ClipArrays, DataError, Split, split_clips, split_settings

COLUMNS = ("joint_pos", "joint_vel", "command", "contact")


def smooth_commands(command: np.ndarray, fps: float, sigma_s: float) -> np.ndarray:
    """Zero-phase Gaussian low-pass: removes within-stride ripple without lag."""
    if sigma_s <= 0:
        return command
    return gaussian_filter1d(command, sigma_s * fps, axis=0, mode="nearest")


def lead_commands(command: np.ndarray, fps: float, lead_s: float) -> np.ndarray:
    """Command at frame t = the (smoothed) label at t + lead: the command becomes an intention.

    Labels measured from the motion lag behind what the mover wanted: at the last standing frame
    before a start the measured velocity is still zero. With a lead, the data shows "standing +
    a forward command -> start walking", which is what a generator held at a constant command from
    standing must do. The last ``lead`` frames repeat the final label.
    """
    if lead_s < 0:
        raise ValueError(f"data.command_lead_s must be >= 0 (a lead, not a lag), got {lead_s}")
    k = round(lead_s * fps)
    if k == 0:
        return command
    return np.concatenate([command[k:], np.repeat(command[-1:], min(k, len(command)), axis=0)])[
        : len(command)
    ]


def config_split(data: DataConfig) -> SplitSettings:
    """The split a CMG config's ``[data]`` asks for (``split_unit``, the fractions, the seed)."""
    return split_settings(
        data.val_fraction, data.test_fraction, data.split_seed, data.split_unit, "[data]"
    )


def load_store_split(
    root: str | Path,
    version: int | str | None = None,
    *,
    accepted_only: bool = True,
    command_lowpass_s: float = 0.0,
    command_lead_s: float = 0.0,
    joint_names: tuple[str, ...] | None = None,
    split: SplitSettings | None = None,
) -> Split:
    """Clips of one store version (latest when None) split as the store splits them: by
    ``runlab.datasets.splits.assign_splits`` with ``split`` (default: the store's settings)."""
    from runlab.datasets.arrays import read_arrays
    from runlab.datasets.store import ClipStore

    store = ClipStore(root)
    if not store.exists():
        raise DataError(f"no clip store at {root}: run `python workflow.py retarget` first")
    arrays = read_arrays(store, version, COLUMNS, accepted_only=accepted_only)
    if arrays.n_clips == 0:
        raise DataError(f"store {root} version {arrays.version} has no usable clips")
    names = _joint_names(arrays.names.get("joint_pos") or None, joint_names)
    origins = arrays.clips["mirror_of"].to_pylist()
    subjects = arrays.clips["subject"].to_pylist()
    content = arrays.clips["source_sha256"].to_pylist()
    fps = _store_rate(arrays.clips["fps"].to_pylist(), root, arrays.version)
    clips: list[Clip] = []
    for i, cid in enumerate(arrays.clip_ids):
        col = arrays.clip(i)
        clip = Clip(
            cid,
            col["joint_pos"].astype(np.float64),
            col["joint_vel"].astype(np.float64),
            lead_commands(
                smooth_commands(col["command"].astype(np.float64), fps, command_lowpass_s),
                fps,
                command_lead_s,
            ),
            col["contact"].astype(np.float64),
            origins[i] or "",
            subjects[i] or "",
            content[i] or "",
        )
        clips.append(clip)
    source = {"store": str(Path(root).resolve()), "store_version": arrays.version}
    return split_clips(
        ClipArrays(tuple(clips), fps, names, source),
        settings=split or store.config.split,
        where=f"store {root} version {arrays.version} ({arrays.n_clips} usable clips)",
    )


def _store_rate(rates: list[float], root: Path | str, version: int) -> float:
    """The one frame rate of a version's clips (retargeting resamples every clip to it)."""
    found = sorted({float(r) for r in rates})
    if len(found) != 1:
        raise DataError(f"store {root} version {version}: clips at several frame rates {found}")
    return found[0]


def _joint_names(stored: list[str] | None, expected: tuple[str, ...] | None) -> tuple[str, ...]:
    if expected is None:
        from runlab.robot import load_g1

        expected = load_g1().joint_names
    if stored is not None and tuple(stored) != tuple(expected):
        raise DataError(f"store joint order {stored} differs from the G1's {expected}")
    return tuple(expected)
