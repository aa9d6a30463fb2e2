"""Training: scheduled sampling feeds predictions back, schedules, sampler, exact resume."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from runlab.config import ConfigError
from runlab.models.cmg import CMG
from runlab.models.config import (
    CMGModelConfig,
    SamplerConfig,
    ScheduleConfig,
    TrainConfig,
    load_cmg_config,
)
from runlab.models.data import Windows, make_windows, split_clips
from runlab.models.schedule import lr_factor, phase_name, student_probability
from runlab.models.synthetic import synthetic_clips
from runlab.models.train_cmg import (
    Trainer,
    rollout_loss,
    train_config_for,
    window_feature,
    window_sampler,
)
from runlab.robot import load_g1

TINY = [
    "model.hidden=16",
    "model.experts=2",
    "model.gate_hidden=8",
    "baseline.hidden=16",
    "baseline.latent=4",
    "train.epochs=3",
    "train.iterations_per_epoch=3",
    "train.batch_size=16",
    "train.rollout=3",
    "train.val_windows=16",
    "train.warmup_epochs=1",
    "train.schedule.teacher_epochs=1",
    "train.schedule.ramp_epochs=1",
]


def _model_and_windows():
    torch.manual_seed(0)
    model = CMG(CMGModelConfig(hidden=16, experts=2, gate_hidden=8))
    m = torch.randn(5, 4, 58)
    c = torch.rand(5, 4, 3)
    return model, m, c


def test_student_mode_feeds_predictions_back():
    model, m, c = _model_and_windows()
    seen: list[torch.Tensor] = []
    rollout_loss(model, m, c, 1.0, record=seen)
    with torch.no_grad():
        first = model(m[:, 0], c[:, 0])
        second = model(first, c[:, 1])
    torch.testing.assert_close(seen[1], first)
    torch.testing.assert_close(seen[2], second)
    assert not torch.allclose(seen[1], m[:, 1])


def test_teacher_mode_feeds_ground_truth():
    model, m, c = _model_and_windows()
    seen: list[torch.Tensor] = []
    rollout_loss(model, m, c, 0.0, record=seen)
    for k in range(3):
        torch.testing.assert_close(seen[k], m[:, k])


def test_student_loss_differs_and_gradient_flows_through_feedback():
    model, m, c = _model_and_windows()
    teacher, _ = rollout_loss(model, m, c, 0.0)
    student, _ = rollout_loss(model, m, c, 1.0)
    assert abs(teacher.item() - student.item()) > 1e-6
    m0 = m.clone().requires_grad_(True)
    loss, _ = rollout_loss(model, m0, c, 1.0)
    loss.backward()
    assert m0.grad[:, 0].abs().sum() > 0  # step 0's input reaches later steps' losses
    # in student mode later ground-truth frames are targets only, never inputs
    other = m.clone()
    other[:, 1:] = torch.randn_like(other[:, 1:])
    a: list[torch.Tensor] = []
    b: list[torch.Tensor] = []
    rollout_loss(model, m, c, 1.0, record=a)
    rollout_loss(model, other, c, 1.0, record=b)
    for x, y in zip(a, b, strict=True):
        torch.testing.assert_close(x, y)


def test_mixed_mode_uses_both():
    model, m, c = _model_and_windows()
    m = m.repeat(40, 1, 1)
    c = c.repeat(40, 1, 1)
    seen: list[torch.Tensor] = []
    rollout_loss(model, m, c, 0.5, generator=torch.Generator().manual_seed(0), record=seen)
    from_truth = (seen[1] == m[:, 1]).all(dim=1).float().mean().item()
    assert 0.3 < from_truth < 0.7


def test_schedules():
    s = ScheduleConfig(teacher_epochs=2, ramp_epochs=4, final_student_prob=1.0)
    probs = [student_probability(e, s) for e in range(8)]
    assert probs[:2] == [0.0, 0.0] and probs[-1] == 1.0
    assert all(b >= a for a, b in itertools.pairwise(probs))
    assert [phase_name(e, s) for e in (0, 3, 7)] == ["teacher", "scheduled", "student"]
    t = TrainConfig(epochs=10, iterations_per_epoch=10, warmup_epochs=1, lr_min_ratio=0.1)
    factors = [lr_factor(i, t) for i in range(100)]
    assert max(factors) <= 1.0 and min(factors[10:]) >= 0.1 - 1e-12
    assert factors[9] == 1.0 and factors[-1] < 0.15


def test_weighted_sampler_flattens_speeds():
    data = synthetic_clips(10, duration=6.0)
    windows = make_windows(data, 5)
    sampler = window_sampler(windows, TrainConfig(), seed=0)
    report = sampler.report(n_draws=20_000)
    assert report.ratio_after_sampled > report.ratio_before


def _windows(commands: list[tuple[float, float, float, int]]) -> Windows:
    """Windows of 5 frames over segments of constant (vx, vy, wz) held for n frames."""
    cmd = np.concatenate([np.tile([[vx, vy, wz]], (n, 1)) for vx, vy, wz, n in commands])
    starts = np.concatenate(
        [
            o + np.arange(n - 4)
            for o, (*_, n) in zip(np.cumsum([0] + [c[3] for c in commands]), commands, strict=False)
        ]
    )
    return Windows(np.zeros((len(cmd), 58), np.float32), cmd.astype(np.float32), starts, 5)


def test_gait_speed_sampler_draws_turning_in_place_as_a_gait_not_as_standing():
    # Standing dominates the slowest bin; turning in place shares it when only (vx, vy) counts.
    w = _windows([(0.0, 0.0, 0.0, 2000), (0.0, 0.0, 0.5, 200), (1.0, 0.0, 0.0, 1000)])
    turning = w.command[w.starts, 2] > 0.25

    def share(feature: str) -> float:
        sampler = window_sampler(w, TrainConfig(sampler=SamplerConfig(feature=feature)), seed=0)
        return float(turning[sampler.indices(0, 20_000)].mean())

    np.testing.assert_allclose(window_feature(w, "gait_speed")[turning], 0.25)
    assert share("speed") < 0.06  # about 200/2200 of the slowest bin's half
    assert share("gait_speed") > 0.25  # a bin of its own: about a third of all draws
    with pytest.raises(ValueError, match="gait_speed"):
        window_feature(w, "yaw")


def test_the_baseline_may_stop_at_its_own_epoch_cap():
    cfg = load_cmg_config("cmg.toml", [*TINY, "train.epochs=5", "baseline.max_epochs=3"])
    assert train_config_for("baseline", cfg).epochs == 3
    assert train_config_for("cmg", cfg).epochs == 5
    quick = load_cmg_config("cmg.toml", [*TINY, "train.epochs=2", "baseline.max_epochs=3"])
    assert train_config_for("baseline", quick).epochs == 2  # a quick run shortens both
    uncapped = load_cmg_config("cmg.toml", [*TINY, "baseline.max_epochs=0"])
    assert train_config_for("baseline", uncapped) == uncapped.train
    with pytest.raises(ConfigError, match="max_epochs"):
        load_cmg_config("cmg.toml", ["baseline.max_epochs=-1"])
    with pytest.raises(ConfigError, match="feature"):
        load_cmg_config("cmg.toml", ["train.sampler.feature=yaw"])


LONG = ["train.long_rollout.every=2", "train.long_rollout.steps=6", "train.long_rollout.tail=4"]


def _trainer(tmp_path, name, extra=()):
    cfg = load_cmg_config("cmg.toml", [*TINY, *extra])
    names = load_g1().joint_names  # the trainer bounds the generator to the G1's joint range
    split = split_clips(synthetic_clips(12, duration=4.0, joint_names=names), seed=0)
    return Trainer("cmg", cfg, split, 0, tmp_path / name, progress=False)


EMA = ("train.ema_decay=0.9",)
SELECT = (
    "train.selection.seconds=8",
    "train.selection.commands=8",
    "train.selection.start_epoch=1",
)


@pytest.mark.parametrize(
    "extra", [(), LONG, EMA, SELECT], ids=["plain", "long_rollout", "ema", "selection"]
)
def test_resume_reproduces_the_uninterrupted_run(tmp_path, extra):
    straight = _trainer(tmp_path, "straight", extra)
    straight.fit()
    interrupted = _trainer(tmp_path, "resumed", extra)
    interrupted.fit(stop_after=1)
    resumed = _trainer(tmp_path, "resumed", extra)  # a fresh process: everything from last.pt
    result = resumed.fit(resume=True)
    assert result.resumed_from == 1
    for (name, a), (_, b) in zip(
        straight.model.state_dict().items(), resumed.model.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name
    if straight.average is not None:  # the average resumes too, not from the raw weights
        for (name, a), (_, b) in zip(
            straight.evaluated.state_dict().items(),
            resumed.evaluated.state_dict().items(),
            strict=True,
        ):
            assert torch.equal(a, b), name
    assert straight.history == resumed.history
    assert straight.best == resumed.best
    assert ("train_long" in straight.history[-1]) == (extra is LONG)  # the loss ran, and is logged
    assert (
        straight.optimizer.state_dict()["state"][0]["step"]
        == resumed.optimizer.state_dict()["state"][0]["step"]
    )


def test_weight_average_is_what_is_validated_and_exported(tmp_path):
    from runlab.models.checkpoint import load_generator

    trainer = _trainer(tmp_path, "ema", EMA)
    trainer.fit()
    raw, avg = trainer.model.state_dict(), trainer.evaluated.state_dict()
    assert any(not torch.equal(raw[k], avg[k]) for k in raw)  # a different set of weights ...
    assert all(raw[k].shape == avg[k].shape for k in raw)
    exported = load_generator(trainer.out_dir / "generator_last.pt").model.state_dict()
    for k in avg:  # ... and the one the generator file carries
        assert torch.equal(exported[k], avg[k]), k
    with pytest.raises(ConfigError, match="ema_decay"):
        load_cmg_config("cmg.toml", ["train.ema_decay=1.0"])


def test_weight_average_follows_the_weights_by_its_decay():
    from runlab.models.ema import WeightAverage

    model = torch.nn.Linear(2, 1)
    average = WeightAverage(model, decay=0.5)
    start = model.weight.detach().clone()
    with torch.no_grad():
        model.weight.add_(1.0)
    average.update(model)  # warm-up: min(0.5, 2 / 11) keeps 2/11 of the old value
    torch.testing.assert_close(average.model.weight, start + 9 / 11)
    for _ in range(60):
        average.update(model)
    torch.testing.assert_close(average.model.weight, model.weight)  # converges to fixed weights


def test_generator_checkpoint_loads_weights_only(tmp_path):
    from runlab.models.checkpoint import load_generator

    trainer = _trainer(tmp_path, "ckpt")
    trainer.fit()
    gen = load_generator(trainer.generator_path)
    assert gen.kind == "cmg" and gen.standing.shape == (58,)
    assert gen.meta["epoch"] >= 1


def test_trainer_sets_the_g1_joint_range_on_the_model(tmp_path):
    from runlab.models.checkpoint import load_generator
    from runlab.models.joint_range import UNBOUNDED

    trainer = _trainer(tmp_path, "range")
    assert trainer.cfg.model.joint_range  # the default config bounds the generator
    trainer.fit()
    gen = load_generator(trainer.generator_path)
    n, b = gen.normalizer, gen.model.bound
    g1 = load_g1()
    np.testing.assert_allclose(b.low[:29] * n.std[:29] + n.mean[:29], g1.lower, atol=1e-4)
    np.testing.assert_allclose(b.high[:29] * n.std[:29] + n.mean[:29], g1.upper, atol=1e-4)
    assert bool((b.low[29:] == -UNBOUNDED).all() and (b.high[29:] == UNBOUNDED).all())


def test_a_late_long_rollout_start_leaves_the_earlier_epochs_as_they_were(tmp_path):
    plain = _trainer(tmp_path, "plain")
    plain.fit(stop_after=2)
    late = _trainer(tmp_path, "late", (*LONG, "train.long_rollout.start_epoch=3"))
    late.fit(stop_after=2)
    for (name, a), (_, b) in zip(
        plain.model.state_dict().items(), late.model.state_dict().items(), strict=True
    ):
        assert torch.equal(a, b), name  # epochs 1-2: the same training, bit for bit
    late.fit(resume=True)
    assert ["train_long" in row for row in late.history] == [False, False, True]
    with pytest.raises(ConfigError, match="start_epoch"):
        load_cmg_config("cmg.toml", ["train.long_rollout.start_epoch=0"])


def test_settling_anchors_start_off_standing_and_return_to_it_under_the_zero_command():
    from runlab.models.config import config_from_raw
    from runlab.models.train_cmg import with_settling_anchors

    data = synthetic_clips(n_clips=2, duration=2.0)
    standing = data.clips[0].motion[0]
    out = with_settling_anchors(data, standing, 3, 2.0, 0.05, 0.3, seed=0)
    assert len(out) == len(data) + 3
    for clip in out.clips[-3:]:
        start = np.abs(clip.joint_pos[0] - standing[:29])
        end = np.abs(clip.joint_pos[-1] - standing[:29])
        assert start.max() > 0.02 and end.max() < start.max() * 0.01
        assert not clip.command.any()
        q, qd = clip.joint_pos, clip.joint_vel  # velocities agree with the positions
        central = (q[2:] - q[:-2]) * data.fps / 2
        np.testing.assert_allclose(central, qd[1:-1], atol=0.005 * np.abs(qd).max())
    again = with_settling_anchors(data, standing, 3, 2.0, 0.05, 0.3, seed=0)
    np.testing.assert_array_equal(again.clips[-1].joint_pos, out.clips[-1].joint_pos)
    with pytest.raises(ConfigError, match="standing_settle"):
        config_from_raw({"train": {"standing_settle_tau_s": 0.0}})


def test_standing_anchor_adds_a_still_clip_under_the_zero_command():
    from runlab.models.config import config_from_raw
    from runlab.models.train_cmg import with_standing_anchor

    data = synthetic_clips(n_clips=2, duration=2.0)
    standing = data.clips[0].motion[0]
    anchored = with_standing_anchor(data, standing, 1.5)
    assert len(anchored) == len(data) + 1
    clip = anchored.clips[-1]
    assert clip.frames == round(1.5 * data.fps)
    assert np.allclose(clip.joint_pos, standing[:29]) and not clip.joint_vel.any()
    assert not clip.command.any()
    with pytest.raises(ConfigError, match="standing_anchor_s"):
        config_from_raw({"train": {"standing_anchor_s": -1.0}})
