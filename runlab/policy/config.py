"""The policy configuration (``assets/policy.toml``) and the rsl_rl runner dict built from it."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from runlab.config import ConfigError, load_toml
from runlab.config_canonical import canonical_hash
from runlab.config_schema import Open, Schema, file_label, merge, template_of
from runlab.overrides import Overrides, apply_overrides, deep_merge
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

    def canonical(self) -> dict[str, Any]:
        """The values with each variant's switches filled in to their defaults: what
        ``hash`` covers, so writing a default down does not rename a run."""
        variants = {n: variant_from_config(n, self.raw["variants"]) for n in self.raw["variants"]}
        return {**self.raw, "variants": variants}

    def hash(self) -> str:
        return canonical_hash(self)

    def runner_cfg(self, run_name: str) -> dict[str, Any]:
        """The dict ``rsl_rl.runners.OnPolicyRunner`` takes (rsl-rl-lib 6.1 layout)."""
        r = self.raw
        cfg = copy.deepcopy(r["runner"])
        cfg.update(
            algorithm=copy.deepcopy(r["algorithm"]),
            actor=_model_cfg(r["actor"]),
            critic=_model_cfg(r["critic"]),
            save_interval=10
            ** 9,  # runlab writes its own full checkpoints (runlab.policy.checkpoint)
            run_name=run_name,
            check_for_nan=True,
        )
        return cfg


_RNN_KEYS = ("rnn_type", "rnn_hidden_dim", "rnn_num_layers")


def _model_cfg(section: dict[str, Any]) -> dict[str, Any]:
    """A model's rsl_rl dict: the recurrent keys go to ``RNNModel`` only, so switching one
    network to ``class_name = "MLPModel"`` needs no other edit."""
    cfg = copy.deepcopy(section)
    if cfg.get("class_name") != "RNNModel":
        for key in _RNN_KEYS:
            cfg.pop(key, None)
    return cfg


def _file_raw(name: str) -> dict[str, Any]:
    raw = load_toml("policy.toml")
    return raw if name == "policy.toml" else deep_merge(raw, load_toml(name))


def policy_schema(name: str = "policy.toml", raw: dict[str, Any] | None = None) -> Schema:
    """The keys of ``policy.toml`` (under ``name``, and ``raw``: a stored run's configuration);
    ``[variants]`` holds tables of the variant switches under names the user picks."""
    variant = {**template_of(Variant), "reward_weights": Open(0.0)}
    template = merge(raw or {}, _file_raw(name), {"variants": Open(variant)})
    return Schema(template, file_label(name), example="train.iterations=20")


def load_policy_config(name: str = "policy.toml", overrides: Overrides = None) -> PolicyConfig:
    """Load a policy config. Any file other than the default is laid over ``policy.toml``, so a
    paper-scale config only says what it changes."""
    raw = apply_overrides(_file_raw(name), overrides, policy_schema(name))
    unknown = set(raw) - _TOP
    if unknown:
        raise ConfigError(f"{name}: unknown top-level keys {sorted(unknown)}")
    for v in raw["run_variants"]:
        variant_from_config(v, raw["variants"])
    return PolicyConfig(raw)
