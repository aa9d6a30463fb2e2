"""The CMG configuration (``assets/cmg.toml``) as typed, validated sections.

Every number that shapes a model, its training or its evaluation lives in the TOML, so a run is
fully described by the file plus its ``--set`` overrides (both recorded in ``run.json``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from runlab.config import ConfigError, load_toml
from runlab.config_canonical import canonical_hash
from runlab.config_schema import Schema, file_label, merge, template_of
from runlab.control import command_box, frame_rate
from runlab.datasets.store_config import SPLIT_UNITS
from runlab.overrides import Overrides, apply_overrides

DEFAULT_CONFIG = "cmg.toml"
T = TypeVar("T")


@dataclass(frozen=True)
class DataConfig:
    command_lowpass_s: float = 0.3  # zero-phase Gaussian sigma on stored commands (0: as stored)
    command_lead_s: float = 0.0  # label at t = smoothed label at t + lead: intent, not measurement
    # The split (runlab.datasets.splits, docs/conventions.md "Splits"): the unit "subject",
    # "clip" or "auto" (by subject where the clips name enough subjects), the held-out fractions,
    # and a seed (0: the store's own split; others draw another one).
    split_unit: str = "auto"
    val_fraction: float = 0.1
    test_fraction: float = 0.1
    split_seed: int = 0
    accepted_only: bool = True


@dataclass(frozen=True)
class NormalizationConfig:
    std_floor: float = 0.1  # docs/metrics.md: z-score std floored at 0.1
    # Commands are min-max scaled to [-1, 1] over the union of the training range and this box,
    # so every command the evaluation grid asks for is inside the training scale. By default the
    # policy's command box (assets/sim/g1.toml [commands]): the box the CMG is trained on.
    command_box_min: tuple[float, float, float] = field(default_factory=lambda: command_box()[0])
    command_box_max: tuple[float, float, float] = field(default_factory=lambda: command_box()[1])


@dataclass(frozen=True)
class CMGModelConfig:
    hidden: int = 256
    experts: int = 4
    gate_hidden: int = 64
    layers: int = 3
    residual: bool = False  # True: predict m_{t+1} - m_t in z units
    condition_every_layer: bool = True  # MVAE-style: the command enters every expert layer
    joint_range: bool = False  # bound generated joint positions to the robot's range


@dataclass(frozen=True)
class BaselineConfig:
    hidden: int = 256
    latent: int = 16
    beta: float = 0.2  # KL weight
    residual: bool = False
    joint_range: bool = False  # as CMGModelConfig.joint_range
    max_epochs: int = 0  # 0: train.epochs; else the baseline stops here (see train_config_for)


@dataclass(frozen=True)
class ScheduleConfig:
    teacher_epochs: int = 2  # student probability 0
    ramp_epochs: int = 6  # then linear to final_student_prob
    final_student_prob: float = 1.0
    detach_feedback: bool = False  # False: back-propagate through fed-back predictions


SAMPLER_FEATURES = ("speed", "vx", "gait_speed")
SELECTION_COMMAND_SETS = ("random", "grid")
SELECTION_RANKS = ("loss", "fd")


@dataclass(frozen=True)
class SamplerConfig:
    """Weights of runlab.datasets.sampler over the store's fixed histogram bins of ``feature``."""

    feature: str = "speed"  # speed | vx | gait_speed: which window mean the weights flatten
    alpha: float = 1.0  # weight = count ** -alpha (0: uniform)
    max_weight_ratio: float = 50.0


@dataclass(frozen=True)
class LongRolloutConfig:
    """An extra loss on long free rollouts (runlab.models.long_rollout); off when every = 0."""

    every: int = 0  # one long batch every this many iterations (0: off)
    steps: int = 150  # free-rollout length (frames)
    batch: int = 16
    tail: int = 75  # the statistics compare the last this many frames
    weight: float = 1.0  # times the epoch's student probability
    detach_every: int = 0  # truncated back-propagation through segments this long (0: whole)
    tolerance: float = 0.0  # dead zone on each statistic's difference, z units (0: none)
    start_epoch: int = 1  # the first epoch (counted from 1, as the logs do) that uses it


