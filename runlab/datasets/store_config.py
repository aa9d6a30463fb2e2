"""The store's settings (``assets/store.toml``): bins, file layout, integrity, retries, splits."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml
from runlab.datasets.histograms import BinSpec
from runlab.datasets.schema import HISTOGRAMS

STORE_CONFIG = "store.toml"
SPLIT_UNITS: tuple[str, ...] = ("auto", "subject", "clip")  # runlab.datasets.splits


@dataclass(frozen=True)
class WriteSettings:
    max_rows_per_file: int
    row_group_size: int
    compression: str
    fsync: bool


@dataclass(frozen=True)
class BatchSettings:
    clips: int  # commit every this many clips ...
    seconds: float  # ... or this many seconds, whichever comes first
    min_free_mb: float  # free space a write needs before it starts


@dataclass(frozen=True)
class RetryPolicy:
    lock_timeout_s: float
    commit_attempts: int
    backoff_base_s: float
    backoff_max_s: float


@dataclass(frozen=True)
class SplitSettings:
    salt: str
    train: float
    val: float
    test: float
    unit: str = "auto"  # "subject", "clip" or "auto" (runlab.datasets.splits)


@dataclass(frozen=True)
class SamplerSettings:
    feature: str
    alpha: float
    max_weight_ratio: float


@dataclass(frozen=True)
class StoreConfig:
    bins: dict[str, BinSpec]
    write: WriteSettings
    verify_on_read: bool
    retry: RetryPolicy
    log_retention: str
    deleted_file_retention: str
    split: SplitSettings
    sampler: SamplerSettings
    raw: dict[str, Any]
    batches: BatchSettings = BatchSettings(50, 300.0, 256.0)

    @property
    def bins_hash(self) -> str:
        return config_hash({k: v.as_dict() for k, v in sorted(self.bins.items())})


def _section(raw: dict[str, Any], name: str) -> dict[str, Any]:
    if name not in raw or not isinstance(raw[name], dict):
        raise ConfigError(f"assets/{STORE_CONFIG}: missing section [{name}]")
    return raw[name]


def split_settings_of(
    train: float, val: float, test: float, salt: str, unit: str, where: str
) -> SplitSettings:
    """Checked split settings: fractions in [0, 1] summing to 1, a positive training share and a
    known unit."""
    fractions = {"train": float(train), "val": float(val), "test": float(test)}
    total = sum(fractions.values())
    if abs(total - 1.0) > 1e-9:
        raise ConfigError(f"{where}: split fractions sum to {total:g}, not 1 ({fractions})")
    if any(not 0.0 <= f <= 1.0 for f in fractions.values()) or fractions["train"] <= 0:
        raise ConfigError(
            f"{where}: split fractions must lie in [0, 1], train above 0 ({fractions})"
        )
    if unit not in SPLIT_UNITS:
        raise ConfigError(f"{where}: split unit must be one of {SPLIT_UNITS}, not {unit!r}")
    return SplitSettings(salt, fractions["train"], fractions["val"], fractions["test"], unit)


def store_config_from_raw(raw: dict[str, Any]) -> StoreConfig:
    hist = _section(raw, "histogram")
    missing = [h for h in HISTOGRAMS if h not in hist]
    if missing:
        raise ConfigError(f"assets/{STORE_CONFIG}: [histogram] lacks {missing}")
    bins = {
        name: BinSpec(float(h["lo"]), float(h["hi"]), int(h["bins"]))
        for name, h in ((n, hist[n]) for n in HISTOGRAMS)
    }
    split = _section(raw, "split")
    split_settings = split_settings_of(
        split["train"], split["val"], split["test"], str(split["salt"]),
        str(split.get("unit", "auto")), f"assets/{STORE_CONFIG} [split]",
    )  # fmt: skip
    conc = _section(raw, "concurrency")
    ret = _section(raw, "retention")
    samp = _section(raw, "sampler")
    if samp["feature"] not in HISTOGRAMS:
        raise ConfigError(f"[sampler] feature must be one of {HISTOGRAMS}, not {samp['feature']!r}")
    w = _section(raw, "write")
    b = raw.get("batches", {})
    batches = BatchSettings(
        int(b.get("clips", 50)), float(b.get("seconds", 300.0)), float(b.get("min_free_mb", 256.0))
    )
    if batches.clips < 1 or batches.seconds <= 0 or batches.min_free_mb < 0:
        raise ConfigError(
            f"assets/{STORE_CONFIG} [batches]: clips must be >= 1, seconds > 0, min_free_mb >= 0"
        )
    return StoreConfig(
        bins=bins,
        write=WriteSettings(
            int(w["max_rows_per_file"]),
            int(w["row_group_size"]),
            str(w["compression"]),
            bool(w["fsync"]),
        ),
        verify_on_read=bool(_section(raw, "integrity")["verify_on_read"]),
        retry=RetryPolicy(
            float(conc["lock_timeout_s"]),
            int(conc["commit_attempts"]),
            float(conc["backoff_base_s"]),
            float(conc["backoff_max_s"]),
        ),
        log_retention=str(ret["log_retention"]),
        deleted_file_retention=str(ret["deleted_file_retention"]),
        split=split_settings,
        sampler=SamplerSettings(
            str(samp["feature"]), float(samp["alpha"]), float(samp["max_weight_ratio"])
        ),
        raw=raw,
        batches=batches,
    )


@cache
def load_store_config() -> StoreConfig:
    return store_config_from_raw(load_toml(STORE_CONFIG))
