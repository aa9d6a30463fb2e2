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
    carrying the recurrent state (LSTM h and c, GRU h; none for an MLP) on both sides."""
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_model = policy.as_onnx().eval()
    names = list(onnx_model.input_names)
    state_t = list(onnx_model.get_dummy_inputs()[1:])
    state = [t.numpy() for t in state_t]
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(steps):
        obs = rng.standard_normal((1, onnx_model.input_size)).astype(np.float32)
        a, *state = sess.run(None, {names[0]: obs, **dict(zip(names[1:], state, strict=True))})
        with torch.inference_mode():
            out = onnx_model(torch.as_tensor(obs), *state_t)
        at, *state_t = out if isinstance(out, tuple) else (out,)
        worst = max(worst, float(np.abs(a - at.numpy()).max()))
    return worst
