"""The per-motion breakdown of FD_frame: which held-out motion carries the number."""

from __future__ import annotations

import dataclasses

import numpy as np
from test_cmg_training import TINY

from runlab.models.checkpoint import Generator
from runlab.models.config import load_cmg_config
from runlab.models.data import ClipArrays, split_clips
from runlab.models.realism import fd_by_motion, frame_fd
from runlab.models.report import motion_table
from runlab.models.synthetic import synthetic_clips
from runlab.models.train_cmg import Trainer
from runlab.robot import load_g1


def _setup(tmp_path):
    cfg = load_cmg_config("cmg.toml", list(TINY))
    names = load_g1().joint_names
    clips = synthetic_clips(12, duration=4.0, joint_names=names)
    trainer = Trainer("cmg", cfg, split_clips(clips, seed=0), 0, tmp_path, progress=False)
    gen = Generator(trainer.model, trainer.normalizer, trainer.standing, {})
    # three motions: clip 0 with a mirrored copy (clip 1's frames), clips 2 and 3 alone
    mirror = dataclasses.replace(
        clips.clips[1], clip_id=clips.clips[0].clip_id + "#mirror", origin=clips.clips[0].clip_id
    )
    held = ClipArrays((clips.clips[0], mirror, *clips.clips[2:4]), clips.fps, clips.joint_names)
    return gen, held, cfg


def _damped(motion: np.ndarray, factor: float) -> np.ndarray:
    out = motion.copy()
    legs = out[:, :12]
    out[:, :12] = legs.mean(0) + factor * (legs - legs.mean(0))
    return out


def test_the_data_itself_scores_unit_amplitude_and_zero_own_fd(tmp_path):
    gen, held, cfg = _setup(tmp_path)
    rows = fd_by_motion(gen, held, [c.motion for c in held.clips], cfg, seed=0)
    assert [r["clips"] for r in rows] == [2, 1, 1]  # a mirror counts with its original
    for r in rows:
        assert np.isclose(r["leg_amplitude"], 1.0)
        assert abs(r["fd_own"]) < 1e-6
    # leaving a motion out is the same FD as scoring the rest directly
    rest = held.subset({c.clip_id for c in held.clips[2:]})
    direct = frame_fd(gen, rest, [c.motion for c in rest.clips], cfg, seed=0)
    assert np.isclose(rows[0]["ratio_without"], direct.ratio)
    assert rows[0]["n_without"] == direct.n


def test_a_damped_motion_is_the_one_that_carries_fd(tmp_path):
    gen, held, cfg = _setup(tmp_path)
    trajs = [c.motion for c in held.clips]
    trajs[3] = _damped(trajs[3], 0.5)
    rows = fd_by_motion(gen, held, trajs, cfg, seed=0)
    damped = next(r for r in rows if r["motion"] == held.clips[3].clip_id)
    others = [r for r in rows if r is not damped]
    assert np.isclose(damped["leg_amplitude"], 0.5)
    assert all(np.isclose(r["leg_amplitude"], 1.0) for r in others)
    assert damped["fd_own"] > 10 * max(abs(r["fd_own"]) for r in others) + 1e-6
    # leaving the damped motion out helps the pooled number most
    assert damped["ratio_without"] < min(r["ratio_without"] for r in others)


def test_the_report_lists_every_motion_with_its_seeds(tmp_path):
    gen, held, cfg = _setup(tmp_path)
    rows = fd_by_motion(gen, held, [c.motion for c in held.clips], cfg, seed=0)
    per_seed = [{"fd_frame": {"by_motion": rows}}, {"fd_frame": {"by_motion": rows}}]
    lines = motion_table({"generators": {"cmg": {"per_seed": per_seed}}}, ["cmg"])
    body = [line for line in lines if line.startswith("| `")]
    assert len(body) == 3 and "1.000 ± 0.000" in body[0]
    assert motion_table({"generators": {"cmg": {"per_seed": [{"fd_frame": {}}]}}}, ["cmg"]) == []


def test_a_motion_whose_legs_stand_still_has_no_amplitude_rather_than_an_infinite_one(tmp_path):
    gen, held, cfg = _setup(tmp_path)
    still = held.clips[3].motion.copy()
    still[:, :12] = still[0, :12]
    clip = held.clips[3]
    frozen = type(clip)(clip.clip_id, still[:, :29], still[:, 29:], clip.command)
    clips = ClipArrays((*held.clips[:3], frozen), held.fps, held.joint_names)
    rows = fd_by_motion(gen, clips, [c.motion for c in clips.clips], cfg, seed=0)
    row = next(r for r in rows if r["motion"] == clip.clip_id)
    assert np.isnan(row["leg_amplitude"]) and row["data_leg_std"] < 1e-12


def test_training_data_at_the_test_commands_is_scored_like_a_generator(tmp_path):
    """The data reference: training frames drawn at the test frames' commands. Drawn from the
    held-out clips themselves it is the spread between clips that share a command (the
    synthetic clips' jittered styles); drawn from a training set whose legs are held still, it
    is far above that."""
    from runlab.models.realism import command_matched_frames

    gen, held, cfg = _setup(tmp_path)
    covered = frame_fd(gen, held, command_matched_frames(held, held, seed=0), cfg, seed=0)
    assert 1.0 < covered.ratio < 10.0
    other = ClipArrays(
        tuple(dataclasses.replace(c, joint_pos=_damped(c.motion, 0.0)[:, :29]) for c in held.clips),
        held.fps, held.joint_names,
    )  # fmt: skip
    away = frame_fd(gen, held, command_matched_frames(other, held, seed=0), cfg, seed=0)
    assert away.ratio > 2 * covered.ratio
