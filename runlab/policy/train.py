"""Train one policy variant with rsl_rl's ``OnPolicyRunner`` on the batched G1 environment.

Around the standard runner: an untrained-vs-trained check on fixed commands (so "it learned" is a
measured statement), full checkpoints with exact resume, a JSON training history (reward and
episode length against environment steps and wall-clock time), and the ONNX export.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.progress import Progress

from runlab.models.checkpoint import Generator
from runlab.policy.checkpoint import load_checkpoint, restore, save_checkpoint
from runlab.policy.config import PolicyConfig
from runlab.policy.export import export_policy
from runlab.policy.progress import training_status
from runlab.policy.rollout import policy_act_fn, run_episodes
from runlab.sim.config import SimConfig
from runlab.sim.env import G1Env
from runlab.sim.model import SimModel, build_sim_model
from runlab.threads import resolve_threads


def check_schedule(n: int, vx_max: float = 2.5):
    """Fixed commands for the untrained/trained check: speeds across the range, some turning."""
    vx = torch.linspace(0.0, vx_max, n)
    wz = torch.tensor([0.0, 0.3, 0.0, -0.3]).repeat((n + 3) // 4)[:n]
    table = torch.stack([vx, torch.zeros(n), wz], -1)
    return lambda steps: table


def quick_check(
    policy,
    sim_cfg: SimConfig,
    sim: SimModel,
    gen: Generator | None,
    variant,
    pcfg: PolicyConfig,
    progress: Progress | None,
    label: str,
) -> dict[str, Any]:
    """Mean episode return, length and survival of ``policy`` with randomisation off."""
    t = pcfg.train
    n = int(t["baseline_episodes"])
    cfg = sim_cfg.with_overrides(["randomization.enabled=false"])
    env = G1Env(cfg, gen, variant, n, seed=1234, nthread=pcfg.env["threads"], sim=sim)
    env.set_command_schedule(check_schedule(n))
    steps = round(float(t["baseline_episode_s"]) / env.control_dt)
    try:
        ep = run_episodes(env, policy_act_fn(policy), steps, progress=progress, label=label)
    finally:
        env.close()
        policy.reset()  # the check's batch size must not leak into training's recurrent state
    seconds = ep.lengths / ep.fps
    command = ep.arrays["command"][:, 0]
    return {
        "episodes": n,
        "episode_s": steps / ep.fps,
        "mean_return": float(ep.returns().mean()),
        "mean_reward_per_step": float(ep.returns().sum() / max(1, ep.lengths.sum())),
        "mean_length_s": float(seconds.mean()),
        "survival": float(1.0 - ep.fell.mean()),
        # Per episode, so that "survival 1/16" reads as "stands at 0 m/s, falls at every speed".
        "episodes_by_command": [
            {
                "vx": round(float(c[0]), 3),
                "wz": round(float(c[2]), 3),
                "length_s": round(float(s), 2),
                "fell": bool(f),
            }
            for c, s, f in zip(command, seconds, ep.fell, strict=True)
        ],
    }


class WallTimeReached(Exception):
    """Raised from the iteration callback when ``train.max_wall_s`` is spent (checkpoint saved)."""


def train_variant(
    pcfg: PolicyConfig,
    sim_cfg: SimConfig,
    gen: Generator | None,
    variant_name: str,
    out: Path,
    resume: bool = False,
    progress: Progress | None = None,
    sim: SimModel | None = None,
    on_iteration: Callable[[Any, int, dict, dict], None] | None = None,
) -> dict[str, Any]:
    """Train (or resume) one variant; ``on_iteration(runner, it, loss, stats)`` is called after
    each iteration's own bookkeeping (benchmarks time and replay iterations through it)."""
    from rsl_rl.runners import OnPolicyRunner

    variant = pcfg.variant(variant_name)
    envc, t = pcfg.env, pcfg.train
    seed = int(pcfg.raw["seed"])
    torch.manual_seed(seed)
    np.random.seed(seed)
    sim = sim or build_sim_model(sim_cfg)
    env = G1Env(
        sim_cfg,
        gen,
        variant,
        int(envc["num_envs"]),
        seed=seed,
        backend=envc["backend"],
        nthread=envc["threads"],
        device=envc["device"],
        sim=sim,
    )
    out.mkdir(parents=True, exist_ok=True)
    ckpt = out / "checkpoints" / "last.pt"
    history_path = out / "history.json"
    log = (out / "rsl_rl.log").open("a")
    try:
        with contextlib.redirect_stdout(log):
            runner = OnPolicyRunner(
                env,
                pcfg.runner_cfg(variant_name),
                log_dir=str(out / "tensorboard"),
                device=envc["device"],
            )
        state: dict[str, Any] = {"history": [], "untrained": None, "wall_s": 0.0}

        def check(label: str) -> dict[str, Any]:
            policy = runner.alg.get_policy()
            return quick_check(
                policy, sim_cfg, sim, gen, variant, pcfg, progress, f"{variant_name}: {label} check"
            )

        if resume and ckpt.is_file():
            restore(runner, env, load_checkpoint(ckpt))
            state = json.loads(history_path.read_text())
        else:
            state["untrained"] = check("untrained")
            runner.alg.train_mode()
        done = (
            0
            if runner.current_learning_iteration is None
            else runner.current_learning_iteration + 1
        )
        total = int(t["iterations"])
        task = (
            progress.add_task(f"train {variant_name}", total=total, completed=done)
            if progress
            else None
        )
        samples = int(pcfg.raw["runner"]["num_steps_per_env"]) * env.num_envs
        started = time.perf_counter() - float(state["wall_s"])
        save_every = int(t["save_interval"])
        max_wall = float(t.get("max_wall_s", 0.0) or 0.0)  # 0: train all iterations

        assist = env.assist  # the training assist (scale 0 throughout when it is off)
        if assist.enabled and assist.adaptive:
            env.assist_scale = float(state.get("assist_scale", 1.0))
        else:
            env.assist_scale = assist.scale(done, total)
        seconds_per_iteration = samples * env.control_dt

        def next_assist_scale(it: int, finished: list[dict]) -> float:
            if not (assist.enabled and assist.adaptive):
                return assist.scale(it + 1, total)
            full_box = not env.curriculum.cfg.enabled or env.curriculum.level >= 1.0
            if not full_box:  # the command box widens first, with full help
                return env.assist_scale
            falls = sum(e["fell"] for e in finished)
            return assist.adapted(env.assist_scale, seconds_per_iteration, falls)

        def record_iteration(r, it: int, loss: dict, stats: dict) -> None:
            finished, env.finished = env.finished, []
            applied, env.assist_scale = env.assist_scale, next_assist_scale(it, finished)
            state["assist_scale"] = env.assist_scale
            totals = dict(env.totals)
            env.totals.update(reward=0.0, steps=0)
            wall = time.perf_counter() - started
            state["wall_s"] = wall
            state["history"].append(
                {
                    "iteration": it,
                    "env_steps": (it + 1) * samples,
                    "wall_s": round(wall, 2),
                    "mean_reward_per_step": totals["reward"] / max(1, totals["steps"]),
                    "episodes_finished": len(finished),
                    "mean_episode_return": (
                        float(np.mean([e["return"] for e in finished])) if finished else None
                    ),
                    "mean_episode_length_s": (
                        float(np.mean([e["length"] for e in finished])) * env.control_dt
                        if finished
                        else None
                    ),
                    "command_level": env.curriculum.level,
                    "assist_scale": applied,
                    "fall_fraction": (
                        float(np.mean([e["fell"] for e in finished])) if finished else None
                    ),
                    "loss": {k: float(v) for k, v in loss.items()},
                }
            )
            out_of_time = max_wall > 0 and wall >= max_wall
            if (it + 1) % save_every == 0 or it + 1 == total or out_of_time:
                save_checkpoint(ckpt, r, env, {"variant": variant_name})
                _write_json(history_path, state)
            if progress is not None and task is not None:
                status = training_status(state["history"], seconds_per_iteration)
                progress.update(task, completed=it + 1, status=status)
            if out_of_time:
                raise WallTimeReached(f"{wall:.0f} s")

        runner.iteration_callbacks.append(record_iteration)
        if on_iteration is not None:
            runner.iteration_callbacks.append(on_iteration)
        _split_threads(
            runner,
            resolve_threads(int(t["torch_threads"])),
            resolve_threads(int(envc.get("collect_torch_threads", 1))),
        )
        if total > done:
            try:
                with contextlib.redirect_stdout(log):
                    runner.learn(total - done)
            except WallTimeReached:
                pass
        if state["history"]:  # fewer than planned when the wall-time budget ran out
            total = state["history"][-1]["iteration"] + 1
        trained = check("trained")
        onnx = export_policy(runner, out)
        result = {
            "variant": variant_name,
            "description": variant.description,
            "iterations": total,
            "env_steps": total * samples,
            "wall_s": round(float(state["wall_s"]), 1),
            "samples_per_s": total * samples / max(1e-9, float(state["wall_s"])),
            "untrained": state["untrained"],
            "trained": trained,
            "command_level": env.curriculum.level,  # the curriculum's share of the command box
            "checkpoint": str(ckpt),
            "onnx": onnx,
            "tensorboard": str(out / "tensorboard"),
        }
        _write_json(history_path, state)
        _write_json(out / "result.json", result)
        return result
    finally:
        env.close()
        log.close()


def _split_threads(runner, learn: int, collect: int) -> None:
    """Few torch threads while the physics threads step (idle OpenMP workers spin and steal their
    cores: measured 0.68 → 0.80 of raw physics throughput), all of them for the PPO update."""
    update = runner.alg.update

    def threaded_update():
        torch.set_num_threads(learn)
        try:
            return update()
        finally:
            torch.set_num_threads(collect)

    runner.alg.update = threaded_update
    torch.set_num_threads(collect)


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=float) + "\n")
    tmp.replace(path)
