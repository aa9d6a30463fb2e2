"""Torch thread counts: a positive setting as is, 0 for the cores free now, 1 by default."""

from __future__ import annotations

import pytest

from runlab.config import ConfigError, load_toml
from runlab.threads import available_cpus, free_cpus, resolve_threads


def test_thread_settings_resolve(monkeypatch):
    assert resolve_threads(3) == 3
    assert 1 <= resolve_threads(0) == free_cpus() <= available_cpus()
    monkeypatch.setattr("os.getloadavg", lambda: (64.0, 0.0, 0.0))
    assert free_cpus() == 1  # a busy machine still gets one thread
    monkeypatch.setattr("os.getloadavg", lambda: (0.0, 0.0, 0.0))
    assert free_cpus() == available_cpus()
    with pytest.raises(ValueError, match=">= 0"):
        resolve_threads(-1)


def test_training_defaults_to_one_thread_per_process():
    from runlab.models.config import load_cmg_config

    assert load_cmg_config().train.threads == 1
    # The policy's learner runs while the physics threads wait, so it takes both cores; its
    # collection keeps one torch thread (a second slows the physics threads).
    policy = load_toml("policy.toml")
    assert policy["train"]["torch_threads"] == policy["env"]["threads"] == 2
    assert policy["env"]["collect_torch_threads"] == 1
    assert load_cmg_config("cmg.toml", ["train.threads=0"]).train.threads == 0
    with pytest.raises(ConfigError, match="threads must be >= 0"):
        load_cmg_config("cmg.toml", ["train.threads=-2"])
