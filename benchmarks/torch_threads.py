"""One CMG training step at several torch thread counts, on idle cores and next to a busy process.

The step is ``Trainer.train_epoch``'s inner loop: gather a batch of windows from the scaled
training frames, the scheduled-sampling rollout loss (student phase, the longest one), backward,
gradient clipping, an AdamW step; the model is the CMG of ``assets/cmg.toml`` at its size there,
the batch and rollout length are the config's. Conditions are interleaved: every repetition runs
each competing load (0 or more busy Python processes spinning on the CPU) and, under it, each
thread count, in an order that alternates from one repetition to the next, so slow drift in the
machine's background load falls on all conditions alike. Each block times ``--steps`` steps after
one warm-up step; the report gives the median over repetitions of each block's median step time,
and the ratio to the first thread count under the same load.

    python benchmarks/torch_threads.py [--threads 1,2] [--loads 0,1] [--reps 7] [--steps 6]
                                       [--config cmg.toml] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from runlab.models.checkpoint import build_model  # noqa: E402
from runlab.models.config import load_cmg_config, section_dict  # noqa: E402
from runlab.models.data import MOTION_DIM  # noqa: E402
from runlab.models.train_cmg import rollout_loss  # noqa: E402

BUSY = "while True: pass"


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


class Step:
    """One training step of the default CMG on synthetic scaled frames."""

    def __init__(self, config: str, frames: int = 100_000, seed: int = 0):
        cfg = load_cmg_config(config)
        tc = cfg.train
        torch.manual_seed(seed)
        self.model = build_model("cmg", section_dict(cfg.model))
        if self.model.bound is not None:  # z-unit bounds as wide as the G1's range typically is
            dim = MOTION_DIM
            self.model.bound.set_range(torch.full((dim,), -3.0), torch.full((dim,), 3.0))
        self.optimizer = torch.optim.AdamW(
            self.model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay
        )
        self.generator = torch.Generator().manual_seed(seed + 2)
        self.rng = np.random.default_rng(seed)
        self.motion = torch.randn(frames, MOTION_DIM)
        self.command = torch.rand(frames, 3) * 2 - 1
        self.length = tc.rollout + 1
        self.batch = tc.batch_size
        self.noise = tc.input_noise
        self.clip = tc.grad_clip
        self.params = sum(p.numel() for p in self.model.parameters())
        self.model.train()

    def __call__(self) -> None:
        starts = self.rng.integers(0, self.motion.shape[0] - self.length, self.batch)
        rows = torch.from_numpy(starts[:, None] + np.arange(self.length)[None, :])
        m, c = self.motion[rows], self.command[rows]
        mse, aux = rollout_loss(self.model, m, c, 1.0, noise=self.noise, generator=self.generator)
        self.optimizer.zero_grad(set_to_none=True)
        (mse + aux).backward()
        nn.utils.clip_grad_norm_(self.model.parameters(), self.clip)
        self.optimizer.step()


def _block(step: Step, threads: int, steps: int) -> float:
    torch.set_num_threads(threads)
    step()  # warm-up: the thread pool at its new size
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        step()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _start_load(n: int) -> list[subprocess.Popen]:
    procs = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(n)]
    time.sleep(0.5 if procs else 0.0)
    return procs


def _stop_load(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.kill()
    for p in procs:
        p.wait()


def run(args: argparse.Namespace) -> dict:
    threads, loads = _ints(args.threads), _ints(args.loads)
    step = Step(args.config)
    cpus = sorted(os.sched_getaffinity(0))
    load_before = os.getloadavg()
    samples: dict[tuple[int, int], list[float]] = {(ld, t): [] for ld in loads for t in threads}
    for rep in range(args.reps):
        order_l = loads if rep % 2 == 0 else loads[::-1]
        for ld in order_l:
            procs = _start_load(ld)
            try:
                order_t = threads if (rep + ld) % 2 == 0 else threads[::-1]
                for t in order_t:
                    samples[(ld, t)].append(_block(step, t, args.steps))
            finally:
                _stop_load(procs)
        if not args.quiet:
            done = ", ".join(
                f"load {ld} x{t}: {1e3 * samples[(ld, t)][-1]:.1f} ms"
                for ld in loads
                for t in threads
            )
            print(f"rep {rep + 1}/{args.reps}: {done}", flush=True)
    rows = []
    for ld in loads:
        base = float(np.median(samples[(ld, threads[0])]))
        for t in threads:
            med = float(np.median(samples[(ld, t)]))
            rows.append(
                {
                    "busy_processes": ld,
                    "threads": t,
                    "median_step_ms": 1e3 * med,
                    "min_step_ms": 1e3 * float(np.min(samples[(ld, t)])),
                    "max_step_ms": 1e3 * float(np.max(samples[(ld, t)])),
                    "ratio_to_first": med / base,
                    "block_medians_ms": [1e3 * s for s in samples[(ld, t)]],
                }
            )
    return {
        "what": "one CMG training step (batch gather, rollout loss, backward, clip, AdamW)",
        "config": args.config,
        "batch": step.batch,
        "window": step.length,
        "parameters": step.params,
        "reps": args.reps,
        "steps_per_block": args.steps,
        "cpus_in_affinity": len(cpus),
        "os_cpu_count": os.cpu_count(),
        "loadavg_before": list(load_before),
        "loadavg_after": list(os.getloadavg()),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "results": rows,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="cmg.toml")
    p.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    p.add_argument("--loads", default="0,1", help="comma-separated numbers of busy processes")
    p.add_argument("--reps", type=int, default=7)
    p.add_argument("--steps", type=int, default=6, help="timed steps per block")
    p.add_argument("--json", help="write the report here")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    report = run(args)
    print(
        f"{report['what']}: batch {report['batch']} x {report['window']} frames, "
        f"{report['parameters']} parameters; {report['reps']} interleaved repetitions of "
        f"{report['steps_per_block']} steps; {report['cpus_in_affinity']} CPUs, load average "
        f"{report['loadavg_before'][0]:.2f} before, {report['loadavg_after'][0]:.2f} after"
    )
    print(f"{'busy':>4} {'threads':>7} {'median ms':>10} {'min':>8} {'max':>8} {'ratio':>6}")
    for r in report["results"]:
        print(
            f"{r['busy_processes']:>4} {r['threads']:>7} {r['median_step_ms']:>10.1f} "
            f"{r['min_step_ms']:>8.1f} {r['max_step_ms']:>8.1f} {r['ratio_to_first']:>6.2f}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
