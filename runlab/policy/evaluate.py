"""Evaluate trained policy variants: fixed command schedules, randomisation off and on, the
docs/metrics.md metrics, and every episode logged to MCAP."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.progress import Progress

from runlab.models.checkpoint import Generator
from runlab.models.metrics import block_halves, fd_with_floor
from runlab.policy.checkpoint import load_actor_state
from runlab.policy.config import PolicyConfig
from runlab.policy.metrics import rollout_frames, survival, tracking_errors, velocity_errors
from runlab.policy.rollout import Episodes, policy_act_fn, run_episodes
from runlab.policy.schedules import eval_schedules, table_schedule
from runlab.sim.config import SimConfig
from runlab.sim.env import G1Env
from runlab.sim.model import SimModel


def load_actor(checkpoint: Path, env: G1Env, pcfg: PolicyConfig) -> torch.nn.Module:
    """Rebuild the rsl_rl actor exactly as the runner does and load its trained weights."""
    from rsl_rl.utils import resolve_class

    cls, kwargs = resolve_class(pcfg.raw["actor"])
    groups = {k: list(v) for k, v in pcfg.raw["runner"]["obs_groups"].items()}
    actor = cls(env.get_observations(), groups, "actor", env.num_actions, **kwargs)
    actor.load_state_dict(load_actor_state(checkpoint)["actor_state_dict"])
    return actor.eval()


def reference_halves(gen: Generator, test_motion: list[np.ndarray], drop: int, fps: float):
    """The test frames, z-scored as the CMG's evaluation does, split in alternating 1 s blocks."""
    frames = np.concatenate([m[drop:] for m in test_motion])
    halves = np.concatenate([block_halves(len(m) - drop, int(fps)) for m in test_motion])
    z = gen.normalizer.motion_np(frames)
    return z[halves == 0], z[halves == 1]


def evaluate_variant(
    variant_name: str,
    checkpoint: Path,
    pcfg: PolicyConfig,
    sim_cfg: SimConfig,
    sim: SimModel,
    gen: Generator,
    ref_halves: tuple[np.ndarray, np.ndarray],
    out: Path | None,
    progress: Progress | None = None,
    meta: dict[str, Any] | None = None,
) -> dict[str, Any]:
    ecfg = pcfg.eval
    variant = pcfg.variant(variant_name)
    steps = round(float(ecfg["episode_s"]) / sim_cfg.control_dt)
    scheds = eval_schedules(ecfg, steps)
    reps = int(ecfg["episodes_per_schedule"])
    names = [n for n in scheds for _ in range(reps)]
    table = np.stack([scheds[n] for n in names])
    results: dict[str, Any] = {"variant": variant_name, "settings": {}}
    for dr in ecfg["randomization"]:
        cfg = sim_cfg.with_overrides([f"randomization.enabled={'true' if dr else 'false'}"])
        seed = 10_000 + (1 if dr else 0)
        env = G1Env(cfg, gen, variant, len(names), seed=seed, nthread=pcfg.env["threads"], sim=sim)
        env.set_command_schedule(table_schedule(table))
        try:
            actor = load_actor(checkpoint, env, pcfg)
            label = f"eval {variant_name} (randomisation {'on' if dr else 'off'})"
            ep = run_episodes(
                env,
                policy_act_fn(actor),
                steps,
                keep_observations=out is not None,
                progress=progress,
                label=label,
            )
        finally:
            env.close()
        key = "randomization_on" if dr else "randomization_off"
        results["settings"][key] = setting_metrics(ep, names, ecfg, gen, ref_halves)
        if out is not None and ecfg.get("log_mcap", True):
            episode_meta = {**(meta or {}), "variant": variant_name, "randomization": dr}
            files = log_episodes(ep, names, out / "mcap" / key, sim.g1.joint_names, episode_meta)
            results["settings"][key]["mcap"] = [str(f) for f in files]
        if out is not None:
            np.savez_compressed(
                out / f"ramp_{key}.npz",
                **{k: ep.arrays[k][names.index("ramp")] for k in ("command", "velocity")},
                valid=ep.valid[names.index("ramp")],
                planned=table[names.index("ramp")],
            )
    return results


def setting_metrics(
    ep: Episodes, names: list[str], ecfg: dict[str, Any], gen: Generator, ref_halves
) -> dict[str, Any]:
    frames = rollout_frames(ep, drop_s=0.5)
    fd = None
    if len(frames) >= 2:
        z = gen.normalizer.motion_np(frames)
        fd = fd_with_floor(z, ref_halves[0], ref_halves[1], int(ecfg["fd_samples"])).as_dict()
    per_schedule = {}
    for name in dict.fromkeys(names):
        idx = np.array([i for i, n in enumerate(names) if n == name])
        sub = Episodes(
            ep.valid[idx], ep.fell[idx], {k: v[idx] for k, v in ep.arrays.items()}, {}, ep.fps
        )
        per_schedule[name] = {
            **survival(sub),
            **tracking_errors(sub),
            "E_vel": velocity_errors(sub, float(ecfg["skip_s"]), ecfg["speed_bins"])["E_vel"],
        }
    vel = velocity_errors(ep, float(ecfg["skip_s"]), ecfg["speed_bins"])
    return {
        **survival(ep),
        **tracking_errors(ep),
        "E_vel": vel["E_vel"],
        "E_vel_per_speed_bin": vel["per_speed_bin"],
        "FD_frame": fd,
        "mean_return": float(ep.returns().mean()),
        "reward_terms_per_s": {
            k: float((v * ep.valid).sum() / max(1, ep.valid.sum()) * ep.fps)
            for k, v in ep.terms.items()
        },
        "per_schedule": per_schedule,
    }


def log_episodes(
    ep: Episodes, names: list[str], folder: Path, joint_names, meta: dict[str, Any]
) -> list[Path]:
    from runlab.sim.episode import EpisodeLog
    from runlab.sim.mcap_log import write_episode

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    counter: dict[str, int] = {}
    for i, name in enumerate(names):
        k = counter[name] = counter.get(name, -1) + 1
        t = int(ep.valid[i].sum())
        a = {key: v[i, :t] for key, v in ep.arrays.items()}
        done = np.zeros(t, dtype=bool)
        if t:
            done[-1] = True
        log = EpisodeLog(
            name=f"{meta.get('variant')}_{name}_{k}",
            fps=ep.fps,
            joint_names=tuple(joint_names),
            time=np.arange(1, t + 1) / ep.fps,
            qpos=a["qpos"],
            qvel=a["qvel"],
            joint_torque=a["joint_torque"],
            q_ref=a["q_ref"],
            qd_ref=a["qd_ref"],
            command=a["command"],
            velocity=a["velocity"],
            actor_obs=a["actor_obs"],
            critic_obs=a["critic_obs"],
            action=a["action"],
            joint_target=a["joint_target"],
            reward=a["reward"],
            reward_terms={key: v[i, :t] for key, v in ep.terms.items()},
            done=done,
            fell=bool(ep.fell[i]),
            meta={
                **{k2: v for k2, v in meta.items() if v is not None},
                "schedule": name,
                "episode": k,
            },
        )
        path = folder / f"{name}-{k}.mcap"
        write_episode(path, log)
        files.append(path)
    return files
