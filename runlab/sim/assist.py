"""A training aid: a virtual wrench on the pelvis, faded out while the policy learns.

An open-loop stepping prior topples a PD-tracked G1 within 1–2 s, so early in training the
residual sees almost nothing but falls: it never gets to learn what tracking the gait at speed
is worth. The assist holds the trunk upright (a spring-damper on roll and pitch) and pulls the
base toward the commanded planar velocity (a capped force), so the prior's steps carry the robot;
its scale goes from 1 to 0 over a window of training, handing balance to the policy step by step
(the curriculum of virtual assistance of Yu, Turk and Liu, "Learning Symmetric and Low-Energy
Locomotion", 2018). Every evaluation, check and the ONNX player run without it.

Not in the RuN paper. All quantities are world-frame, batched over environments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from runlab.config import ConfigError
from runlab.sim import frames


@dataclass(frozen=True)
class AssistConfig:
    enabled: bool = False
    tilt_stiffness: float = 400.0  # N·m/rad: about twice m·g·h of the G1 (33 kg, CoM 0.67 m up)
    tilt_damping: float = 5.0  # N·m·s/rad; held over a 20 ms control step, above ≈ 10 it rings
    speed_gain: float = 2.0  # 1/s: force = gain · mass · (commanded − base velocity), planar
    max_force: float = 100.0  # N, cap on the planar force (≈ 0.3 of body weight)
    fade_start: float = 0.2  # share of the training iterations at full scale
    fade_end: float = 0.6  # share of the iterations after which the assist is off
    # Adaptive instead of the fixed fade: after each training iteration, once the command
    # curriculum has reached the full box, the scale drops by ``step`` when the batch went at
    # least ``weaken_s`` env-seconds per fall and rises by ``step`` below ``strengthen_s``.
    adaptive: bool = False
    step: float = 0.05
    weaken_s: float = 3.0
    strengthen_s: float = 1.5

    def __post_init__(self) -> None:
        for name in ("tilt_stiffness", "tilt_damping", "speed_gain", "max_force"):
            if getattr(self, name) < 0:
                raise ConfigError(f"sim.assist.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.step <= 1.0:
            raise ConfigError(f"sim.assist.step must lie in (0, 1], got {self.step}")
        if not 0.0 <= self.strengthen_s <= self.weaken_s:
            raise ConfigError(
                "sim.assist needs 0 <= strengthen_s <= weaken_s, got "
                f"{self.strengthen_s} and {self.weaken_s}"
            )
        if not 0.0 <= self.fade_start <= self.fade_end <= 1.0:
            raise ConfigError(
                "sim.assist needs 0 <= fade_start <= fade_end <= 1, got "
                f"{self.fade_start} and {self.fade_end}"
            )

    @classmethod
    def from_dict(cls, raw: dict[str, Any] | None) -> AssistConfig:
        raw = dict(raw or {})
        known = set(cls.__dataclass_fields__)
        extra = set(raw) - known
        if extra:
            raise ConfigError(f"sim.assist: unknown keys {sorted(extra)}; known: {sorted(known)}")
        return cls(**raw)

    def scale(self, iteration: int, total: int) -> float:
        """The assist's scale at ``iteration`` of ``total``: 1, then a linear fade, then 0."""
        if not self.enabled or total <= 0:
            return 0.0
        f = iteration / total
        if f <= self.fade_start:
            return 1.0
        if f >= self.fade_end:
            return 0.0
        return 1.0 - (f - self.fade_start) / (self.fade_end - self.fade_start)

    def adapted(self, scale: float, seconds: float, falls: int) -> float:
        """The adaptive scale after an iteration of ``seconds`` env-seconds with ``falls`` falls."""
        per_fall = seconds / falls if falls else float("inf")
        if per_fall >= self.weaken_s:
            scale -= self.step
        elif per_fall < self.strengthen_s:
            scale += self.step
        return float(min(1.0, max(0.0, round(scale, 6))))


def assist_wrench(
    cfg: AssistConfig,
    scale: float,
    quat: torch.Tensor,
    omega_b: torch.Tensor,
    v_world: torch.Tensor,
    command: torch.Tensor,
    mass: float,
) -> torch.Tensor:
    """(N, 6) world-frame [force, torque] on the pelvis, MuJoCo's ``xfrc_applied`` layout.

    ``quat`` (N, 4) the base orientation (w x y z), ``omega_b`` (N, 3) its body-frame rate,
    ``v_world`` (N, 3) its linear velocity, ``command`` (N, 3) heading-frame (vx, vy, ωz)."""
    n = quat.shape[0]
    up_b = -frames.projected_gravity(quat)  # world z in the base frame
    # Restoring torque about the axis that turns the base's z back to the world's: in the base
    # frame it is e_z × up_b; rotated to the world frame below.
    e_z = torch.zeros_like(up_b)
    e_z[:, 2] = 1.0
    spring_b = torch.cross(e_z, up_b, dim=-1)
    torque = cfg.tilt_stiffness * frames.rotate(quat, spring_b)
    torque = torque - cfg.tilt_damping * frames.rotate(quat, omega_b)
    torque[:, 2] = 0.0  # roll and pitch only: yaw is the policy's
    heading = frames.yaw(quat)
    c, s = torch.cos(heading), torch.sin(heading)
    vx, vy = command[:, 0], command[:, 1]
    target = torch.stack([c * vx - s * vy, s * vx + c * vy], -1)  # heading frame to world
    force_xy = cfg.speed_gain * mass * (target - v_world[:, :2])
    norm = force_xy.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    force_xy = force_xy * torch.clamp(cfg.max_force / norm, max=1.0)
    wrench = torch.zeros((n, 6), dtype=quat.dtype, device=quat.device)
    wrench[:, :2] = force_xy
    wrench[:, 3:] = torque
    return scale * wrench
