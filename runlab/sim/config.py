"""The simulator's configuration: ``assets/sim/*.toml`` merged into one dict, with overrides.

Kept as plain data (what the TOML says) plus a few typed accessors, so a run's full configuration
can be stored next to its checkpoints and hashed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from runlab.config import config_hash, load_toml
from runlab.config_schema import Schema, file_label, merge
from runlab.overrides import Overrides, apply_overrides

SIM_FILES = {
    "sim": "sim/g1.toml",
    "rewards": "sim/rewards.toml",
    "randomization": "sim/randomization.toml",
    "balance": "sim/balance.toml",
}


@dataclass(frozen=True)
class SimConfig:
    raw: dict[str, Any]

    @property
    def sim(self) -> dict[str, Any]:
        return self.raw["sim"]

    @property
    def rewards(self) -> dict[str, Any]:
        return self.raw["rewards"]

    @property
    def randomization(self) -> dict[str, Any]:
        return self.raw["randomization"]

    @property
    def balance(self) -> dict[str, Any]:
        return self.raw["balance"]

    @property
    def physics_dt(self) -> float:
        return float(self.sim["physics"]["timestep"])

    @property
    def decimation(self) -> int:
        return int(self.sim["physics"]["decimation"])

    @property
    def control_dt(self) -> float:
        return self.physics_dt * self.decimation

    @property
    def episode_steps(self) -> int:
        return round(float(self.sim["episode"]["length_s"]) / self.control_dt)

    def hash(self) -> str:
        return config_hash(self.raw)

    def with_overrides(self, overrides: Overrides) -> SimConfig:
        return SimConfig(apply_overrides(self.raw, overrides, sim_schema(self.raw)))


def sim_schema(raw: dict[str, Any] | None = None) -> Schema:
    """The files' keys (each top-level key names its file), plus ``raw``'s (a stored run's
    configuration); an actuator group may set its own ``natural_frequency_hz``."""
    files = {key: load_toml(name) for key, name in SIM_FILES.items()}
    optional = {"sim": {"actuation": {"groups": [{"natural_frequency_hz": 0.0}]}}}
    return Schema(
        merge(raw or {}, files, optional),
        file_label(SIM_FILES["sim"]),
        {key: file_label(name) for key, name in SIM_FILES.items()},
        example="sim.episode.length_s=10",
    )


def load_sim_config(overrides: Overrides = None) -> SimConfig:
    """The default simulator configuration; overrides as ``sim.episode.length_s=10``."""
    raw = {key: load_toml(name) for key, name in SIM_FILES.items()}
    return SimConfig(apply_overrides(raw, overrides, sim_schema()))
