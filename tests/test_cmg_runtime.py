"""Batched inference with per-environment state, ONNX export against torch, the store adapter."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from runlab.models.baseline_vae import ConditionalVAE
from runlab.models.checkpoint import Generator, load_generator
from runlab.models.cmg import CMG
from runlab.models.config import BaselineConfig, CMGModelConfig
from runlab.models.inference import CMGRuntime
from runlab.models.normalization import Normalizer
from runlab.models.rollout import rollout


def _generator(kind: str = "cmg") -> Generator:
    torch.manual_seed(0)
    model = (
        CMG(CMGModelConfig(hidden=32, experts=3, gate_hidden=16))
        if kind == "cmg"
        else ConditionalVAE(BaselineConfig(hidden=32, latent=4))
    )
    rng = np.random.default_rng(0)
    norm = Normalizer.fit(rng.normal(0.0, 0.5, (200, 58)), rng.uniform(0, 2.5, (200, 3)))
    return Generator(model.eval(), norm, torch.zeros(58), {"store_version": 0})


def test_runtime_matches_rollout_and_resets_per_env():
    gen = _generator()
    rt = CMGRuntime(gen, num_envs=3)
    cmd = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    outs = [rt.step(cmd).clone() for _ in range(4)]
    ref = rollout(gen, np.zeros((3, 58)), np.repeat(cmd.numpy()[:, None], 4, axis=1))
    np.testing.assert_allclose(outs[-1].numpy(), ref[:, 4], rtol=1e-5, atol=1e-5)
    before = rt.motion.clone()
    rt.reset(torch.tensor([1]))
    assert torch.equal(rt.motion[0], before[0]) and torch.equal(rt.motion[2], before[2])
    assert torch.equal(rt.motion[1], torch.zeros(58))
    assert rt.q_ref.shape == (3, 29) and rt.qd_ref.shape == (3, 29)
    with pytest.raises(ValueError, match="commands must be"):
        rt.step(torch.zeros(2, 3))


@pytest.mark.parametrize("kind", ["cmg", "baseline"])
def test_onnx_matches_torch(tmp_path, kind):
    from runlab.models.export import export_onnx

    gen = _generator(kind)
    gen.save(tmp_path / "g.pt")
    info = export_onnx(tmp_path / "g.pt", tmp_path / "g.onnx")
    assert info["max_abs_diff"] < 1e-4
    assert load_generator(tmp_path / "g.pt").kind == kind


def test_store_adapter_reads_a_store_and_splits_by_clip(tmp_path):
    from runlab.models.store_adapter import load_store_split
    from runlab.models.synthetic import synthetic_clips, write_store
    from runlab.robot import load_g1

    data = synthetic_clips(30, duration=3.0, joint_names=load_g1().joint_names)
    version = write_store(tmp_path / "store", data)
    split = load_store_split(tmp_path / "store", version)
    counts = split.counts()
    assert sum(c["clips"] for c in counts.values()) == 30
    assert all(c["clips"] > 0 for c in counts.values())
    clip = split.train.clips[0]
    original = next(c for c in data.clips if c.clip_id == clip.clip_id)
    np.testing.assert_allclose(clip.joint_pos, original.joint_pos, atol=1e-6)
    assert split.test.source["store_version"] == version
