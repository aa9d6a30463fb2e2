"""Actor and critic observations of the RuN paper (asymmetric actor–critic).

Actor: base angular velocity, gravity in the base frame, command, joint positions (relative to
the default pose), joint velocities, previous action. Critic: the same plus the base linear
velocity (base frame) and the motion prior's feature [q_ref, q̇_ref] — privileged information the
deployed policy never sees. Scales keep every group O(1) before rsl_rl's empirical normaliser.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

ACTOR_GROUPS = (
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("command", 3),
    ("joint_pos", 29),
    ("joint_vel", 29),
    ("last_action", 29),
)
CRITIC_EXTRA_GROUPS = (("base_lin_vel", 3), ("q_ref", 29), ("qd_ref", 29))
ANG_VEL_SCALE = 0.25
JOINT_VEL_SCALE = 0.05


def layout(groups: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Slices of each named group in the concatenated observation vector."""
    out, start = {}, 0
    for name, size in groups:
        out[name] = slice(start, start + size)
        start += size
    return out


@dataclass
class ObservationInputs:
    omega_b: torch.Tensor
    gravity_b: torch.Tensor
    command: torch.Tensor
    q: torch.Tensor
    qd: torch.Tensor
    last_action: torch.Tensor
    v_b: torch.Tensor
    # the motion prior's reference, which only the critic reads (the ONNX player has none)
    q_ref: torch.Tensor | None = None
    qd_ref: torch.Tensor | None = None


def actor_observation(
    x: ObservationInputs, q_default: torch.Tensor, reference: bool = False
) -> torch.Tensor:
    """The actor's view; with ``reference`` also the prior's [q_ref, q̇_ref] (a variant switch)."""
    parts = [
        x.omega_b * ANG_VEL_SCALE,
        x.gravity_b,
        x.command,
        x.q - q_default,
        x.qd * JOINT_VEL_SCALE,
        x.last_action,
    ]
    if reference:
        if x.q_ref is None or x.qd_ref is None:
            raise ValueError("an actor that sees the reference needs q_ref and qd_ref")
        parts += [x.q_ref - q_default, x.qd_ref * JOINT_VEL_SCALE]
    return torch.cat(parts, dim=-1)


def critic_observation(
    x: ObservationInputs, q_default: torch.Tensor, actor: torch.Tensor, asymmetric: bool
) -> torch.Tensor:
    """The critic's view; with ``asymmetric=False`` it sees exactly what the actor sees."""
    if not asymmetric:
        return actor
    if x.q_ref is None or x.qd_ref is None:
        raise ValueError("the critic observation needs the motion prior's q_ref and qd_ref")
    return torch.cat([actor, x.v_b, x.q_ref - q_default, x.qd_ref * JOINT_VEL_SCALE], dim=-1)