@dataclass(frozen=True)
class SelectionConfig:
    """Checkpoint selection (runlab.models.selection): by long rollouts from standing when
    seconds > 0, by validation FD_frame when rank = "fd"; by the validation loss alone without
    either."""

    seconds: float = 0.0  # rollout length (0: select by validation loss alone)
    command_set: str = "random"  # "random": `commands` draws from the box; "grid": the eval grid
    commands: int = 64  # random validation commands
    seed: int = 0
    start_epoch: int = 0  # earlier epochs are not candidates (a shorter run: its last epoch is)
    rank: str = (
        "loss"  # among equally stable epochs: "loss" (24-step) or "fd" (validation FD_frame)
    )
    keep_candidates: bool = False  # also export every candidate epoch (epochs/epoch_NNN.pt)


START_CLIPS = ("auto", "all", "off")


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 12
    iterations_per_epoch: int = 60
    batch_size: int = 256
    rollout: int = 8  # prediction steps per window (window = rollout + 1 frames)
    lr: float = 1e-3
    lr_min_ratio: float = 0.05
    warmup_epochs: int = 1
    weight_decay: float = 1e-5
    grad_clip: float = 1.0
    input_noise: float = 0.02  # Gaussian std on the motion input, z units
    ema_decay: float = 0.0  # validate and export a moving average of the weights (0: off)
    standing_anchor_s: float = 0.0  # a training clip of the standing frame held still (0: off)
    # the standing frame must stand this long under zero residual, else the next stillest, else
    # the robot's default pose (0: the stillest frame, unchecked)
    standing_hold_s: float = 0.0
    # Clips that start at the standing frame plus a random joint offset (std in rad) and settle
    # back to it under the zero command (runlab/models/train_cmg.py): standing an attractor.
    standing_settle_clips: int = 0
    standing_settle_offset_rad: float = 0.05
    standing_settle_tau_s: float = 0.3
    # Synthetic starts from the standing frame into every clip that does not open still
    # (runlab/models/start_clips.py): "auto" when the standing frame is the robot's default pose
    # (no data frame held: the data then has no way out of it), "all", or "off"; a hold (s)
    # under the joined frame's command, a minimum-jerk fade (s), then the clip followed (s).
    start_clips: str = "off"
    start_hold_s: float = 0.0
    start_blend_s: float = 1.0
    start_follow_s: float = 2.0
    val_windows: int = 512
    threads: int = 1  # torch intra-op threads (0: the free cores; runlab/threads.py)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    long_rollout: LongRolloutConfig = field(default_factory=LongRolloutConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)


@dataclass(frozen=True)
class EvalConfig:
    fd_n: int = 20000
    drop_s: float = 0.5
    window_s: float = 1.0
    window_stride_s: float = 0.5
    horizons: tuple[int, ...] = (1, 10, 100)
    lrec_stride: int = 10
    lrec_min_segments: int = 5
    # "fixed": the grid_* values below; "data": each axis over the central grid_coverage of the
    # training commands (runlab/models/data_grid.py), so backward, lateral and turning commands
    # are judged where the data has them
    grid: str = "fixed"
    grid_coverage: float = 0.98
    grid_vx: tuple[float, ...] = tuple(0.25 * i for i in range(11))
    grid_vy: tuple[float, ...] = (-0.3, 0.0, 0.3)
    grid_wz: tuple[float, ...] = (-0.5, 0.0, 0.5)
    # With grid = "data": the cells of the axes above that the training data covers (set by
    # runlab/models/data_grid.py); empty: every cell of the axes
    grid_cells: tuple[tuple[float, float, float], ...] = ()
    stability_s: float = 60.0
    stability_test_starts: int = 2  # test frames per grid command (plus the standing start)
    off_grid_commands: int = 64  # also from standing: random commands between the grid's (0: off)
    off_grid_seed: int = 1  # not train.selection.seed's draws
    divergence_z: float = 8.0
    joint_limit_margin: float = 0.05  # rad beyond the MJCF range that counts as a breach
    freeze_ratio: float = 0.2
    freeze_window_s: float = 2.0
    freeze_min_data_std: float = 0.02  # rad: cells whose data barely moves are not judged
    drift_early_s: tuple[float, float] = (5.0, 15.0)
    drift_late_s: tuple[float, float] = (50.0, 60.0)
    contact_band: float = 0.06  # m above the lowest sole level that still counts as stance
    ramp_peak: float = 2.5
    ramp_s: float = 20.0
    baseline_samples: int = 1

    def __post_init__(self) -> None:
        if self.grid not in ("fixed", "data") or not 0 < self.grid_coverage <= 1:
            raise ConfigError(
                f"[eval] grid must be 'fixed' or 'data' (got {self.grid!r}) and grid_coverage "
                f"in (0, 1] (got {self.grid_coverage})"
            )
        # The drift windows are cut from the stability rollouts: outside them they are empty.
        for name in ("drift_early_s", "drift_late_s"):
            start, end = getattr(self, name)
            if not 0 <= start < end <= self.stability_s:
                raise ConfigError(
                    f"[eval] {name} = [{start}, {end}] must lie inside the {self.stability_s} s "
                    "stability rollout (eval.stability_s), start before end"
                )


