"""The RuN variants as switches: what the prior, the action and the critic are, and which reward
terms count. Defined in ``assets/policy.toml`` under ``[variants.<name>]``."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from runlab.config import ConfigError
from runlab.sim.prior_command import PriorSpeedFeedback


@dataclass(frozen=True)
class Variant:
    name: str
    use_cmg: bool = True  # the policy is driven by the CMG (reference + imitation reward)
    residual: bool = True  # q_target = q_ref + a (else q_default + a: direct tracking)
    asymmetric: bool = True  # critic sees base velocity and the CMG feature
    # The actor sees the CMG feature [q_ref, q̇_ref] too. The paper's actor does not (it infers the
    # prior from its own joints); this switch measures what seeing it is worth.
    actor_reference: bool = False
    # The contact-switched balance feedback of runlab/sim/balance.py is added to the prior's
    # targets (q_target = q_ref + feedback + a); not in the paper.
    balance: bool = False
    # The prior conditioned on command + K (measured speed − command), runlab/sim/prior_command.py
    # (not in the paper; 0 is the paper's open-loop prior).
    prior_speed_feedback: float = 0.0
    prior_speed_filter_s: float = 0.1
    reward_weights: dict[str, float] = field(default_factory=dict)  # overrides by term name
    description: str = ""

    def __post_init__(self) -> None:
        if self.residual and not self.use_cmg:
            raise ConfigError(f"variant {self.name}: a residual needs the CMG (use_cmg = true)")
        if self.balance and not self.residual:
            raise ConfigError(f"variant {self.name}: balance feedback needs residual = true")
        if self.actor_reference and not self.use_cmg:
            raise ConfigError(
                f"variant {self.name}: actor_reference needs the CMG (use_cmg = true)"
            )
        if self.prior_speed_feedback and not self.use_cmg:
            raise ConfigError(
                f"variant {self.name}: prior_speed_feedback needs the CMG (use_cmg = true)"
            )
        try:
            _ = self.prior_feedback
        except ConfigError as exc:
            raise ConfigError(f"variant {self.name}: {exc}") from exc

    @property
    def prior_feedback(self) -> PriorSpeedFeedback:
        return PriorSpeedFeedback(
            float(self.prior_speed_feedback), float(self.prior_speed_filter_s)
        )


def variant_from_config(name: str, variants: dict[str, Any]) -> Variant:
    if name not in variants:
        raise ConfigError(f"unknown policy variant {name!r}; known: {sorted(variants)}")
    row = dict(variants[name])
    known = {
        "use_cmg",
        "residual",
        "asymmetric",
        "actor_reference",
        "balance",
        "prior_speed_feedback",
        "prior_speed_filter_s",
        "reward_weights",
        "description",
    }
    extra = set(row) - known
    if extra:
        raise ConfigError(f"variant {name}: unknown keys {sorted(extra)}")
    return Variant(name=name, **row)
