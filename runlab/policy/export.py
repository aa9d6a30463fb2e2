"""ONNX export of the trained actor (rsl_rl's recurrent exporter), checked with onnxruntime.

The graph takes ``obs`` (1, D) and the LSTM state ``h_in``/``c_in`` (layers, 1, hidden) and
returns the action and the next state, observation normalisation folded in: everything a
deployment loop (or the sim2sim player) needs besides the CMG.
"""

from __future__ import annotations

import contextlib
import io
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch


def export_policy(
    runner, folder: Path, filename: str = "policy.onnx", steps: int = 20
) -> dict[str, Any]:
    folder.mkdir(parents=True, exist_ok=True)
    quiet = [logging.getLogger(n) for n in ("torch", "torch.onnx", "onnxscript")]
    levels = [q.level for q in quiet]
    try:
        for q in quiet:
            q.setLevel(logging.ERROR)
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            runner.export_policy_to_onnx(str(folder), filename)
    finally:
        for q, level in zip(quiet, levels, strict=True):
            q.setLevel(level)
    path = folder / filename
    return {
        "path": str(path),
        "max_abs_diff": check_policy_onnx(runner.alg.get_policy(), path, steps),
    }


def check_policy_onnx(policy, path: Path, steps: int = 20, seed: int = 0) -> float:
    """Largest |onnx − torch| action difference over a short sequence of random observations,
    carrying the recurrent state on both sides."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_model = policy.as_onnx().eval()
    h, c = (t.numpy() for t in onnx_model.get_dummy_inputs()[1:])
    rng = np.random.default_rng(seed)
    worst = 0.0
    ht, ct = torch.as_tensor(h), torch.as_tensor(c)
    for _ in range(steps):
        obs = rng.standard_normal((1, onnx_model.input_size)).astype(np.float32)
        a, h, c = sess.run(None, {"obs": obs, "h_in": h, "c_in": c})
        with torch.inference_mode():
            at, ht, ct = onnx_model(torch.as_tensor(obs), ht, ct)
        worst = max(worst, float(np.abs(a - at.numpy()).max()))
    return worst
