"""What a physics backend hands the environment after each control step (backend-neutral)."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class PhysicsState:
    """Batched, float32 torch tensors on the environment's device; MuJoCo layouts."""

    qpos: torch.Tensor  # (N, 36) root xyz, root quat w x y z, 29 joints
    qvel: torch.Tensor  # (N, 35) root linear velocity (world), root angular velocity (base), joints
    joint_torque: torch.Tensor  # (N, 29) actuator force after the effort limit
    foot_contact: torch.Tensor  # (N, 2) bool
    foot_force: torch.Tensor  # (N, 2, 3) net contact force on each foot
    foot_vel: torch.Tensor  # (N, 2, 3) sole-site linear velocity (world)


# The model fields PhysicsParams writes, per environment, in both backends (nothing derived is
# recomputed: no mj_setConst, so the C and Warp backends simulate the same randomised model).
RANDOMISED_FIELDS = (
    "body_mass",
    "body_inertia",
    "actuator_gainprm",
    "actuator_biasprm",
    "actuator_forcerange",
    "dof_frictionloss",
    "geom_friction",
)


@dataclass(frozen=True)
class PhysicsParams:
    """Per-environment physical parameters the randomiser draws (numpy/torch agnostic lists)."""

    friction: torch.Tensor  # (N,) sliding friction of the feet–floor contact
    mass_scale: torch.Tensor  # (N,) every body mass and inertia times this
    kp_scale: torch.Tensor  # (N,)
    kd_scale: torch.Tensor  # (N,)
    motor_friction_scale: torch.Tensor  # (N,)
    delay_substeps: torch.Tensor  # (N,) int: physics steps the new target waits
