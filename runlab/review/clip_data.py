"""One clip of a store version as arrays, and which clips a review run records."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from runlab.datasets.store import ClipStore


class ReviewError(ValueError):
    """What was asked for cannot be reviewed (unknown clip, empty store, missing run)."""


@dataclass(frozen=True)
class StoredClip:
    clip_id: str
    version: int
    row: dict[str, Any]  # the clip's row in the `clips` table
    fps: float
    columns: dict[str, np.ndarray]  # frame vectors, (T, D) float32
    names: dict[str, list[str]]  # component names of each vector column

    @property
    def n_frames(self) -> int:
        return int(self.columns["joint_pos"].shape[0])

    @property
    def qpos(self) -> np.ndarray:
        """(T, 36) MuJoCo configuration: root position, root quaternion (w x y z), joints."""
        c = self.columns
        return np.concatenate([c["root_pos"], c["root_quat"], c["joint_pos"]], axis=1).astype(
            np.float64
        )

    def body_positions(self) -> dict[str, np.ndarray]:
        """Stored key-body positions by role, (T, 3) each."""
        roles = [n.rsplit(".", 1)[0] for n in self.names.get("body_pos", [])][::3]
        flat = self.columns["body_pos"].reshape(self.n_frames, -1, 3)
        return {r: flat[:, i] for i, r in enumerate(roles)}


def read_clip(store: ClipStore, version: int, clip_id: str) -> StoredClip:
    from runlab.datasets.arrays import read_arrays
    from runlab.datasets.schema import FRAME_VECTORS

    arrays = read_arrays(
        store, version, tuple(FRAME_VECTORS), accepted_only=False, clip_ids=[clip_id]
    )
    if clip_id not in arrays.clip_ids:
        known = store.clips(version, columns=["clip_id"])["clip_id"].to_pylist()
        hint = ", ".join(sorted(known)[:8]) or "none"
        raise ReviewError(f"store version {version} has no usable clip {clip_id!r} (some: {hint})")
    row = arrays.clips.to_pylist()[arrays.clip_ids.index(clip_id)]
    return StoredClip(
        clip_id,
        arrays.version,
        row,
        float(row.get("fps") or 50.0),
        arrays.clip(clip_id),
        arrays.names,
    )


def pick_clip_ids(
    store: ClipStore, version: int, requested: list[str] | None, count: int
) -> list[str]:
    """``requested`` ids as given (``all`` = every usable clip); by default the first ``count``
    original clips by id."""
    clips = store.clips(version, columns=["clip_id", "status", "mirror"]).to_pylist()
    usable = sorted(c["clip_id"] for c in clips if c["status"] == "ok")
    if requested and "all" in requested:
        return usable
    if requested:
        missing = [c for c in requested if c not in usable]
        if missing:
            raise ReviewError(
                f"store version {version} has no usable clips {missing} "
                f"(some: {', '.join(usable[:8]) or 'none'})"
            )
        return list(dict.fromkeys(requested))
    originals = sorted(c["clip_id"] for c in clips if c["status"] == "ok" and not c["mirror"])
    return originals[: max(0, int(count))]
