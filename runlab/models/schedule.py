"""Training schedules as pure functions of the epoch, so a resumed run recomputes them exactly.

Scheduled sampling (Bengio et al.; MVAE's supervised → scheduled → autoregressive): the chance that
a rollout step is fed the model's own previous prediction instead of the ground truth.

Learning rate: linear warm-up then cosine decay, a function of progress only. A loss-driven
schedule (reduce-on-plateau) would read the rise in loss that scheduled sampling causes as a
plateau and collapse the learning rate exactly when the model has most to learn.
"""

from __future__ import annotations

import math

from runlab.models.config import ScheduleConfig, TrainConfig


def student_probability(epoch: int, cfg: ScheduleConfig) -> float:
    """Epoch is 0-based: teacher for ``teacher_epochs``, then a linear ramp."""
    if epoch < cfg.teacher_epochs:
        return 0.0
    if cfg.ramp_epochs <= 0:
        return cfg.final_student_prob
    frac = min(1.0, (epoch - cfg.teacher_epochs + 1) / cfg.ramp_epochs)
    return frac * cfg.final_student_prob


def phase_name(epoch: int, cfg: ScheduleConfig) -> str:
    p = student_probability(epoch, cfg)
    if p == 0.0:
        return "teacher"
    return "student" if p >= cfg.final_student_prob else "scheduled"


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Multiplier of ``cfg.lr`` at optimiser step ``step`` (0-based)."""
    total = max(1, cfg.epochs * cfg.iterations_per_epoch)
    warm = cfg.warmup_epochs * cfg.iterations_per_epoch
    if step < warm:
        return (step + 1) / warm
    progress = min(1.0, (step - warm) / max(1, total - warm))
    return cfg.lr_min_ratio + (1 - cfg.lr_min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))
