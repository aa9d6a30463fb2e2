"""The ONNX check of an exported policy: recurrent (the default LSTM) and feed-forward actors."""

from __future__ import annotations

import pytest
import torch
from rsl_rl.models import MLPModel, RNNModel
from tensordict import TensorDict

from runlab.policy.export import check_policy_onnx
from runlab.policy.player import OnnxPolicy

DIST = {"class_name": "GaussianDistribution", "init_std": 0.3, "std_type": "scalar"}


def _export(model, path) -> None:
    onnx_model = model.as_onnx().eval()
    torch.onnx.export(
        onnx_model,
        onnx_model.get_dummy_inputs(),
        str(path),
        opset_version=18,
        input_names=onnx_model.input_names,
        output_names=onnx_model.output_names,
    )


def _actor(kind: str):
    obs = TensorDict({"actor": torch.randn(4, 10)}, batch_size=[4])
    common = dict(obs=obs, obs_groups={"actor": ["actor"]}, obs_set="actor", output_dim=3)
    if kind == "lstm":
        rnn = dict(rnn_type="lstm", rnn_hidden_dim=8, rnn_num_layers=2)
        return RNNModel(**common, **rnn, hidden_dims=[16], distribution_cfg=DIST)
    return MLPModel(**common, hidden_dims=[16], distribution_cfg=DIST)


@pytest.mark.parametrize("kind", ["lstm", "mlp"])
def test_onnx_policy_matches_torch_and_another_model_does_not(tmp_path, kind):
    model = _actor(kind)
    path = tmp_path / "policy.onnx"
    _export(model, path)
    assert check_policy_onnx(model, path, steps=5) < 1e-5
    other = _actor(kind)  # same architecture, shifted weights: the check compares real outputs
    with torch.no_grad():
        for p in other.parameters():
            p.add_(0.5)
    assert check_policy_onnx(other, path, steps=5) > 1e-3


@pytest.mark.parametrize("kind", ["lstm", "mlp"])
def test_player_policy_carries_the_state_the_file_declares(tmp_path, kind):
    model = _actor(kind)
    path = tmp_path / "policy.onnx"
    _export(model, path)
    player = OnnxPolicy(path)
    onnx_model = model.as_onnx().eval()
    state = list(onnx_model.get_dummy_inputs()[1:])
    gen = torch.Generator().manual_seed(0)
    for _ in range(4):
        obs = torch.randn(1, 10, generator=gen)
        with torch.inference_mode():
            out = onnx_model(obs, *state)
        expected, *state = out if isinstance(out, tuple) else (out,)
        torch.testing.assert_close(
            torch.as_tensor(player(obs[0].numpy())), expected[0], atol=1e-5, rtol=0
        )
