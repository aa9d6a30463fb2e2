"""Policy-sample throughput against the physics limit (docs/metrics.md "Throughput").

Three numbers, each next to raw MuJoCo stepping of exactly the same states in the same run:

* ``env``: G1 environment steps/s with the CMG in the loop and a zero residual, against replaying
  the states that run visited through ``mujoco.batch`` (``raw``) and through a plain Python loop
  of ``mj_step`` over one ``MjData`` per environment on a thread pool (``raw_loop``, how MuJoCo is
  usually driven from Python).
* ``ppo``: PPO samples/s of a real training run (``runlab.policy.train.train_variant`` on the
  policy config, default ``assets/policy.toml``), per iteration, collection and update included.
  After every iteration the physics of that iteration is replayed raw, so each iteration's ratio
  compares like with like on the machine's speed of that moment (on a shared machine the speed
  drifts by tens of percent over minutes). Goal: samples/s >= 0.7 x raw control steps/s.
* ``breakdown``: where a PPO iteration's time goes (physics, the rest of the environment step,
  policy inference and rollout storage, the update), in wall time and in CPU time (all of the
  process's threads). The CPU time gives ``ratio_ceiling``: the ratio if every CPU-second of the
  iteration were packed onto the ``--threads`` cores with none idle, the most any overlap of
  collection and update could reach without making the work itself cheaper.

The raw limit is the faster of ``raw`` and ``raw_loop``; ratios are medians over iterations (the
first, which includes start-up, is skipped). Without ``--checkpoint`` the CMG is a random-weight
network of the configured size (a step costs the same whatever the weights).

    python benchmarks/env.py [--envs N] [--threads 2] [--checkpoint generator.pt]
                             [--steps 100] [--ppo-iterations 6] [--set sim.key=value]
                             [--policy-set section.key=value] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import mujoco  # noqa: E402
import mujoco.batch  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from runlab.control import command_box  # noqa: E402
from runlab.models.checkpoint import Generator, load_generator, random_generator  # noqa: E402
from runlab.sim.config import SimConfig, load_sim_config  # noqa: E402
from runlab.sim.env import G1Env  # noqa: E402
from runlab.sim.physics_cpu import CpuPhysics  # noqa: E402
from runlab.sim.variants import Variant  # noqa: E402

GOAL_PPO_RATIO = 0.7
Recording = list[tuple[np.ndarray, np.ndarray]]


class RawReplay:
    """Replays recorded (state, controls) pairs of a :class:`CpuPhysics` with nothing else in
    the loop: through ``mujoco.batch`` and through a Python ``mj_step`` loop, same models."""

    def __init__(self, physics: CpuPhysics, threads: int):
        src = physics.batch
        self.decimation = physics.decimation
        self.batch = mujoco.batch.Batch(physics.sim.model, physics.num_envs, threads)
        for name, values in physics.fields.items():
            self.batch.expand(name)[:] = values
        self.models = [src.get_model(i) for i in range(physics.num_envs)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.threads = threads
        self._pool = ThreadPoolExecutor(threads) if threads > 1 else None
        n = physics.num_envs
        self._chunks = [list(range(i, n, threads)) for i in range(threads)]

    def batch_rate(self, work: Recording) -> float:
        elapsed = 0.0
        for state, control in work:
            self.batch.state[:] = state
            start = time.perf_counter()
            self.batch.rollout(self.decimation, control, record=())
            elapsed += time.perf_counter() - start
        return len(work) * len(self.models) / elapsed

    def loop_rate(self, work: Recording) -> float:
        spec = mujoco.mjtState.mjSTATE_INTEGRATION

        def run(ids, control):
            for i in ids:
                m, d = self.models[i], self.datas[i]
                for k in range(self.decimation):
                    d.ctrl[:] = control[i, k]
                    mujoco.mj_step(m, d)

        elapsed = 0.0
        for state, control in work:
            for i, (m, d) in enumerate(zip(self.models, self.datas, strict=True)):
                mujoco.mj_setState(m, d, state[i], spec)
            start = time.perf_counter()
            if self._pool is None:
                run(range(len(self.datas)), control)
            else:
                list(self._pool.map(run, self._chunks, [control] * len(self._chunks)))
            elapsed += time.perf_counter() - start
        return len(work) * len(self.models) / elapsed

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()


def env_benchmark(cfg: SimConfig, gen: Generator, envs: int, threads: int, steps: int) -> dict:
    env = G1Env(cfg, gen, Variant("run"), envs, seed=0, nthread=threads)
    zero = torch.zeros((envs, 29))
    for _ in range(20):  # leave the exact spawn state: some envs fall and reset, as in training
        env.step(zero)
    snap = env.state_dict()
    physics = env.physics
    assert isinstance(physics, CpuPhysics)
    work: Recording = []
    physics.recorder = work
    for _ in range(steps):
        env.step(zero)
    physics.recorder = None
    replay = RawReplay(physics, threads)
    rates: dict[str, list[float]] = {"env": [], "raw": [], "raw_loop": []}
    for _ in range(2):  # interleaved passes; best of each
        env.load_state_dict(snap)
        start = time.perf_counter()
        for _ in range(steps):
            env.step(zero)
        rates["env"].append(envs * steps / (time.perf_counter() - start))
        rates["raw"].append(replay.batch_rate(work))
        rates["raw_loop"].append(replay.loop_rate(work))
    replay.close()
    env.close()
    best = {k: max(v) for k, v in rates.items()}
    limit = max(best["raw"], best["raw_loop"])
    return {
        "env_steps_per_s": best["env"],
        "raw_control_steps_per_s": best["raw"],
        "raw_loop_control_steps_per_s": best["raw_loop"],
        "ratio_env_to_raw": best["env"] / limit,
    }


class PPOProbe:
    """Iteration callback for ``train_variant``: times each iteration, records its physics and
    replays it raw before the next one starts (the replay is not part of any iteration's time)."""

    def __init__(self, threads: int):
        self.threads = threads
        self.rows: list[dict[str, float]] = []
        self.replay: RawReplay | None = None
        self.work: Recording = []
        self._mark = time.perf_counter()
        self._cpu_mark = time.process_time()
        self._phase = {"physics": 0.0, "env": 0.0, "update": 0.0}
        self._cpu = dict.fromkeys(self._phase, 0.0)  # process CPU seconds, every thread
        self._installed = False

    def _install(self, runner) -> None:
        env, alg = runner.env, runner.alg
        phase, cpu = self._phase, self._cpu
        physics_step, env_step, update = env.physics.step, env.step, alg.update

        def timed(name, fn):
            def wrapper(*args, **kwargs):
                start, start_cpu = time.perf_counter(), time.process_time()
                try:
                    return fn(*args, **kwargs)
                finally:
                    phase[name] += time.perf_counter() - start
                    cpu[name] += time.process_time() - start_cpu

            return wrapper

        env.physics.step = timed("physics", physics_step)
        env.step = timed("env", env_step)
        alg.update = timed("update", update)
        env.physics.recorder = self.work
        self.replay = RawReplay(env.physics, self.threads)
        self._installed = True

    def __call__(self, runner, it: int, loss: dict, stats: dict) -> None:
        wall = time.perf_counter() - self._mark
        cpu_total = time.process_time() - self._cpu_mark
        if not self._installed:  # the first iteration: start-up, not timed
            self._install(runner)
        else:
            samples = runner.env.num_envs * runner.cfg["num_steps_per_env"]
            p, c = self._phase, self._cpu
            row = {
                "samples_per_s": samples / wall,
                "physics_s": p["physics"],
                "env_other_s": p["env"] - p["physics"],
                "update_s": p["update"],
                "policy_and_storage_s": wall - p["env"] - p["update"],
                "wall_s": wall,
                "physics_cpu_s": c["physics"],
                "env_other_cpu_s": c["env"] - c["physics"],
                "update_cpu_s": c["update"],
                "policy_and_storage_cpu_s": cpu_total - c["env"] - c["update"],
                "cpu_s": cpu_total,
                # every CPU-second packed onto the cores: the most overlap could give
                "ceiling_samples_per_s": samples * self.threads / cpu_total,
            }
            raw = self._raw(self.work, row["samples_per_s"])
            limit = max(raw["raw_control_steps_per_s"], raw["raw_loop_control_steps_per_s"])
            raw["ratio_ceiling"] = row["ceiling_samples_per_s"] / limit
            self.rows.append({**row, **raw})
        self.work.clear()
        for k in self._phase:
            self._phase[k] = self._cpu[k] = 0.0
        self._mark = time.perf_counter()
        self._cpu_mark = time.process_time()

    def _raw(self, work: Recording, samples_per_s: float) -> dict[str, float]:
        assert self.replay is not None
        raw, raw_loop = self.replay.batch_rate(work), self.replay.loop_rate(work)
        return {
            "raw_control_steps_per_s": raw,
            "raw_loop_control_steps_per_s": raw_loop,
            "ratio": samples_per_s / max(raw, raw_loop),
        }

    def summary(self) -> dict[str, Any]:
        if not self.rows:
            raise SystemExit("--ppo-iterations must be at least 2 (the first is start-up)")

        def med(key: str) -> float:
            return statistics.median(r[key] for r in self.rows)

        wall = med("wall_s")
        return {
            "iterations_timed": len(self.rows),
            "samples_per_s": med("samples_per_s"),
            "raw_control_steps_per_s": med("raw_control_steps_per_s"),
            "raw_loop_control_steps_per_s": med("raw_loop_control_steps_per_s"),
            "ratio_ppo_to_raw": med("ratio"),
            "ratio_range": [min(r["ratio"] for r in self.rows), max(r["ratio"] for r in self.rows)],
            "goal_ratio": GOAL_PPO_RATIO,
            "steps_per_hour": med("samples_per_s") * 3600.0,
            "breakdown_share": {
                k: med(f"{k}_s") / wall
                for k in ("physics", "env_other", "policy_and_storage", "update")
            },
            "cpu_share": {
                k: med(f"{k}_cpu_s") / med("cpu_s")
                for k in ("physics", "env_other", "policy_and_storage", "update")
            },
            "cores_busy": med("cpu_s") / wall,  # mean busy cores over an iteration
            "ratio_ceiling": med("ratio_ceiling"),
            "per_iteration": self.rows,
        }


def ppo_benchmark(
    gen: Generator, cfg: SimConfig, envs: int | None, threads: int, iterations: int, sets: list
) -> dict:
    from runlab.policy.config import load_policy_config
    from runlab.policy.train import train_variant

    overrides = [
        f"train.iterations={iterations}",
        f"env.threads={threads}",
        "env.backend=cpu",
        "train.baseline_episodes=2",
        "train.baseline_episode_s=0.2",
        *([f"env.num_envs={envs}"] if envs else []),
        *sets,
    ]
    pcfg = load_policy_config(overrides=overrides)
    probe = PPOProbe(threads)
    with tempfile.TemporaryDirectory() as tmp:
        train_variant(pcfg, cfg, gen, "run", Path(tmp), on_iteration=probe)
    if probe.replay is not None:
        probe.replay.close()
    net = pcfg.raw["actor"]
    return {
        "num_envs": int(pcfg.env["num_envs"]),
        "steps_per_env": int(pcfg.raw["runner"]["num_steps_per_env"]),
        "actor": {
            k: net.get(k)
            for k in ("class_name", "rnn_type", "rnn_hidden_dim", "rnn_num_layers", "hidden_dims")
        },
        "overrides": overrides,
        **probe.summary(),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, help="environments (default: the policy config's)")
    ap.add_argument("--steps", type=int, default=100, help="control steps of the env pass")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--checkpoint", type=Path, help="a generator.pt (default: random weights)")
    ap.add_argument("--ppo-iterations", type=int, default=6, help="0: skip the PPO part")
    ap.add_argument("--set", action="append", default=[], help="simulator override")
    ap.add_argument("--policy-set", action="append", default=[], help="policy config override")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    from runlab.policy.config import load_policy_config

    torch.set_num_threads(1)
    cfg = load_sim_config(args.set)
    gen = (
        load_generator(args.checkpoint)
        if args.checkpoint
        else random_generator(*command_box(cfg.sim["commands"]))
    )
    envs = args.envs or int(load_policy_config(overrides=args.policy_set).env["num_envs"])
    result: dict[str, Any] = {
        "envs": envs,
        "threads": args.threads,
        "checkpoint": str(args.checkpoint) if args.checkpoint else "random weights",
        "control_steps": args.steps,
        "decimation": cfg.decimation,
        "contacts": {k: cfg.sim["contacts"][k] for k in ("feet", "floor")},
        "sim_overrides": args.set,
        "env": env_benchmark(cfg, gen, envs, args.threads, args.steps),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "torch": torch.__version__,
        },
    }
    if args.ppo_iterations > 0:
        result["ppo"] = ppo_benchmark(
            gen, cfg, args.envs, args.threads, args.ppo_iterations, args.policy_set
        )
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return result


if __name__ == "__main__":
    main()