@dataclass(frozen=True)
class CMGConfig:
    raw: dict[str, Any]
    data: DataConfig
    normalization: NormalizationConfig
    model: CMGModelConfig
    baseline: BaselineConfig
    train: TrainConfig
    eval: EvalConfig
    seeds: tuple[int, ...]
    models: tuple[str, ...]  # which generators the stage trains: "cmg", "baseline"
    fps: float

    @property
    def hash(self) -> str:
        """The typed sections' values, defaults filled in (not ``raw``): a key written down at
        its default value names the same run."""
        return canonical_hash(self)


def _section(cls: type[T], values: dict[str, Any], where: str) -> T:
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown}; known: {sorted(known)}")
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        default = getattr(cls(), name)
        if hasattr(default, "__dataclass_fields__"):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}.{name} must be a table")
            kwargs[name] = _section(type(default), value, f"{where}.{name}")
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(f"{where}.{name} must be true or false, got {value!r}")
            kwargs[name] = value
        elif isinstance(default, int | float):
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ConfigError(f"{where}.{name} must be a number, got {value!r}")
            kwargs[name] = type(default)(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


def cmg_schema(path: str | Path = DEFAULT_CONFIG) -> Schema:
    """Every key a CMG config may hold: the typed sections' fields (their types win) over the
    file's own keys."""
    typed = {
        "data": template_of(DataConfig),
        "normalization": template_of(NormalizationConfig),
        "model": template_of(CMGModelConfig),
        "baseline": template_of(BaselineConfig),
        "train": template_of(TrainConfig),
        "eval": template_of(EvalConfig),
        "seeds": [0],
        "models": ["cmg"],
        "fps": frame_rate(),
    }
    return Schema(merge(load_toml(path), typed), file_label(path), example="train.epochs=4")


def config_from_raw(raw: dict[str, Any], where: str = "<config>") -> CMGConfig:
    top = {"data", "normalization", "model", "baseline", "train", "eval", "seeds", "models", "fps"}
    unknown = sorted(set(raw) - top)
    if unknown:
        raise ConfigError(f"{where}: unknown top-level keys {unknown}; known: {sorted(top)}")
    models = tuple(raw.get("models", ("cmg", "baseline")))
    bad = sorted(set(models) - {"cmg", "baseline"})
    if bad:
        raise ConfigError(f"{where}: unknown models {bad}; known: ['baseline', 'cmg']")
    seeds = tuple(int(s) for s in raw.get("seeds", (0, 1, 2)))
    if not seeds:
        raise ConfigError(f"{where}: seeds must list at least one seed")
    cfg = CMGConfig(
        raw=raw,
        data=_section(DataConfig, raw.get("data", {}), f"{where} [data]"),
        normalization=_section(
            NormalizationConfig, raw.get("normalization", {}), f"{where} [normalization]"
        ),
        model=_section(CMGModelConfig, raw.get("model", {}), f"{where} [model]"),
        baseline=_section(BaselineConfig, raw.get("baseline", {}), f"{where} [baseline]"),
        train=_section(TrainConfig, raw.get("train", {}), f"{where} [train]"),
        eval=_section(EvalConfig, raw.get("eval", {}), f"{where} [eval]"),
        seeds=seeds,
        models=models,
        fps=float(raw.get("fps", frame_rate())),  # the store's rate unless a file says
    )
    d = cfg.data
    if not (d.val_fraction > 0 and d.test_fraction > 0 and d.val_fraction + d.test_fraction < 1):
        raise ConfigError(
            f"{where} [data] needs val_fraction > 0, test_fraction > 0 and their sum below 1 "
            f"(val_fraction={d.val_fraction}, test_fraction={d.test_fraction})"
        )
    if d.split_unit not in SPLIT_UNITS:
        raise ConfigError(
            f"{where} [data] split_unit must be one of {SPLIT_UNITS}, not {d.split_unit!r}"
        )
    if cfg.train.threads < 0:
        raise ConfigError(f"{where} [train] threads must be >= 0 (0: the free cores)")
    if cfg.baseline.max_epochs < 0:
        raise ConfigError(f"{where} [baseline] max_epochs must be >= 0 (0: train.epochs)")
    if cfg.train.sampler.feature not in SAMPLER_FEATURES:
        raise ConfigError(
            f"{where} [train.sampler] feature must be one of {SAMPLER_FEATURES}, "
            f"not {cfg.train.sampler.feature!r}"
        )
    if cfg.train.standing_hold_s < 0:
        raise ConfigError(f"{where} [train] standing_hold_s must be >= 0 (0: unchecked)")
    if cfg.train.standing_anchor_s < 0:
        raise ConfigError(f"{where} [train] standing_anchor_s must be >= 0")
    if cfg.train.standing_settle_clips < 0 or cfg.train.standing_settle_tau_s <= 0:
        raise ConfigError(
            f"{where} [train] standing_settle_clips must be >= 0 and standing_settle_tau_s > 0"
        )
    t = cfg.train
    if t.start_clips not in START_CLIPS:
        raise ConfigError(
            f"{where} [train] start_clips must be one of {START_CLIPS}, not {t.start_clips!r}"
        )
    if t.start_hold_s < 0 or t.start_blend_s <= 0 or t.start_follow_s < 0:
        raise ConfigError(
            f"{where} [train] start_hold_s and start_follow_s must be >= 0 and start_blend_s > 0, "
            f"got {t.start_hold_s}, {t.start_blend_s}, {t.start_follow_s}"
        )
    if not 0.0 <= cfg.train.ema_decay < 1.0:
        raise ConfigError(f"{where} [train] ema_decay must be in [0, 1), got {cfg.train.ema_decay}")
    sel = cfg.train.selection
    if sel.seconds < 0 or sel.commands < 1 or sel.start_epoch < 0:
        raise ConfigError(
            f"{where} [train.selection] needs seconds >= 0, commands >= 1 and start_epoch >= 0 "
            f"(seconds={sel.seconds}, commands={sel.commands}, start_epoch={sel.start_epoch})"
        )
    if sel.command_set not in SELECTION_COMMAND_SETS or sel.rank not in SELECTION_RANKS:
        raise ConfigError(
            f"{where} [train.selection] command_set must be one of {SELECTION_COMMAND_SETS} and "
            f"rank one of {SELECTION_RANKS} (command_set={sel.command_set!r}, rank={sel.rank!r})"
        )
    if 0 < sel.seconds <= 5.0 + cfg.eval.freeze_window_s:
        raise ConfigError(
            f"{where} [train.selection] seconds = {sel.seconds} leaves no window to judge a "
            f"freeze in (the first 5 s settle, then {cfg.eval.freeze_window_s} s windows)"
        )
    lr = cfg.train.long_rollout
    if (
        lr.every < 0
        or lr.detach_every < 0
        or lr.tolerance < 0
        or lr.start_epoch < 1
        or (lr.every and not 1 <= lr.tail <= lr.steps)
    ):
        raise ConfigError(
            f"{where} [train.long_rollout] needs every >= 0, detach_every >= 0, tolerance >= 0, "
            f"start_epoch >= 1 and 1 <= tail <= steps (every={lr.every}, "
            f"detach_every={lr.detach_every}, tolerance={lr.tolerance}, "
            f"start_epoch={lr.start_epoch}, tail={lr.tail}, steps={lr.steps})"
        )
    return cfg


def load_cmg_config(path: str | Path = DEFAULT_CONFIG, overrides: Overrides = None) -> CMGConfig:
    raw = apply_overrides(load_toml(path), overrides, cmg_schema(path))
    return config_from_raw(raw, str(path))


def section_dict(section: Any) -> dict[str, Any]:
    return asdict(section)
