"""The scaled human a clip was retargeted from, and its IK targets, recomputed from the source.

The store keeps the robot motion, not the targets it was solved against, so review re-runs the
retargeter's own front half on the clip's source file: the human skeleton (body-model FK or BVH),
the per-subject scale fit and the target builder (``runlab.pipeline``: ``clip_job._human_skeleton``,
``scale_fit.fit_scale``, ``targets.build_targets``). That is only faithful while the source file
and the retarget config are those the clip was made with; both are checked and any difference is
reported as a note. (Storing the targets at retarget time would make this exact and cheap.)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from runlab.robot import G1


class HumanSourceError(RuntimeError):
    """The clip's human source cannot be recomputed (missing, changed, or a robot-only import)."""


@dataclass(frozen=True)
class HumanOverlay:
    """Mapped human joints in the robot's world frame (ground-aligned), ``config.bodies`` order."""

    human_names: tuple[str, ...]
    robot_bodies: tuple[str, ...]  # robot body each joint targets
    bones: np.ndarray  # (E, 2) joint index pairs, chain parent -> child
    scaled: np.ndarray  # (T, K, 3) scaled human before foot locking
    targets: np.ndarray  # (T, K, 3) the IK position targets (feet locked)
    notes: tuple[str, ...] = ()

    @property
    def n_frames(self) -> int:
        return int(self.scaled.shape[0])

    def trimmed(self, n: int) -> HumanOverlay:
        from dataclasses import replace

        return replace(self, scaled=self.scaled[:n], targets=self.targets[:n])

    def mirrored(self) -> HumanOverlay:
        """Reflected through the x-z plane, left and right swapped, as curation mirrors clips."""
        from runlab.pipeline.curate.mirror import POS, body_permutation

        perm = body_permutation(self.human_names)
        return HumanOverlay(
            self.human_names,
            self.robot_bodies,
            self.bones,
            self.scaled[:, perm] * POS,
            self.targets[:, perm] * POS,
            (*self.notes, "mirrored clip: the source human is reflected like the robot motion"),
        )


def _body_models(row: dict[str, Any], data_root: Path) -> tuple[Path, bool]:
    from runlab.pipeline.sources.body_model import resolve_body_model_folder

    stored = (row.get("body_model") or "").rpartition("#")[0] or row.get("body_model")
    if stored and stored != "synthetic":
        return Path(stored), False
    return resolve_body_model_folder(None, data_root)


def recompute_human(row: dict[str, Any], data_root: Path, g1: G1, config=None) -> HumanOverlay:
    """The overlay of one stored clip (``row`` from the ``clips`` table)."""
    from runlab.config import config_hash, file_sha256
    from runlab.pipeline.retarget.batch import classify
    from runlab.pipeline.retarget.clip_job import ClipJob, _human_skeleton
    from runlab.pipeline.retarget.config import load_retarget_config
    from runlab.pipeline.retarget.scale_fit import fit_scale
    from runlab.pipeline.retarget.targets import build_targets

    source = Path(row["source_file"])
    if not source.is_file():
        raise HumanSourceError(f"source file {source} is not there any more")
    kind, reason = classify(source)
    if kind not in ("amass", "bvh"):
        raise HumanSourceError(f"{source}: no human source ({reason or f'a {kind} import'})")
    if file_sha256(source) != row["source_sha256"]:
        raise HumanSourceError(f"{source} changed since the clip was retargeted (sha256 differs)")
    config = config or load_retarget_config()
    notes = []
    if config_hash(config.raw) != row.get("retarget_config_hash"):
        notes.append(
            "targets recomputed with the current retarget config, which differs from the one "
            "this clip was made with"
        )
    folder, synthetic = _body_models(row, data_root)
    job = ClipJob(source, row["clip_id"], row["source_sha256"], kind, config.raw, folder, synthetic)
    human = _human_skeleton(job, float(config.raw["output_fps"]))
    fit = fit_scale(human, g1, config)
    targets = build_targets(human, fit, config, g1)
    names = tuple(b.human for b in config.bodies)
    bones = np.array(
        [(names.index(b.chain_parent), k) for k, b in enumerate(config.bodies) if b.chain_parent],
        dtype=np.int64,
    ).reshape(-1, 2)
    overlay = HumanOverlay(
        names,
        targets.body_names,
        bones,
        targets.scaled_position,
        targets.position,
        (*notes, "human skeleton and IK targets recomputed from the source file"),
    )
    return overlay.mirrored() if row.get("mirror") else overlay
