"""Training of a generator (CMG or the CVAE baseline) on rollout windows with scheduled sampling.

One epoch is ``iterations_per_epoch`` batches drawn by the velocity-weighted sampler. Each batch
is a set of windows of ``rollout + 1`` frames: the model predicts every next frame, and from the
second step on each sample is fed either the ground truth (teacher) or its own previous prediction
(student) with the epoch's student probability. Everything random is drawn from generators that
the checkpoint saves, so an interrupted run resumed from ``last.pt`` continues bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from torch import nn

from runlab.models.checkpoint import Generator, MotionModel, build_model
from runlab.models.config import SAMPLER_FEATURES, CMGConfig, TrainConfig, section_dict
from runlab.models.data import (
    NUM_JOINTS,
    Clip,
    ClipArrays,
    DataError,
    Split,
    Windows,
    make_windows,
)
from runlab.models.data_grid import with_data_grid
from runlab.models.ema import WeightAverage
from runlab.models.gait_speed import gait_speed
from runlab.models.joint_range import z_bounds
from runlab.models.long_rollout import free_rollout, tail_statistics_loss
from runlab.models.normalization import Normalizer
from runlab.models.schedule import lr_factor, phase_name, student_probability
from runlab.models.selection import StabilityCheck, validation_realism
from runlab.models.start_clips import with_start_clips

console = Console()


def rollout_loss(
    model: MotionModel,
    motion: torch.Tensor,
    command: torch.Tensor,
    p_student: float,
    *,
    noise: float = 0.0,
    generator: torch.Generator | None = None,
    detach_feedback: bool = False,
    record: list[torch.Tensor] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean MSE over a multi-step rollout (normalised windows (B, L+1, D)); returns (mse, aux).

    ``record`` (tests) receives the motion input of every step before noise is added.
    """
    steps = motion.shape[1] - 1
    current = motion[:, 0]
    mse = motion.new_zeros(())
    aux = motion.new_zeros(())
    for k in range(steps):
        if record is not None:
            record.append(current.detach().clone())
        x = current
        if noise > 0:
            x = x + noise * torch.randn(x.shape, generator=generator, dtype=x.dtype)
        target = motion[:, k + 1]
        pred, extra = model.step_train(x, command[:, k], target, generator)
        mse = mse + torch.mean((pred - target) ** 2)
        aux = aux + extra
        if k + 1 < steps:
            feed = pred.detach() if detach_feedback else pred
            if p_student >= 1.0:
                current = feed
            elif p_student <= 0.0:
                current = target
            else:
                use = torch.rand((x.shape[0], 1), generator=generator) < p_student
                current = torch.where(use, feed, target)
    return mse / steps, aux / steps


@torch.no_grad()
def generated_rollout_mse(
    model: MotionModel, motion: torch.Tensor, command: torch.Tensor, teacher: bool, seed: int = 0
) -> float:
    """Validation: the generation path (prior samples for a CVAE), teacher-forced or open loop."""
    gen = torch.Generator().manual_seed(seed)
    current, total = motion[:, 0], 0.0
    for k in range(motion.shape[1] - 1):
        pred = model.step(current, command[:, k], gen)
        total += float(torch.mean((pred - motion[:, k + 1]) ** 2))
        current = motion[:, k + 1] if teacher else pred
    return total / (motion.shape[1] - 1)


STANDING_CANDIDATES = 8  # the stillest frames (one per clip) tried by the hold check


PoseCheck = Callable[[np.ndarray, float], np.ndarray]  # (K, 58) frames, seconds -> (K,) held


def standing_frame(split: Split, hold_s: float = 0.0, holds: PoseCheck | None = None) -> np.ndarray:
    """The frame of :func:`standing_choice`."""
    return standing_choice(split, hold_s, holds)[0]


