"""Checkpoint selection by long rollouts: commands, the stability check, and which epoch wins."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_cmg_training import TINY

from runlab.config import ConfigError
from runlab.models.config import load_cmg_config
from runlab.models.data import split_clips
from runlab.models.selection import validation_commands
from runlab.models.synthetic import synthetic_clips
from runlab.models.train_cmg import Trainer
from runlab.robot import load_g1

SELECT = (
    "train.selection.seconds=8",
    "train.selection.commands=12",
    "train.selection.start_epoch=1",
)


def _trainer(tmp_path, extra=()):
    cfg = load_cmg_config("cmg.toml", [*TINY, *extra])
    names = load_g1().joint_names
    split = split_clips(synthetic_clips(12, duration=4.0, joint_names=names), seed=0)
    return Trainer("cmg", cfg, split, 0, tmp_path, progress=False)


def test_validation_commands_fill_the_box_with_straight_lines_and_turns():
    low, high = np.array([0.0, -0.3, -0.5]), np.array([2.5, 0.3, 0.5])
    c = validation_commands(3000, low, high, seed=0)
    assert c.shape == (3000, 3) and (c >= low).all() and (c <= high).all()
    zero = (c == 0).mean(0)
    assert np.allclose(zero, 1 / 3, atol=0.04)  # each component zero a third of the time
    assert ((c[:, 0] == 0) & (c[:, 1] == 0) & (np.abs(c[:, 2]) > 0.25)).any()  # turning in place
    assert np.array_equal(c, validation_commands(3000, low, high, seed=0))
    assert not np.array_equal(c, validation_commands(3000, low, high, seed=1))


def test_the_check_sees_a_still_generator_freeze_and_a_runaway_one_diverge(tmp_path):
    from runlab.models.checkpoint import Generator

    trainer = _trainer(
        tmp_path, (*SELECT, "train.selection.seconds=10", "train.selection.commands=40")
    )
    gen = Generator(trainer.model, trainer.normalizer, trainer.standing, {})
    with torch.no_grad():  # every output the standing frame: the legs never move
        for p in trainer.model.parameters():
            p.zero_()
        standing_z = trainer.normalizer.motion(trainer.standing[None])[0]
        trainer.model.bound.set_range(standing_z - 1e-6, standing_z + 1e-6)
    still = trainer.stability(gen)
    assert still["val_judged"] > 0 and still["val_frozen"] == still["val_judged"]
    assert still["val_diverged"] == 0
    with torch.no_grad():  # no bound and a large output: every rollout leaves the joint range
        trainer.model.bound.set_range(standing_z - 1e9, standing_z + 1e9)
        for p in trainer.model.parameters():
            p.fill_(1.0)
    runaway = trainer.stability(gen)
    assert runaway["val_diverged"] == len(trainer.stability.commands)
    assert runaway["val_frozen"] == 0  # a diverged rollout is not counted twice


def test_the_exported_epoch_has_the_fewest_unstable_rollouts_then_the_lowest_loss(tmp_path):
    from runlab.models.checkpoint import load_generator

    trainer = _trainer(tmp_path, (*SELECT, "train.selection.start_epoch=2", "train.epochs=4"))
    real_check, verdicts = trainer.stability, iter([3.0, 0.0, 1.0])

    def check(gen, seed=0):  # the real rollouts, then a verdict that varies by epoch
        row = real_check(gen, seed)
        return {**row, "val_diverged": 0.0, "val_frozen": next(verdicts)}

    trainer.stability = check
    trainer.fit()
    rows = trainer.history
    assert "val_frozen" not in rows[0]  # before start_epoch: not a candidate, not checked
    assert [r["val_frozen"] for r in rows[1:]] == [3.0, 0.0, 1.0]
    assert rows[3]["val_rollout"] < rows[2]["val_rollout"]  # the loss alone would pick epoch 4
    assert load_generator(trainer.generator_path).meta["epoch"] == 3  # the stable one wins
    assert trainer.best[1:] == (3, 0.0)


def test_without_selection_the_lowest_validation_loss_wins(tmp_path):
    from runlab.models.checkpoint import load_generator

    trainer = _trainer(tmp_path, ("train.selection.seconds=0",))
    trainer.fit()
    assert all("val_frozen" not in r for r in trainer.history)
    best = min(trainer.history, key=lambda r: r["val_rollout"])
    assert load_generator(trainer.generator_path).meta["epoch"] == best["epoch"]


def test_selection_settings_are_checked():
    with pytest.raises(ConfigError, match="leaves no window"):
        load_cmg_config("cmg.toml", ["train.selection.seconds=5"])
    with pytest.raises(ConfigError, match="after the last epoch"):
        load_cmg_config("cmg.toml", ["train.selection.seconds=20", "train.epochs=8"])
    with pytest.raises(ConfigError, match="commands >= 1"):
        load_cmg_config("cmg.toml", ["train.selection.commands=0"])
