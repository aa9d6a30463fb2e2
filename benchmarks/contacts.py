"""Cost of one ``mj_step`` under each sole contact and motor-friction model, on the same states.

The states come from the training environment under the first model (capsule soles, motor
friction as dof frictionloss rows: the simulator before point soles and friction dampers): the
CMG's reference plus Gaussian exploration at ``--std`` (per action unit), robots standing,
stepping, falling and being reset as in training. Every contact model then steps exactly those
states with exactly those targets, in interleaved passes (the machine's speed drifts between
passes; each model's number is its fastest pass), and the report gives microseconds per physics
step, its ratio to the first model, and the mean contact and constraint-row counts.

    python benchmarks/contacts.py [--checkpoint generator.pt] [--envs 32] [--steps 100]
                                  [--std 0.3] [--reps 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from runlab.control import command_box  # noqa: E402
from runlab.models.checkpoint import load_generator, random_generator  # noqa: E402
from runlab.sim.config import load_sim_config  # noqa: E402
from runlab.sim.env import G1Env  # noqa: E402
from runlab.sim.model import build_sim_model  # noqa: E402
from runlab.sim.variants import Variant  # noqa: E402

ROWS = "sim.actuation.motor_friction_model=frictionloss"
MODELS = {
    "capsules, frictionloss": ["sim.contacts.feet=capsules", ROWS],
    "points, frictionloss": ["sim.contacts.feet=points", ROWS],
    "points, friction dampers": ["sim.contacts.feet=points"],
    "points, dampers, feet-only floor": ["sim.contacts.feet=points", "sim.contacts.floor=feet"],
}
# What every model shares: positions, velocities and the solver's warm start (the models' ctrl
# widths differ: the dampers are actuators of their own).
_SHARED = mujoco.mjtState.mjSTATE_PHYSICS | mujoco.mjtState.mjSTATE_WARMSTART


def record(cfg, gen, envs: int, steps: int, std: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(shared state before, per-substep PD targets) of every control step of a noisy training
    rollout."""
    env = G1Env(cfg, gen, Variant("run"), envs, seed=0, nthread=1)
    noise = torch.Generator().manual_seed(0)
    raw: list[tuple[np.ndarray, np.ndarray]] = []
    for t in range(20 + steps):
        if t == 20:  # past the spawn: some robots have fallen and been reset, as in training
            env.physics.recorder = raw
        env.step(std * torch.randn((envs, 29), generator=noise))
    model, joints = env.physics.sim.model, env.physics.sim.num_joints
    env.close()
    d = mujoco.MjData(model)
    work = []
    for state, control in raw:
        shared = np.empty((len(state), mujoco.mj_stateSize(model, _SHARED)))
        for i, row in enumerate(state):
            mujoco.mj_setState(model, d, row, mujoco.mjtState.mjSTATE_INTEGRATION)
            mujoco.mj_getState(model, d, shared[i], _SHARED)
        work.append((shared, control[:, :, :joints]))
    return work


def step_cost(model: mujoco.MjModel, work) -> tuple[float, float, float]:
    """(seconds per mj_step, mean contacts, mean constraint rows) over the recorded states."""
    d = mujoco.MjData(model)
    elapsed, steps, contacts, rows = 0.0, 0, 0, 0
    for state, control in work:
        for i in range(len(state)):
            mujoco.mj_setState(model, d, state[i], _SHARED)
            d.ctrl[:] = 0.0
            start = time.perf_counter()
            for k in range(control.shape[1]):
                d.ctrl[: control.shape[2]] = control[i, k]
                mujoco.mj_step(model, d)
            elapsed += time.perf_counter() - start
            steps += control.shape[1]
            contacts += d.ncon
            rows += d.nefc
    n = sum(len(s) for s, _ in work)
    return elapsed / steps, contacts / n, rows / n


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checkpoint", type=Path, help="a generator.pt (default: random weights)")
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--steps", type=int, default=100, help="control steps recorded")
    ap.add_argument("--std", type=float, default=0.3, help="exploration std per action unit")
    ap.add_argument("--reps", type=int, default=5, help="interleaved timing passes")
    ap.add_argument("--set", action="append", default=[], help="simulator override")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    first = next(iter(MODELS))
    base = load_sim_config([*args.set, *MODELS[first]])
    if args.checkpoint:
        gen = load_generator(args.checkpoint)
    else:
        gen = random_generator(*command_box(base.sim["commands"]))
    work = record(base, gen, args.envs, args.steps, args.std)
    models = {
        name: build_sim_model(load_sim_config([*args.set, *ov])).model
        for name, ov in MODELS.items()
    }
    times: dict[str, list[float]] = {name: [] for name in models}
    counts: dict[str, tuple[float, float]] = {}
    for rep in range(args.reps):
        names = list(models) if rep % 2 == 0 else list(reversed(models))
        for name in names:
            seconds, contacts, rows = step_cost(models[name], work)
            times[name].append(seconds)
            counts[name] = (contacts, rows)
    best = {name: min(t) for name, t in times.items()}
    result = {
        "envs": args.envs,
        "control_steps": args.steps,
        "exploration_std": args.std,
        "reps": args.reps,
        "states_from": first,
        "models": {
            name: {
                "us_per_mj_step": best[name] * 1e6,
                "ratio": best[name] / best[first],
                "passes_us": [round(t * 1e6, 2) for t in times[name]],
                "contacts": counts[name][0],
                "constraint_rows": counts[name][1],
            }
            for name in models
        },
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "mujoco": mujoco.__version__,
        },
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return result


if __name__ == "__main__":
    main()