def standing_choice(
    split: Split, hold_s: float = 0.0, holds: PoseCheck | None = None
) -> tuple[np.ndarray, bool]:
    """The stillest training frame with a (near) zero command, and True; the robot's default
    pose and False if none.

    With ``hold_s`` > 0 and a check ``holds`` (the stage passes the policy simulator's,
    ``runlab.sim.feasibility.poses_hold``), the stillest of the clips' stillest frames that
    stands ``hold_s`` with zero residual, and the default pose when none does: real G1 takes
    stand with straight knees and the feet unevenly rolled, balanced by the robot's own
    controller, and a prior whose standing reference falls in a second gives the residual policy
    nothing to start from."""
    candidates: list[tuple[float, np.ndarray]] = []
    for clip in split.train.clips:
        still = np.linalg.norm(clip.command, axis=1) < 0.05
        if still.any():
            score = np.where(still, np.linalg.norm(clip.joint_vel, axis=1), np.inf)
            i = int(np.argmin(score))
            candidates.append((float(score[i]), clip.motion[i]))
    candidates.sort(key=lambda c: c[0])
    if candidates and (hold_s <= 0 or holds is None):
        return candidates[0][1], True
    if candidates and holds is not None:
        held = holds(np.stack([m for _, m in candidates[:STANDING_CANDIDATES]]), hold_s)
        if held.any():
            return candidates[int(np.argmax(held))][1], True
    from runlab.robot import load_g1

    return np.concatenate([load_g1().default_qpos()[7:], np.zeros(29)]), False


def with_standing_anchor(train: ClipArrays, standing: np.ndarray, seconds: float) -> ClipArrays:
    """The training clips plus one clip of ``standing`` held still under the zero command.

    The data's near-zero commands are mostly the moments around starts and stops, where the feet
    still step; without an anchor the generator learns to step at (0, 0, 0) and its reference
    cannot be held by the policy's PD controller with a zero residual
    (runlab/sim/feasibility.py). The anchor makes the standing frame a fixed point."""
    n = max(2, round(seconds * train.fps))
    q = np.repeat(np.asarray(standing[:NUM_JOINTS], dtype=np.float64)[None], n, axis=0)
    anchor = Clip(
        "standing-anchor",
        q,
        np.zeros_like(q),
        np.zeros((n, 3)),
        np.ones((n, 2)),
    )
    return ClipArrays((*train.clips, anchor), train.fps, train.joint_names, train.source)


def with_settling_anchors(
    train: ClipArrays,
    standing: np.ndarray,
    count: int,
    seconds: float,
    offset_rad: float,
    tau_s: float,
    seed: int,
) -> ClipArrays:
    """The training clips plus ``count`` clips that start at ``standing`` moved by a random joint
    offset and settle back to it (exponentially, time constant ``tau_s``) under the zero command.

    A still anchor makes standing a fixed point of the data, but a generator that is pushed off
    it by its own rounding need not come back: these clips show the return, so standing becomes
    an attractor of the autoregressive rollout."""
    rng = np.random.default_rng(seed)
    n = max(2, round(seconds * train.fps))
    t = np.arange(n)[:, None] / train.fps
    q0 = np.asarray(standing[:NUM_JOINTS], dtype=np.float64)[None]
    clips = list(train.clips)
    for i in range(count):
        offset = rng.normal(0.0, offset_rad, (1, NUM_JOINTS))
        q = q0 + offset * np.exp(-t / tau_s)
        qd = -offset / tau_s * np.exp(-t / tau_s)
        clips.append(Clip(f"standing-settle-{i}", q, qd, np.zeros((n, 3)), np.ones((n, 2))))
    return ClipArrays(tuple(clips), train.fps, train.joint_names, train.source)


def window_feature(windows: Windows, feature: str) -> np.ndarray:
    """Per window, the mean of what the sampler balances: planar speed, vx, or gait speed
    |(vx, vy, r ωz)| (runlab.models.gait_speed). Planar speed files turning in place
    with standing, so the flattened histogram draws it at a quarter of its share of the data;
    gait speed gives it the weight of walking as fast as its feet move."""
    if feature not in SAMPLER_FEATURES:
        raise ValueError(f"train.sampler.feature must be one of {SAMPLER_FEATURES}: {feature!r}")
    rows = windows.starts[:, None] + np.arange(windows.length)[None, :]
    cmd = windows.command[rows].astype(np.float64)
    if feature == "vx":
        return cmd[..., 0].mean(1)
    if feature == "speed":
        return np.hypot(cmd[..., 0], cmd[..., 1]).mean(1)
    return gait_speed(cmd).mean(1)


