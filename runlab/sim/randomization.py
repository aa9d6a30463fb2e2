"""Domain randomisation of the RuN paper, drawn per environment at each reset.

MuJoCo has one sliding friction coefficient (Coulomb friction with μ_static = μ_kinetic),
so both the paper's static and dynamic ranges are drawn and the smaller, dynamic one is applied:
the robot is never given more grip than the paper's range allows. Latency is realised at the
physics rate: the new joint target reaches the PD controllers round(latency / physics dt) physics
steps into the control step (0–20 ms → 0–4 steps at 200 Hz).
"""

from __future__ import annotations

import torch

from runlab.sim.state import PhysicsParams


def _uniform(lo_hi, k: int, gen: torch.Generator) -> torch.Tensor:
    lo, hi = float(lo_hi[0]), float(lo_hi[1])
    return lo + (hi - lo) * torch.rand(k, generator=gen)


def nominal_params(k: int) -> PhysicsParams:
    ones = torch.ones(k)
    return PhysicsParams(
        friction=ones.clone(),
        mass_scale=ones.clone(),
        kp_scale=ones.clone(),
        kd_scale=ones.clone(),
        motor_friction_scale=ones.clone(),
        delay_substeps=torch.zeros(k, dtype=torch.long),
    )


def sample_params(
    cfg: dict,
    k: int,
    nominal_mass: float,
    physics_dt: float,
    gen: torch.Generator,
    nominal_friction: float = 1.0,
) -> PhysicsParams:
    """``k`` draws; with ``cfg['enabled']`` false, the nominal robot (friction of the model)."""
    if not cfg.get("enabled", True):
        p = nominal_params(k)
        return PhysicsParams(
            friction=torch.full((k,), nominal_friction),
            mass_scale=p.mass_scale,
            kp_scale=p.kp_scale,
            kd_scale=p.kd_scale,
            motor_friction_scale=p.motor_friction_scale,
            delay_substeps=p.delay_substeps,
        )
    static = _uniform(cfg["static_friction"], k, gen)
    dynamic = _uniform(cfg["dynamic_friction"], k, gen)
    latency_s = _uniform(cfg["latency_ms"], k, gen) / 1000.0
    return PhysicsParams(
        friction=torch.minimum(static, dynamic),
        mass_scale=_uniform(cfg["robot_mass_kg"], k, gen) / nominal_mass,
        kp_scale=_uniform(cfg["kp_scale"], k, gen),
        kd_scale=_uniform(cfg["kd_scale"], k, gen),
        motor_friction_scale=_uniform(cfg["motor_friction_scale"], k, gen),
        delay_substeps=torch.round(latency_s / physics_dt).long(),
    )
