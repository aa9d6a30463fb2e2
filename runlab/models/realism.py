"""FD_frame of one generator on one split's clips (docs/metrics.md "Realism").

The evaluation scores the test split with it; checkpoint selection scores the validation split
with the same code, so the number an epoch is chosen by is the number the report defines.
"""

from __future__ import annotations

import numpy as np

from runlab.models.checkpoint import Generator
from runlab.models.config import CMGConfig
from runlab.models.data import ClipArrays
from runlab.models.metrics import FDResult, block_halves, fd_with_floor, frechet_distance
from runlab.models.rollout import rollout
from runlab.models.stability import LEG_JOINTS


def clip_rollouts(gen: Generator, clips: ClipArrays, samples: int, seed: int) -> list[np.ndarray]:
    """One open-loop rollout per clip (``samples`` per clip for a stochastic generator), each
    from the clip's first frame under the clip's own commands."""
    t_max = max(c.frames for c in clips.clips)
    starts, cmds = [], []
    for clip in clips.clips:
        pad = np.repeat(clip.command[-1:], t_max - clip.frames, axis=0)
        starts.append(clip.motion[0])
        cmds.append(np.concatenate([clip.command, pad])[: t_max - 1])
    starts_a = np.tile(np.asarray(starts), (samples, 1))
    cmds_a = np.tile(np.asarray(cmds), (samples, 1, 1))
    traj = rollout(gen, starts_a, cmds_a, seed=seed)
    return [traj[k][: clips.clips[k % len(clips)].frames] for k in range(len(traj))]


def frame_fd(
    gen: Generator, clips: ClipArrays, trajs: list[np.ndarray], cfg: CMGConfig, seed: int
) -> FDResult:
    """FD between the rollouts' frames and the clips' frames (z-scored, first ``drop_s`` of each
    dropped), with the floor of the clips' alternating 1 s blocks against each other."""
    drop = round(cfg.eval.drop_s * cfg.fps)
    g_frames = np.concatenate([t[drop:] for t in trajs])
    r_frames = np.concatenate([clip.motion[drop:] for clip in clips.clips])
    halves = np.concatenate([block_halves(c.frames - drop, int(cfg.fps)) for c in clips.clips])
    norm = gen.normalizer
    rz = norm.motion_np(r_frames)
    return fd_with_floor(
        norm.motion_np(g_frames), rz[halves == 0], rz[halves == 1], cfg.eval.fd_n, seed
    )


def split_fd(gen: Generator, clips: ClipArrays, cfg: CMGConfig, seed: int) -> FDResult:
    """Roll out every clip once per sample and score its frames."""
    samples = cfg.eval.baseline_samples if gen.model.stochastic else 1
    return frame_fd(gen, clips, clip_rollouts(gen, clips, samples, seed), cfg, seed)


NEAREST_COMMANDS = 25  # training frames per test frame to draw from


def command_matched_frames(
    train: ClipArrays, test: ClipArrays, seed: int, k: int = NEAREST_COMMANDS
) -> list[np.ndarray]:
    """Per test clip, for each of its frames a training frame drawn at random from the ``k``
    with the nearest command (the command box's axes scaled by the training commands' std).

    Scored by ``frame_fd`` like a generator's rollouts, these say how close the training data
    itself comes to the held-out motions under their commands: a conditional generator that
    reproduced its training data exactly would score this. A test motion no training clip
    resembles (another take's arm style, a gait only its mirror covers) shows here, not only
    in the generator's number."""
    from scipy.spatial import cKDTree

    commands = np.concatenate([c.command for c in train.clips])
    motion = np.concatenate([c.motion for c in train.clips])
    scale = np.maximum(commands.std(axis=0), 1e-6)
    tree = cKDTree(commands / scale)
    rng = np.random.default_rng(seed)
    out = []
    for clip in test.clips:
        _, idx = tree.query(clip.command / scale, k=min(k, len(commands)))
        idx = np.asarray(idx).reshape(len(clip.command), -1)
        pick = idx[np.arange(len(idx)), rng.integers(0, idx.shape[1], len(idx))]
        out.append(motion[pick])
    return out


MIN_LEG_STD = 1e-3  # rad


def fd_by_motion(
    gen: Generator, clips: ClipArrays, trajs: list[np.ndarray], cfg: CMGConfig, seed: int
) -> list[dict[str, float | int | str]]:
    """Where FD_frame comes from: per motion (a clip with its mirror), the pooled FD_frame/floor
    without it, the FD of its own frames, and the generated legs' amplitude against the data's.

    A few held-out motions make the whole test split, so one motion the training clips do not
    cover (another subject's style, a faster turn) can carry the number; this says which.
    """
    drop = round(cfg.eval.drop_s * cfg.fps)
    norm = gen.normalizer
    groups = sorted({c.group for c in clips.clips})
    rows: list[dict[str, float | int | str]] = []
    for group in groups:
        own = [k for k, c in enumerate(clips.clips) if c.group == group]
        own_t = [t for k, t in enumerate(trajs) if k % len(clips) in own]
        rest_ids = {c.clip_id for c in clips.clips if c.group != group}
        rest = clips.subset(rest_ids)
        rest_t = [t for k, t in enumerate(trajs) if k % len(clips) not in own]
        data = np.concatenate([clips.clips[k].motion[drop:] for k in own])
        made = np.concatenate([t[drop:] for t in own_t])
        cmd = np.concatenate([clips.clips[k].command[drop:] for k in own])
        data_std, made_std = data[:, LEG_JOINTS].std(0), made[:, LEG_JOINTS].std(0)
        moving = data_std > MIN_LEG_STD  # a leg joint the data holds still has no amplitude
        without = frame_fd(gen, rest, rest_t, cfg, seed) if len(rest) else None
        rows.append(
            {
                "motion": group,
                "clips": len(own),
                "frames": len(data),
                "mean_vx": float(cmd[:, 0].mean()),
                "mean_abs_wz": float(np.abs(cmd[:, 2]).mean()),
                "data_leg_std": float(data_std.mean()),
                "leg_amplitude": (
                    float((made_std[moving] / data_std[moving]).mean())
                    if moving.any()
                    else float("nan")
                ),
                "fd_own": frechet_distance(norm.motion_np(made), norm.motion_np(data)),
                "ratio_without": without.ratio if without else float("nan"),
                "n_without": without.n if without else 0,
            }
        )
    return rows