def window_sampler(windows: Windows, tc: TrainConfig, seed: int):
    """The store's speed-balanced sampler over these windows; gait speed uses the speed bins."""
    from runlab.datasets.sampler import SpeedBalancedSampler
    from runlab.datasets.store_config import load_store_config

    sc = tc.sampler
    values = window_feature(windows, sc.feature)
    return SpeedBalancedSampler(
        values,
        load_store_config().bins["speed" if sc.feature == "gait_speed" else sc.feature],
        alpha=sc.alpha,
        max_weight_ratio=sc.max_weight_ratio,
        seed=seed + 1,
        feature=sc.feature,
    )


def train_config_for(kind: str, cfg: CMGConfig) -> TrainConfig:
    """The training settings of one generator kind. The baseline may stop earlier, at
    ``baseline.max_epochs`` (the CVAE's FD_frame got worse from 48 to 72 epochs while the CMG's
    improved); a shorter ``train.epochs`` (a quick run) shortens both. The rest is shared, so the
    comparison is between models, not recipes."""
    cap = cfg.baseline.max_epochs if kind == "baseline" else 0
    if cap <= 0 or cap >= cfg.train.epochs:
        return cfg.train
    return dataclasses.replace(cfg.train, epochs=cap)


@dataclass
class TrainResult:
    out_dir: Path
    generator: Path
    history: list[dict[str, Any]]
    best_epoch: int
    sampler_report: dict[str, Any]
    seconds: float
    resumed_from: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class Trainer:
    def __init__(
        self,
        kind: str,
        cfg: CMGConfig,
        split: Split,
        seed: int,
        out_dir: Path,
        meta: dict[str, Any] | None = None,
        progress: bool = True,
        standing_check: PoseCheck | None = None,
    ):
        """``standing_check``: whether poses stand under zero residual (the stage passes the
        policy simulator's); without it the standing frame is the stillest, unchecked."""
        self.kind, self.cfg, self.seed, self.out_dir = kind, cfg, seed, Path(out_dir)
        self.meta, self.progress = dict(meta or {}), progress
        tc = self.train_cfg = train_config_for(kind, cfg)
        nc = cfg.normalization
        self.normalizer = Normalizer.fit(
            split.train.motion(),
            split.train.commands(),
            nc.std_floor,
            nc.command_box_min,
            nc.command_box_max,
        )
        standing, self.standing_from_data = standing_choice(
            split, tc.standing_hold_s, standing_check
        )
        self.standing = torch.tensor(standing, dtype=torch.float32)
        self.joint_names = split.train.joint_names
        train = split.train
        anchor = self.standing.double().numpy()
        if tc.standing_anchor_s > 0:
            train = with_standing_anchor(train, anchor, tc.standing_anchor_s)
        if tc.standing_settle_clips > 0:
            train = with_settling_anchors(
                train, anchor, tc.standing_settle_clips, 6 * tc.standing_settle_tau_s + 1.0,
                tc.standing_settle_offset_rad, tc.standing_settle_tau_s, seed,
            )  # fmt: skip
        self.start_clips = 0
        if tc.start_clips == "all" or (tc.start_clips == "auto" and not self.standing_from_data):
            train, self.start_clips = with_start_clips(
                train, anchor, tc.start_hold_s, tc.start_blend_s, tc.start_follow_s
            )
        self.train_w = make_windows(train, tc.rollout + 1)
        self.val_clips = split.val
        self.val_w = make_windows(split.val, tc.rollout + 1)
        self.train_m, self.train_c = self._scaled(self.train_w)
        self.val_m, self.val_c = self._val_batch()
        self.sampler = window_sampler(self.train_w, tc, seed)
        self.sampler_report = self.sampler.report(n_draws=50_000).as_dict()
        self.long_w = self.long_m = self.long_c = self.long_sampler = None
        if tc.long_rollout.every > 0:
            try:
                self.long_w = make_windows(split.train, tc.long_rollout.steps + 1)
            except DataError as exc:
                raise DataError(
                    f"train.long_rollout.steps = {tc.long_rollout.steps} needs training clips of "
                    f"{tc.long_rollout.steps + 1} frames: {exc} (shorten it or set every = 0)"
                ) from exc
            self.long_m, self.long_c = self._scaled(self.long_w)
            self.long_sampler = window_sampler(self.long_w, tc, seed + 1000)
        torch.manual_seed(seed)
        sizes = section_dict(cfg.model if kind == "cmg" else cfg.baseline)
        self.model = build_model(kind, sizes)
        if self.model.bound is not None:
            self.model.bound.set_range(*self._joint_range_z())
        self.optimizer = torch.optim.AdamW(
            self.model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay
        )
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, lambda s: lr_factor(s, tc)
        )
        self.average = WeightAverage(self.model, tc.ema_decay) if tc.ema_decay > 0 else None
        self.generator = torch.Generator().manual_seed(seed + 2)
        self.epoch = 0  # next epoch to run
        self.history: list[dict[str, Any]] = []
        # (val_rollout, epoch, unstable validation rollouts, rank score): fewest unstable, then
        # the lowest score (the validation loss, or validation FD_frame/floor with rank = "fd")
        self.best = (float("inf"), -1, float("inf"), float("inf"))
        self.stability = (
            StabilityCheck.build(  # on the data's grid when [eval] grid = "data"
                split.train, with_data_grid(cfg, split.train.commands()), *self._joint_range_rad()
            )
            if tc.selection.seconds > 0
            else None
        )

    def _g1_range(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The G1's joint range (rad), or None when the data is not in the G1's joint order."""
        from runlab.robot import load_g1

        g1 = load_g1()
        if tuple(self.joint_names) != tuple(g1.joint_names):
            return None
        return np.asarray(g1.lower), np.asarray(g1.upper)

    def _joint_range_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """For the stability check: unbounded for another robot's data."""
        found = self._g1_range()
        if found is None:
            inf = np.full(len(self.joint_names), np.inf)
            return -inf, inf
        return found

    def _joint_range_z(self) -> tuple[torch.Tensor, torch.Tensor]:
        found = self._g1_range()
        if found is None:
            raise ValueError(
                f"model.joint_range needs the G1's joint order; the data has {self.joint_names[:3]}"
                "... (set model.joint_range = false for data of another robot)"
            )
        n = self.normalizer
        lower = torch.as_tensor(found[0], dtype=torch.float32)
        upper = torch.as_tensor(found[1], dtype=torch.float32)
        return z_bounds(lower, upper, n.mean.float(), n.std.float())

    def _scaled(self, w: Windows) -> tuple[torch.Tensor, torch.Tensor]:
        m = self.normalizer.motion(torch.from_numpy(w.motion))
        c = self.normalizer.command(torch.from_numpy(w.command))
        return m, c

    def _val_batch(self) -> tuple[torch.Tensor, torch.Tensor]:
        w = self.val_w
        n = min(self.cfg.train.val_windows, len(w.starts))
        idx = np.linspace(0, len(w.starts) - 1, n).round().astype(np.int64)
        m, c = w.gather(idx)
        return (
            self.normalizer.motion(torch.from_numpy(m)),
            self.normalizer.command(torch.from_numpy(c)),
        )

    def _batch(self, idx: np.ndarray, long: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        if long:  # drawn only when long rollouts are configured, which made these
            assert self.long_w is not None and self.long_m is not None and self.long_c is not None
            w, m, c = self.long_w, self.long_m, self.long_c
        else:
            w, m, c = self.train_w, self.train_m, self.train_c
        rows = torch.from_numpy(w.starts[idx][:, None] + np.arange(w.length)[None, :])
        return m[rows], c[rows]

    def _long_loss(self, idx: np.ndarray) -> torch.Tensor:
        """Tail statistics of a free rollout from a data frame under the data's commands."""
        m, c = self._batch(idx, long=True)
        gen = free_rollout(
            self.model,
            m[:, 0],
            c[:, :-1],
            noise=self.train_cfg.input_noise,
            generator=self.generator,
            detach_every=self.train_cfg.long_rollout.detach_every,
        )
        lc = self.train_cfg.long_rollout
        return tail_statistics_loss(gen, m[:, 1:], lc.tail, lc.tolerance)

    # --- state -------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "sampler": self.sampler.state_dict(),
            "generator": self.generator.get_state(),
            "torch_rng": torch.get_rng_state(),
            "epoch": self.epoch,
            "history": json.dumps(self.history),
            "best": list(self.best),
            **({"average": self.average.state_dict()} if self.average else {}),
            "kind": self.kind,
            "seed": self.seed,
            "config_hash": self.cfg.hash,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("config_hash") != self.cfg.hash or state.get("kind") != self.kind:
            raise RuntimeError(
                "cannot resume: the checkpoint was made with another config or "
                "model kind (use a new run name or drop --resume)"
            )
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.sampler.load_state_dict({k: int(v) for k, v in state["sampler"].items()})
        self.generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        self.epoch = int(state["epoch"])
        self.history = json.loads(state["history"])
        # older checkpoints hold 2 entries (no selection) or 3 (no rank score: the loss)
        old = list(state["best"])
        val, epoch, unstable = [*old, 0.0][:3]
        score = old[3] if len(old) > 3 else val
        self.best = (float(val), int(epoch), float(unstable), float(score))
        if self.average is not None:
            self.average.load_state_dict(state["average"])

    @property
    def last_path(self) -> Path:
        return self.out_dir / "checkpoints" / "last.pt"

    @property
    def generator_path(self) -> Path:
        return self.out_dir / "generator.pt"

    def save_last(self) -> None:
        self.last_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.last_path.with_suffix(".tmp")
        torch.save(self.state_dict(), tmp)
        tmp.replace(self.last_path)

    def resume(self) -> int | None:
        if not self.last_path.is_file():
            return None
        self.load_state_dict(torch.load(self.last_path, weights_only=True))
        return self.epoch

    def export_generator(self, path: Path, epoch: int) -> None:
        meta = {
            **self.meta,
            "kind": self.kind,
            "seed": self.seed,
            "epoch": epoch,
            "joint_names": list(self.joint_names),
            "config_hash": self.cfg.hash,
            "fps": self.cfg.fps,  # the rate it steps at: the simulator's control rate must match
        }
        Generator(self.evaluated, self.normalizer, self.standing, meta).save(path)

    @property
    def evaluated(self) -> MotionModel:
        """The weights validation scores and the exported generator carries."""
        return self.average.model if self.average is not None else self.model

    # --- loop --------------------------------------------------------------------------------

    def train_epoch(self, bar: Progress | None = None, task: Any = None) -> dict[str, float | str]:
        tc = self.train_cfg
        p = student_probability(self.epoch, tc.schedule)
        self.model.train()
        losses, auxes = [], []
        # The sampler's draws are a function of (seed, epoch) only: resuming needs no RNG state.
        draws = self.sampler.indices(self.epoch, tc.iterations_per_epoch * tc.batch_size)
        lc = tc.long_rollout
        long_draws = (
            self.long_sampler.indices(self.epoch, tc.iterations_per_epoch * lc.batch)
            if self.long_sampler is not None and p > 0 and self.epoch + 1 >= lc.start_epoch
            else None
        )
        longs: list[float] = []
        for it in range(tc.iterations_per_epoch):
            m, c = self._batch(draws[it * tc.batch_size : (it + 1) * tc.batch_size])
            mse, aux = rollout_loss(
                self.model,
                m,
                c,
                p,
                noise=tc.input_noise,
                generator=self.generator,
                detach_feedback=tc.schedule.detach_feedback,
            )
            loss = mse + aux
            if long_draws is not None and it % lc.every == 0:
                stat = self._long_loss(long_draws[it * lc.batch : (it + 1) * lc.batch])
                loss = loss + lc.weight * p * stat
                longs.append(stat.item())
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(self.model.parameters(), tc.grad_clip)
            self.optimizer.step()
            self.scheduler.step()
            if self.average is not None:
                self.average.update(self.model)
            losses.append(mse.item())
            auxes.append(aux.item())
            if bar is not None:
                bar.update(task, advance=1, description=f"loss {losses[-1]:.4f}")
        self.model.eval()
        long_row = {"train_long": float(np.mean(longs))} if longs else {}
        return {
            **long_row,
            "train_mse": float(np.mean(losses)),
            "train_aux": float(np.mean(auxes)),
            "student_prob": p,
            "phase": phase_name(self.epoch, tc.schedule),
            "lr": float(self.scheduler.get_last_lr()[0]),
        }

    def validate(self) -> dict[str, float]:
        self.model.eval()
        model = self.evaluated
        return {
            "val_teacher": generated_rollout_mse(model, self.val_m, self.val_c, True),
            "val_rollout": generated_rollout_mse(model, self.val_m, self.val_c, False),
        }

    def _better(self, unstable: float, score: float) -> bool:
        return bool(np.isfinite(score)) and (unstable, score) < (self.best[2], self.best[3])

    def _candidate(self, row: dict[str, Any]) -> tuple[float, float] | None:
        """(unstable validation rollouts, rank score) of this epoch, with the checks' numbers added
        to ``row``; None when the epoch is not a candidate. Without selection every epoch is one,
        ranked by its validation loss."""
        sc = self.train_cfg.selection
        if self.stability is None and sc.rank == "loss":
            return 0.0, row["val_rollout"]
        if row["epoch"] < min(sc.start_epoch, self.train_cfg.epochs):  # a short run: its last
            return None
        gen = Generator(self.evaluated, self.normalizer, self.standing, {})
        unstable = 0.0
        if self.stability is not None:
            row.update(self.stability(gen, seed=self.seed))
            unstable = row["val_diverged"] + row["val_frozen"]
        score = row["val_rollout"]
        if sc.rank == "fd":
            row.update(validation_realism(gen, self.val_clips, self.cfg, self.seed))
            score = row["val_fd_ratio"]
        if sc.keep_candidates:
            self.export_generator(
                self.out_dir / "epochs" / f"epoch_{row['epoch']:03d}.pt", row["epoch"]
            )
        return unstable, score

    def fit(self, resume: bool = False, stop_after: int | None = None) -> TrainResult:
        """Train to ``cfg.train.epochs`` (or stop after epoch ``stop_after``, for tests)."""
        from torch.utils.tensorboard import SummaryWriter

        start = time.perf_counter()
        resumed = self.resume() if resume else None
        tc = self.train_cfg
        step0 = self.epoch * tc.iterations_per_epoch
        writer = SummaryWriter(str(self.out_dir / "tensorboard"), purge_step=step0 or None)
        last = tc.epochs if stop_after is None else min(tc.epochs, stop_after)
        columns = (
            TextColumn(f"[bold]{self.kind} s{self.seed}"),
            TextColumn("ep {task.fields[ep]}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("{task.description}"),
        )
        with Progress(*columns, console=console, disable=not self.progress, transient=True) as bar:
            while self.epoch < last:
                task = bar.add_task("", total=tc.iterations_per_epoch, ep=self.epoch + 1)
                row: dict[str, Any] = {
                    "epoch": self.epoch + 1,
                    **self.train_epoch(bar, task),
                    **self.validate(),
                }
                candidate = self._candidate(row)
                bar.remove_task(task)
                self.history.append(row)
                step = (self.epoch + 1) * tc.iterations_per_epoch
                for key, value in row.items():
                    if isinstance(value, float):
                        writer.add_scalar(f"{self.kind}/{key}", value, step)
                if candidate is not None and self._better(*candidate):
                    self.best = (row["val_rollout"], row["epoch"], *candidate)
                    self.export_generator(self.generator_path, row["epoch"])
                self.epoch += 1
                self.save_last()
                if self.progress:
                    console.print(
                        f"{self.kind} seed {self.seed} epoch {row['epoch']}/{tc.epochs} "
                        f"({row['phase']}, p_student={row['student_prob']:.2f}) "
                        f"lr {row['lr']:.2e} train {row['train_mse']:.4f} "
                        f"val teacher {row['val_teacher']:.4f} rollout {row['val_rollout']:.4f}"
                        + (f" long {row['train_long']:.4f}" if "train_long" in row else "")
                        + (
                            f" unstable {row['val_diverged'] + row['val_frozen']:.0f}"
                            if "val_frozen" in row
                            else ""
                        )
                        + (f" val FD {row['val_fd_ratio']:.2f}x" if "val_fd_ratio" in row else "")
                    )
        writer.close()
        self.export_generator(self.out_dir / "generator_last.pt", self.epoch)
        if not self.generator_path.is_file():  # validation never finite: keep the last weights
            self.export_generator(self.generator_path, self.epoch)
        return TrainResult(
            self.out_dir,
            self.generator_path,
            self.history,
            self.best[1],
            self.sampler_report,
            time.perf_counter() - start,
            resumed,
            {
                "standing": "data frame" if self.standing_from_data else "robot default pose",
                "start_clips": self.start_clips,
            },
        )
