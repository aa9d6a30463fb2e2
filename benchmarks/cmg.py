"""CMG step latency (docs/metrics.md "Latency"): batch 1 on one CPU thread (p50 / p99) and batch
4096, next to a per-sample weight-blending implementation of the same layers in the same run.

The weight-blending path is MVAE's literal formulation (blend each layer's expert weights per
sample, then a batched matrix-vector product); the CMG blends expert outputs instead, which is
the same function (tests/test_cmg_model.py) without a (B, in, out) tensor per layer.

    python benchmarks/cmg.py [--config cmg.toml] [--checkpoint generator.pt] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from runlab.models.checkpoint import Generator, load_generator  # noqa: E402
from runlab.models.cmg import CMG  # noqa: E402
from runlab.models.config import load_cmg_config  # noqa: E402
from runlab.models.inference import CMGRuntime  # noqa: E402
from runlab.models.moe import MoELinear  # noqa: E402
from runlab.models.normalization import Normalizer  # noqa: E402

P99_LIMIT_US = 300.0  # acceptance: one batch-1 step within 0.3 ms (p99) on one CPU thread
BATCH1_PATHS = (  # what each batch-1 row times
    ("batch1_model_1thread", "torch CMG forward (normalised features)"),
    ("batch1_runtime_1thread", "torch CMGRuntime.step (scaling + state, the simulator's API)"),
    ("batch1_onnxruntime_1thread", "exported ONNX model in onnxruntime (deployment)"),
    ("batch1_weight_blend_1thread", "per-sample weight blending (the peer, not shipped)"),
)


def limit_ratios(results: dict) -> dict[str, dict[str, float | bool | str]]:
    """Each batch-1 path's p99 as a fraction of the limit, measured in this run."""
    out: dict[str, dict[str, float | bool | str]] = {}
    for key, what in BATCH1_PATHS:
        row = results.get(key)
        if row:
            ratio = row["p99_us"] / P99_LIMIT_US
            out[key] = {"what": what, "p99_over_limit": ratio, "within_limit": ratio <= 1.0}
    return out


def _percentiles(times_ns: list[int]) -> dict[str, float]:
    us = np.asarray(times_ns) / 1e3
    return {
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
        "mean_us": float(us.mean()),
        "steps": int(us.size),
    }


def time_each(fn, steps: int, warmup: int = 200) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(steps):
        t0 = time.perf_counter_ns()
        fn()
        out.append(time.perf_counter_ns() - t0)
    return _percentiles(out)


def time_mean(fn, reps: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e3


class WeightBlend(torch.nn.Module):
    """The same CMG with every mixture layer evaluated by per-sample weight blending."""

    def __init__(self, cmg: CMG):
        super().__init__()
        self.cmg = cmg

    def forward(self, m: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        original = MoELinear.forward
        MoELinear.forward = MoELinear.forward_weight_blend  # type: ignore[method-assign]
        try:
            return self.cmg(m, c)
        finally:
            MoELinear.forward = original  # type: ignore[method-assign]


def _generator(args) -> Generator:
    if args.checkpoint:
        return load_generator(args.checkpoint)
    cfg = load_cmg_config(args.config)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    norm = Normalizer.fit(rng.normal(size=(100, 58)), rng.uniform(0, 2.5, (100, 3)))
    return Generator(CMG(cfg.model).eval(), norm, torch.zeros(58), {})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="cmg.toml", help="CMG config (model sizes)")
    parser.add_argument("--checkpoint", help="a trained generator.pt instead of fresh weights")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--big-batch", type=int, default=4096)
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    gen = _generator(args)
    model = gen.model
    if not isinstance(model, CMG):
        parser.error(f"{args.checkpoint} is a {model.kind} generator; this benchmark times the CMG")
    results: dict = {
        "config": args.config,
        "checkpoint": args.checkpoint,
        "model": asdict(model.cfg),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "machine": platform.processor(),
    }

    torch.set_num_threads(1)
    m1, c1 = torch.randn(1, 58), torch.rand(1, 3)
    with torch.inference_mode():
        results["batch1_model_1thread"] = time_each(lambda: model(m1, c1), args.steps)
        blend = WeightBlend(model)
        results["batch1_weight_blend_1thread"] = time_each(lambda: blend(m1, c1), args.steps)
    runtime = CMGRuntime(gen, num_envs=1)
    cmd = torch.tensor([[1.0, 0.0, 0.0]])
    results["batch1_runtime_1thread"] = time_each(lambda: runtime.step(cmd), args.steps)
    results["batch1_onnxruntime_1thread"] = _onnx_batch1(gen, args.steps)

    torch.set_num_threads(torch.get_num_interop_threads() or 2)
    threads = torch.get_num_threads()
    b = args.big_batch
    mb, cb = torch.randn(b, 58), torch.rand(b, 3)
    with torch.inference_mode():
        out_ms = time_mean(lambda: model(mb, cb), 20)
        wb_ms = time_mean(lambda: blend(mb, cb), 3)
        diff = float((model(mb, cb) - blend(mb, cb)).abs().max())
    results[f"batch{b}"] = {
        "threads": threads,
        "output_blend_ms": out_ms,
        "weight_blend_ms": wb_ms,
        "speedup": wb_ms / out_ms,
        "output_blend_steps_per_s": b / out_ms * 1e3,
        "max_abs_diff": diff,
    }
    results["p99_limit_us"] = P99_LIMIT_US
    results["batch1_vs_limit"] = limit_ratios(results)
    print(json.dumps(results, indent=2))
    for key, row in results["batch1_vs_limit"].items():
        verdict = "within" if row["within_limit"] else "OVER"
        print(f"{key}: p99 = {row['p99_over_limit']:.2f} x the {P99_LIMIT_US:g} us limit "
              f"({verdict}; {row['what']})")  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


def _onnx_batch1(gen: Generator, steps: int) -> dict[str, float] | None:
    try:
        import onnxruntime as ort
    except ImportError:
        return None
    from runlab.models.export import export_onnx

    with tempfile.TemporaryDirectory() as tmp:
        gen.save(Path(tmp) / "g.pt")
        export_onnx(Path(tmp) / "g.pt", Path(tmp) / "g.onnx", check_batches=(1,))
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        sess = ort.InferenceSession(
            str(Path(tmp) / "g.onnx"), opts, providers=["CPUExecutionProvider"]
        )
        feed = {
            "motion": np.zeros((1, 58), np.float32),
            "command": np.array([[1.0, 0.0, 0.0]], np.float32),
        }
        return time_each(lambda: sess.run(None, feed), steps)


if __name__ == "__main__":
    sys.exit(main())
