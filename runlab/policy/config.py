"""The policy configuration (``assets/policy.toml``) and the rsl_rl runner dict built from it."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml
from runlab.models.config import apply_overrides
from runlab.sim.variants import Variant, variant_from_config

_TOP = {
    "run_variants", "variants", "seed", "cmg_seed", "env", "train", "runner", "algorithm", "actor",
    "critic", "eval",
}  # fmt: skip


@dataclass(frozen=True)
class PolicyConfig:
    raw: dict[str, Any]

    def variant(self, name: str) -> Variant:
        return variant_from_config(name, self.raw["variants"])

    @property
    def variant_names(self) -> list[str]:
        return list(self.raw["run_variants"])

    @property
    def env(self) -> dict[str, Any]:
        return self.raw["env"]

    @property
    def train(self) -> dict[str, Any]:
        return self.raw["train"]

    @property
    def eval(self) -> dict[str, Any]:
        return self.raw["eval"]

    def hash(self) -> str:
        return config_hash(self.raw)

    def runner_cfg(self, run_name: str) -> dict[str, Any]:
        """The dict ``rsl_rl.runners.OnPolicyRunner`` takes (rsl-rl-lib 6.1 layout)."""
        r = self.raw
        cfg = copy.deepcopy(r["runner"])
        cfg.update(
            algorithm=copy.deepcopy(r["algorithm"]),
            actor=copy.deepcopy(r["actor"]),
            critic=copy.deepcopy(r["critic"]),
            save_interval=10
            ** 9,  # runlab writes its own full checkpoints (runlab.policy.checkpoint)
            run_name=run_name,
            check_for_nan=True,
        )
        return cfg


def _merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_policy_config(
    name: str = "policy.toml", overrides: list[str] | None = None
) -> PolicyConfig:
    """Load a policy config. Any file other than the default is laid over ``policy.toml``, so a
    paper-scale config only says what it changes."""
    raw = load_toml("policy.toml")
    if name != "policy.toml":
        raw = _merge(raw, load_toml(name))
    raw = apply_overrides(raw, overrides)
    unknown = set(raw) - _TOP
    if unknown:
        raise ConfigError(f"{name}: unknown top-level keys {sorted(unknown)}")
    for v in raw["run_variants"]:
        variant_from_config(v, raw["variants"])
    return PolicyConfig(raw)
