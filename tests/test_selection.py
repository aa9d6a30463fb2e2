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
    "train.selection.command_set=random",
    "train.selection.rank=loss",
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
    assert trainer.best[1:3] == (3, 0.0)


def test_a_run_shorter_than_start_epoch_selects_among_its_last_epoch(tmp_path):
    trainer = _trainer(tmp_path, (*SELECT, "train.selection.start_epoch=40", "train.epochs=3"))
    trainer.fit()
    assert ["val_frozen" in r for r in trainer.history] == [False, False, True]
    assert trainer.best[1] == 3 and trainer.generator_path.is_file()


def test_without_selection_the_lowest_validation_loss_wins(tmp_path):
    from runlab.models.checkpoint import load_generator

    trainer = _trainer(tmp_path, ("train.selection.seconds=0", "train.selection.rank=loss"))
    trainer.fit()
    assert all("val_frozen" not in r for r in trainer.history)
    best = min(trainer.history, key=lambda r: r["val_rollout"])
    assert load_generator(trainer.generator_path).meta["epoch"] == best["epoch"]


def test_rank_fd_picks_the_most_realistic_stable_epoch_and_keeps_every_candidate(
    tmp_path, monkeypatch
):
    import runlab.models.train_cmg as train_cmg
    from runlab.models.checkpoint import load_generator

    extra = ("train.selection.start_epoch=2", "train.epochs=4", "train.selection.rank=fd")
    trainer = _trainer(tmp_path, (*SELECT, *extra, "train.selection.keep_candidates=true"))
    real_check, verdicts = trainer.stability, iter([0.0, 0.0, 1.0])
    real_realism, ratios = train_cmg.validation_realism, iter([2.0, 1.0, 0.5])
    measured = []

    def check(gen, seed=0):
        return {**real_check(gen, seed), "val_diverged": 0.0, "val_frozen": next(verdicts)}

    def realism(*args):  # the real FD, then a ratio that varies by epoch
        row = real_realism(*args)
        measured.append(row["val_fd_ratio"])
        return {**row, "val_fd_ratio": next(ratios)}

    trainer.stability = check
    monkeypatch.setattr(train_cmg, "validation_realism", realism)
    trainer.fit()
    assert len(measured) == 3 and all(np.isfinite(measured)) and min(measured) > 0
    assert "val_fd_ratio" not in trainer.history[0]
    # epoch 4 is the most realistic but freezes; of the stable ones epoch 3 has the lower FD
    assert load_generator(trainer.generator_path).meta["epoch"] == 3
    assert trainer.best[1:] == (3, 0.0, 1.0)
    kept = sorted(p.name for p in (tmp_path / "epochs").iterdir())
    assert kept == ["epoch_002.pt", "epoch_003.pt", "epoch_004.pt"]
    chosen = load_generator(trainer.generator_path).model.state_dict()
    same = load_generator(tmp_path / "epochs" / "epoch_003.pt").model.state_dict()
    assert all(torch.equal(chosen[k], same[k]) for k in chosen)


def test_grid_commands_are_the_evaluation_grid(tmp_path):
    from runlab.models.stability import grid

    trainer = _trainer(tmp_path, (*SELECT, "train.selection.command_set=grid"))
    assert np.array_equal(trainer.stability.commands, grid(trainer.cfg.eval))


def test_validation_realism_is_below_the_floor_for_the_data_and_far_above_for_a_still_pose(
    tmp_path,
):
    from runlab.models.checkpoint import Generator
    from runlab.models.realism import frame_fd

    trainer = _trainer(tmp_path)
    gen = Generator(trainer.model, trainer.normalizer, trainer.standing, {})
    clips, cfg = trainer.val_clips, trainer.cfg
    itself = frame_fd(gen, clips, [c.motion for c in clips.clips], cfg, seed=0)
    assert 0 <= itself.fd < itself.floor  # every half is a part of the whole
    still = [np.repeat(trainer.standing.numpy()[None], c.frames, 0) for c in clips.clips]
    assert frame_fd(gen, clips, still, cfg, seed=0).ratio > 10 * max(itself.ratio, 0.1)


def test_selection_settings_are_checked():
    with pytest.raises(ConfigError, match="leaves no window"):
        load_cmg_config("cmg.toml", ["train.selection.seconds=5"])
    with pytest.raises(ConfigError, match="commands >= 1"):
        load_cmg_config("cmg.toml", ["train.selection.commands=0"])
    with pytest.raises(ConfigError, match="command_set must be one of"):
        load_cmg_config("cmg.toml", ["train.selection.command_set=box"])
    with pytest.raises(ConfigError, match="rank one of"):
        load_cmg_config("cmg.toml", ["train.selection.rank=fid"])


def test_off_grid_stability_judges_random_commands_from_standing(tmp_path):
    from runlab.models.checkpoint import Generator
    from runlab.models.eval_cmg import Reference, off_grid_stability
    from runlab.models.stability import grid, speed_reference

    extra = ("eval.stability_s=10", "eval.drift_early_s=[1.0, 4.0]",
             "eval.drift_late_s=[6.0, 10.0]", "eval.off_grid_commands=24")  # fmt: skip
    trainer = _trainer(tmp_path, extra)
    cfg, g1 = trainer.cfg, load_g1()
    split = split_clips(synthetic_clips(12, duration=4.0, joint_names=g1.joint_names), seed=0)
    speed = speed_reference(split.train, int(cfg.eval.freeze_window_s * cfg.fps))
    ref = Reference(split, None, speed, {}, None)
    gen = Generator(trainer.model, trainer.normalizer, trainer.standing, {})
    with torch.no_grad():  # the standing frame forever: every judged command freezes
        for p in trainer.model.parameters():
            p.zero_()
        standing_z = trainer.normalizer.motion(trainer.standing[None])[0]
        trainer.model.bound.set_range(standing_z - 1e-6, standing_z + 1e-6)
    out = off_grid_stability(gen, ref, cfg, g1, seed=0)
    assert out["rollouts"] == 24 and out["divergence_rate"] == 0.0
    assert out["freeze_judged"] > 0 and out["freeze_rate"] == 1.0
    on_grid = {tuple(c) for c in grid(cfg.eval).round(3)}
    assert not on_grid & {tuple(c) for c in out["frozen_commands"] if any(c)}  # between cells


def test_the_report_says_when_checkpoints_were_selected_on_the_checked_rollouts():
    from runlab.models.eval_cmg_stage import selection_info
    from runlab.models.report import selection_line

    grid60 = ["train.selection.seconds=60", "train.selection.command_set=grid"]
    assert selection_info(load_cmg_config("cmg.toml", grid60))["on_eval_grid"]
    short = [*grid60, "train.selection.seconds=20"]
    assert not selection_info(load_cmg_config("cmg.toml", short))["on_eval_grid"]
    random = [*grid60, "train.selection.command_set=random"]
    assert not selection_info(load_cmg_config("cmg.toml", random))["on_eval_grid"]
    info = selection_info(load_cmg_config("cmg.toml", [*grid60, "train.selection.rank=fd"]))
    results = {"selection": info, "generators": {"cmg": {"per_seed": [{"epoch": 51}]}}}
    line = selection_line(results, ["cmg"])
    assert "cmg [51]" in line and "grid commands" in line and "FD_frame" in line
