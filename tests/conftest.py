"""Test setup: shared small data roots (``runlab.robot.menagerie_root`` finds the robot model)."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def small_data(tmp_path_factory) -> Path:
    """A data root holding the small AMASS-format fixture set and the synthetic body models."""
    from runlab.pipeline.fixtures.clips import run_fixtures_stage
    from runlab.pipeline.sources.body_model import resolve_body_model_folder

    root = tmp_path_factory.mktemp("small_data")
    run_fixtures_stage(root, small=True)
    resolve_body_model_folder(None, root)
    return root


@pytest.fixture
def one_second_source(tmp_path, small_data) -> tuple[Path, Path]:
    """A source folder with one 1 s AMASS clip, and a data root that has the body models."""
    import numpy as np

    src = tmp_path / "src"
    src.mkdir()
    (clip,) = (small_data / "fixtures").rglob("side_step_left_poses.npz")
    with np.load(clip) as npz:
        arrays = {k: npz[k] for k in npz.files}
    n = int(arrays["mocap_framerate"])  # one second
    cut = {k: v[:n] if k in ("poses", "trans", "dmpls") else v for k, v in arrays.items()}
    np.savez(src / "short_poses.npz", **cut)
    data = tmp_path / "data"
    data.mkdir()
    (data / "body_models").symlink_to(small_data / "body_models")
    return src, data


@pytest.fixture(scope="session")
def tiny_generator():
    """An untrained (random-weight) CMG whose standing frame is the G1's default pose: enough to
    drive the simulator in tests without training anything."""
    import numpy as np
    import torch

    from runlab.control import command_box
    from runlab.models.checkpoint import Generator
    from runlab.models.cmg import CMG
    from runlab.models.config import CMGModelConfig
    from runlab.models.normalization import Normalizer
    from runlab.robot import load_g1

    torch.manual_seed(0)
    q0 = load_g1().default_qpos("default")[7:]
    rng = np.random.default_rng(0)
    motion = np.concatenate([q0 + rng.normal(0, 0.05, (300, 29)), rng.normal(0, 0.3, (300, 29))], 1)
    lo, hi = command_box()  # trained on the policy's box, as a real run is
    norm = Normalizer.fit(motion, rng.uniform(lo, hi, (300, 3)), box_min=lo, box_max=hi)
    model = CMG(CMGModelConfig(hidden=32, experts=2, gate_hidden=16)).eval()
    standing = torch.as_tensor(np.concatenate([q0, np.zeros(29)]), dtype=torch.float32)
    return Generator(model, norm, standing, {"store_version": 0})


@pytest.fixture(scope="session")
def sim_model():
    from runlab.sim.config import load_sim_config
    from runlab.sim.model import build_sim_model

    return build_sim_model(load_sim_config())
