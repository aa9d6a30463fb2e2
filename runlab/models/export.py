"""ONNX export of one generator step with the scaling folded in, checked against torch.

The exported graph maps raw ``motion`` (B, 58) and ``command`` (B, 3) to the next raw motion
(B, 58), with a dynamic batch axis; a CVAE baseline takes its latent ``z`` (B, latent) as a third
input so the caller owns the randomness. The check runs onnxruntime on random in-distribution
inputs at several batch sizes and reports the largest absolute difference to torch.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from runlab.models.baseline_vae import ConditionalVAE
from runlab.models.checkpoint import Generator, load_generator

OPSET = 17


class RawStep(nn.Module):
    mean: torch.Tensor  # buffers: the normaliser's
    std: torch.Tensor
    cmd_min: torch.Tensor
    cmd_max: torch.Tensor

    def __init__(self, gen: Generator):
        super().__init__()
        self.model = gen.model
        for name, t in zip(
            ("mean", "std", "cmd_min", "cmd_max"), gen.normalizer.tensors(), strict=True
        ):
            self.register_buffer(name, t.clone())

    def forward(
        self, motion: torch.Tensor, command: torch.Tensor, z: torch.Tensor | None = None
    ) -> torch.Tensor:
        m = (motion - self.mean) / self.std
        c = 2.0 * (command - self.cmd_min) / (self.cmd_max - self.cmd_min) - 1.0
        out = self.model(m, c) if z is None else self.model(m, c, z)
        return out * self.std + self.mean


def _inputs(gen: Generator, batch: int, seed: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    n = gen.normalizer
    m = n.mean + n.std * torch.randn((batch, n.mean.numel()), generator=g)
    c = n.cmd_min + (n.cmd_max - n.cmd_min) * torch.rand((batch, 3), generator=g)
    if isinstance(gen.model, ConditionalVAE):
        return m, c, torch.randn((batch, gen.model.cfg.latent), generator=g)
    return m, c


def export_onnx(
    checkpoint: str | Path, path: str | Path, check_batches: tuple[int, ...] = (1, 7, 256)
) -> dict[str, Any]:
    gen = load_generator(checkpoint)
    step = RawStep(gen).eval()
    names = ["motion", "command", "z"][: 3 if gen.model.stochastic else 2]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # The TorchScript exporter (dynamo=False): the torch.export-based one needs onnxscript, which
    # runlab does not depend on; this graph (matmuls, softmax, ELU) needs nothing newer.
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            step,
            _inputs(gen, 2, 0),
            str(path),
            input_names=names,
            output_names=["next_motion"],
            opset_version=OPSET,
            dynamo=False,
            dynamic_axes={n: {0: "batch"} for n in [*names, "next_motion"]},
        )
    diff = check_onnx(path, step, gen, check_batches)
    return {
        "path": str(path),
        "opset": OPSET,
        "inputs": names,
        "max_abs_diff": diff,
        "checked_batches": list(check_batches),
    }


def check_onnx(path: Path, step: RawStep, gen: Generator, batches: tuple[int, ...]) -> float:
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    worst = 0.0
    for i, b in enumerate(batches):
        inputs = _inputs(gen, b, seed=100 + i)
        with torch.no_grad():
            ref = step(*inputs).numpy()
        feed = {n.name: t.numpy() for n, t in zip(session.get_inputs(), inputs, strict=True)}
        got = session.run(None, feed)[0]
        worst = max(worst, float(np.max(np.abs(got - ref))))
    return worst
