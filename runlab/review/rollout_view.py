"""The policy rollout view: the simulated G1, the CMG reference pose as a ghost, commanded vs
actual velocity, and the reward terms.

The view takes a :class:`PolicyRollout` (arrays), so it does not depend on how rollouts are
stored. Policy evaluation logs each episode to MCAP (:mod:`runlab.sim.mcap_log`);
:func:`load_rollouts` reads those files back as ``PolicyRollout`` objects for this view.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from runlab.review import blueprint as bp
from runlab.review.config import ReviewConfig
from runlab.review.recording import rrd_recording
from runlab.review.robot_log import log_robot, send_body_poses
from runlab.review.robot_model import RobotGeometry, body_poses
from runlab.review.timeline import Timeline, send_scalars
from runlab.robot import G1

if TYPE_CHECKING:
    from runlab.sim.episode import EpisodeLog


@dataclass(frozen=True)
class PolicyRollout:
    """One episode at the control rate. Velocities are (vx, vy, ωz) in the heading frame."""

    name: str
    fps: float
    qpos: np.ndarray  # (T, 36) the simulated robot: root position, root quat (w x y z), joints
    reference_joint_pos: np.ndarray  # (T, 29) the CMG reference the residual was added to
    command: np.ndarray  # (T, 3)
    velocity: np.ndarray  # (T, 3) measured
    rewards: dict[str, np.ndarray] = field(default_factory=dict)  # term -> (T,)
    meta: dict[str, Any] = field(default_factory=dict)  # policy run, checkpoint, seed, ...

    @property
    def n_frames(self) -> int:
        return int(self.qpos.shape[0])

    @classmethod
    def from_episode(cls, episode: EpisodeLog) -> PolicyRollout:
        """An evaluation episode as the view's input; the total reward is drawn beside its terms."""
        rewards = dict(episode.reward_terms)
        rewards.setdefault("total", episode.reward)
        meta = {**episode.meta, "fell": episode.fell, "steps": episode.n_steps}
        return cls(
            episode.name,
            episode.fps,
            episode.qpos,
            episode.q_ref,
            episode.command,
            episode.velocity,
            rewards,
            meta,
        )


def record_rollout(
    path: Path, rollout: PolicyRollout, geometry: RobotGeometry, g1: G1, config: ReviewConfig
) -> dict[str, Any]:
    """Write the rollout view to ``path``; the ghost is the reference joints on the robot's own
    root, so only the residual separates the two."""
    n = rollout.n_frames
    for name, arr in (
        ("reference_joint_pos", rollout.reference_joint_pos),
        ("command", rollout.command),
        ("velocity", rollout.velocity),
    ):
        if arr.shape[0] != n:
            raise ValueError(f"rollout {rollout.name}: {name} has {arr.shape[0]} frames, not {n}")
    timeline = Timeline.at_rate(n, rollout.fps)
    ghost_q = np.concatenate([rollout.qpos[:, :7], rollout.reference_joint_pos], axis=1)
    layout = bp.rollout_blueprint(bp.eye_for(rollout.qpos[:, :3]))
    with rrd_recording(path, "rollout", f"rollout {rollout.name}", layout) as rec:
        log_robot(rec, bp.ROLLOUT_ROBOT, geometry)
        send_body_poses(
            rec, bp.ROLLOUT_ROBOT, geometry, timeline, *body_poses(g1.mj_model, rollout.qpos)
        )
        log_robot(rec, bp.ROLLOUT_GHOST, geometry, config.color("ghost"))
        send_body_poses(
            rec, bp.ROLLOUT_GHOST, geometry, timeline, *body_poses(g1.mj_model, ghost_q)
        )
        for i, axis in enumerate(("vx", "vy", "wz")):
            both = np.column_stack([rollout.command[:, i], rollout.velocity[:, i]])
            send_scalars(rec, f"{bp.VELOCITY}/{axis}", timeline, both, ["commanded", "actual"])
        for term, values in sorted(rollout.rewards.items()):
            send_scalars(rec, f"{bp.REWARDS}/{term}", timeline, np.asarray(values, np.float64))
        meta = "\n".join(f"- {k}: `{v}`" for k, v in sorted(rollout.meta.items()))
        rec.log(
            bp.ROLLOUT_INFO,
            rr.TextDocument(
                f"# Rollout {rollout.name}\n\n{meta}\n", media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
    return {
        "path": str(path),
        "name": rollout.name,
        "frames": n,
        "rewards": sorted(rollout.rewards),
    }


def load_rollouts(folder_or_files: str | Path | Iterable[str | Path]) -> list[PolicyRollout]:
    """The MCAP episodes in a folder (sorted by name), in one file, or in a list of files and
    folders, as rollouts. A bad file raises ``runlab.sim.mcap_log.EpisodeFileError``."""
    from runlab.sim.mcap_log import read_episode, read_episodes  # the sim side stays optional

    items = [folder_or_files] if isinstance(folder_or_files, str | Path) else folder_or_files
    episodes = []
    for item in map(Path, items):
        episodes.extend(read_episodes(item) if item.is_dir() else [read_episode(item)])
    return [PolicyRollout.from_episode(episode) for episode in episodes]
