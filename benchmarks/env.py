"""Environment throughput (docs/metrics.md "Throughput"): G1 environment steps per second with the
CMG in the loop, next to raw ``mj_step`` steps per second of the same model from the same states
in the same run, per core; and PPO samples per second of the small training config.

    python benchmarks/env.py [--envs 64] [--steps 200] [--threads 1] [--checkpoint generator.pt]
                             [--ppo-iterations 5] [--json out.json]

Without ``--checkpoint`` the CMG is a random-weight network of the configured size (the cost of a
step does not depend on the weights). The raw number replays exactly the states the environment
visited (robots standing, walking, falling and being reset cost different amounts of physics), so
the ratio ``env / raw physics`` (in control steps; one control step = ``decimation`` physics
steps) is the share of time the environment spends in physics: the goal is ≥ 0.8. Each side is
the best of two passes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from runlab.models.checkpoint import Generator, load_generator  # noqa: E402
from runlab.sim.config import load_sim_config  # noqa: E402
from runlab.sim.env import G1Env  # noqa: E402
from runlab.sim.model import build_sim_model  # noqa: E402
from runlab.sim.variants import Variant  # noqa: E402


def random_generator() -> Generator:
    from runlab.models.cmg import CMG
    from runlab.models.config import load_cmg_config
    from runlab.models.normalization import Normalizer
    from runlab.robot import load_g1

    cfg = load_cmg_config("cmg.toml")
    q0 = load_g1().default_qpos("default")[7:]
    rng = np.random.default_rng(0)
    motion = np.c_[q0 + rng.normal(0, 0.05, (500, 29)), rng.normal(0, 0.3, (500, 29))]
    norm = Normalizer.fit(motion, rng.uniform([0, -0.3, -0.5], [2.5, 0.3, 0.5], (500, 3)))
    standing = torch.as_tensor(np.r_[q0, np.zeros(29)], dtype=torch.float32)
    return Generator(CMG(cfg.model).eval(), norm, standing, {"store_version": None})


def record_workload(env: G1Env, snapshot: dict, steps: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The (integration state, joint targets) of every environment before each control step of
    the env run from ``snapshot`` (the env is deterministic, so the timed run repeats it)."""
    env.load_state_dict(snapshot)
    zero = torch.zeros((env.num_envs, 29))
    work = []
    for _ in range(steps):
        state = env.physics.get_state()
        env.step(zero)
        work.append((state, env.target.double().numpy().copy()))
    return work


def raw_physics(env: G1Env, work, threads: int) -> float:
    """Plain ``mj_step`` (decimation steps per control step) from exactly the states the env
    visited, with the same targets; only the stepping is timed."""
    models = env.physics.models
    datas = [mujoco.MjData(m) for m in models]
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    n = env.physics.decimation
    chunks = [list(range(i, len(datas), threads)) for i in range(threads)]

    def run(ids):
        for i in ids:
            mujoco.mj_step(models[i], datas[i], nstep=n)

    pool = ThreadPoolExecutor(threads) if threads > 1 else None
    elapsed = 0.0
    for state, targets in work:
        for i, (m, d) in enumerate(zip(models, datas, strict=True)):
            mujoco.mj_setState(m, d, state[i], spec)
            d.ctrl[:] = targets[i]
        start = time.perf_counter()
        if pool:
            list(pool.map(run, chunks))
        else:
            run(range(len(datas)))
        elapsed += time.perf_counter() - start
    if pool:
        pool.shutdown()
    return len(datas) * len(work) / elapsed


def env_steps(env: G1Env, snapshot_state: dict, steps: int) -> float:
    env.load_state_dict(snapshot_state)
    zero = torch.zeros((env.num_envs, 29))
    start = time.perf_counter()
    for _ in range(steps):
        env.step(zero)
    return env.num_envs * steps / (time.perf_counter() - start)


def ppo_samples(gen: Generator, sim, cfg, iterations: int, envs: int, threads: int) -> dict:
    from runlab.policy.config import load_policy_config
    from runlab.policy.train import train_variant

    pcfg = load_policy_config(
        overrides=[
            f"train.iterations={iterations}",
            f"env.num_envs={envs}",
            f"env.threads={threads}",
            "train.baseline_episodes=2",
            "train.baseline_episode_s=0.2",
        ]
    )
    with tempfile.TemporaryDirectory() as tmp:
        r = train_variant(pcfg, cfg, gen, "run", Path(tmp), sim=sim)
    return {"samples_per_s": r["samples_per_s"], "env_steps": r["env_steps"], "wall_s": r["wall_s"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument(
        "--torch-threads", type=int, default=1, help="torch threads while stepping (as in training)"
    )
    ap.add_argument("--checkpoint", type=Path)
    ap.add_argument("--ppo-iterations", type=int, default=5)
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="simulator override, e.g. --set sim.episode.gait_start.fraction=0",
    )
    args = ap.parse_args()
    torch.set_num_threads(args.torch_threads)
    gen = load_generator(args.checkpoint) if args.checkpoint else random_generator()
    cfg = load_sim_config(args.set)
    sim = build_sim_model(cfg)
    env = G1Env(cfg, gen, Variant("run"), args.envs, seed=0, nthread=args.threads, sim=sim)
    for _ in range(20):  # leave the exact spawn state: some envs fall and reset, as in training
        env.step(torch.zeros((args.envs, 29)))
    snap = env.state_dict()
    work = record_workload(env, snap, args.steps)
    ours = max(env_steps(env, snap, args.steps) for _ in range(2))
    raw_best = max(raw_physics(env, work, args.threads) for _ in range(2))
    env.close()
    result = {
        "envs": args.envs,
        "threads": args.threads,
        "torch_threads": torch.get_num_threads(),
        "control_steps": args.steps,
        "decimation": cfg.decimation,
        "raw_physics_control_steps_per_s": raw_best,
        "raw_physics_mj_steps_per_s": raw_best * cfg.decimation,
        "env_steps_per_s": ours,
        "env_steps_per_s_per_core": ours / args.threads,
        "ratio_env_to_raw": ours / raw_best,
        "goal_ratio": 0.8,
        "overrides": args.set,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
            "torch": torch.__version__,
        },
    }
    if args.ppo_iterations > 0:
        result["ppo"] = ppo_samples(gen, sim, cfg, args.ppo_iterations, args.envs, args.threads)
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
