"""Test setup: the offline robot model and a per-test data root."""

from __future__ import annotations

import os
from pathlib import Path

_SHARED_MENAGERIE = Path(__file__).resolve().parents[2] / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED_MENAGERIE.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED_MENAGERIE)


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def small_data(tmp_path_factory) -> Path:
    """A data root holding the small AMASS-format fixture set and the synthetic body models."""
    from runlab.pipeline.body_model import resolve_body_model_folder
    from runlab.pipeline.fixtures import run_fixtures_stage

    root = tmp_path_factory.mktemp("small_data")
    run_fixtures_stage(root, small=True)
    resolve_body_model_folder(None, root)
    return root


@pytest.fixture(scope="session")
def tiny_generator():
    """An untrained (random-weight) CMG whose standing frame is the G1's default pose: enough to
    drive the simulator in tests without training anything."""
    import numpy as np
    import torch

    from runlab.models.checkpoint import Generator
    from runlab.models.cmg import CMG
    from runlab.models.config import CMGModelConfig
    from runlab.models.normalization import Normalizer
    from runlab.robot import load_g1

    torch.manual_seed(0)
    q0 = load_g1().default_qpos("default")[7:]
    rng = np.random.default_rng(0)
    motion = np.concatenate([q0 + rng.normal(0, 0.05, (300, 29)), rng.normal(0, 0.3, (300, 29))], 1)
    norm = Normalizer.fit(motion, rng.uniform([0, -0.3, -0.5], [2.5, 0.3, 0.5], (300, 3)))
    model = CMG(CMGModelConfig(hidden=32, experts=2, gate_hidden=16)).eval()
    standing = torch.as_tensor(np.concatenate([q0, np.zeros(29)]), dtype=torch.float32)
    return Generator(model, norm, standing, {"store_version": 0})


@pytest.fixture(scope="session")
def sim_model():
    from runlab.sim.config import load_sim_config
    from runlab.sim.model import build_sim_model

    return build_sim_model(load_sim_config())
