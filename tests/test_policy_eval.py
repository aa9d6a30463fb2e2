"""eval-policy on a tiny trained policy: metrics against an independent computation from the MCAP
files, one file per episode, the report; and the sim2sim ONNX player against the environment."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from runlab.models.metrics import frechet_distance
from runlab.policy.config import load_policy_config
from runlab.policy.eval_stage import markdown_report
from runlab.policy.evaluate import evaluate_variant, reference_halves
from runlab.policy.train import train_variant
from runlab.sim.config import load_sim_config
from runlab.sim.mcap_log import read_episode

TINY = [
    "env.num_envs=4",
    "env.threads=1",
    "runner.num_steps_per_env=4",
    "train.iterations=1",
    "train.baseline_episodes=2",
    "train.baseline_episode_s=0.2",
    "actor.rnn_hidden_dim=16",
    "critic.rnn_hidden_dim=16",
    "actor.hidden_dims=[16]",
    "critic.hidden_dims=[16]",
    "eval.episode_s=0.6",
    "eval.speeds=[0.0, 1.0]",
    "eval.episodes_per_schedule=1",
    "eval.fd_samples=50",
    "eval.skip_s=0.2",
]


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory, tiny_generator, sim_model):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("policy")
    pcfg = load_policy_config(overrides=TINY)
    sim_cfg = load_sim_config()
    train_variant(pcfg, sim_cfg, tiny_generator, "run", root / "train" / "run", sim=sim_model)
    rng = np.random.default_rng(0)
    norm = tiny_generator.normalizer
    z = torch.as_tensor(rng.normal(size=(120, 58)), dtype=torch.float32)
    test_motion = [norm.motion_inv(z).double().numpy()]
    halves = reference_halves(tiny_generator, test_motion, drop=25, fps=50.0)
    out = root / "eval" / "run"
    out.mkdir(parents=True)
    res = evaluate_variant(
        "run",
        root / "train" / "run" / "checkpoints" / "last.pt",
        pcfg,
        sim_cfg,
        sim_model,
        tiny_generator,
        halves,
        out,
        meta={"seed": 0},
    )
    return res, out, halves


def test_every_episode_is_logged_and_metrics_match_the_logs(evaluated, tiny_generator):
    res, _, halves = evaluated
    off = res["settings"]["randomization_off"]
    files = off["mcap"]
    assert len(files) == off["episodes"] == 4  # 2 speeds + ramp + turn, 1 episode each
    assert len(res["settings"]["randomization_on"]["mcap"]) == 4
    eps = [read_episode(f) for f in files]
    q = np.concatenate([e.qpos[:, 7:] for e in eps])
    q_ref = np.concatenate([e.q_ref for e in eps])
    assert off["E_qpos"] == pytest.approx(np.abs(q - q_ref).mean(), rel=1e-5)
    fell = [e.fell for e in eps]
    assert off["survival"] == pytest.approx(1.0 - np.mean(fell))
    vel = np.concatenate([e.velocity[10:, :2] - e.command[10:, :2] for e in eps])
    assert off["E_vel"] == pytest.approx(np.linalg.norm(vel, axis=1).mean(), rel=1e-5)
    # FD of the rollout frames, recomputed from the logs at the reported N
    frames = np.concatenate([np.c_[e.qpos[25:, 7:], e.qvel[25:, 6:]] for e in eps])
    z = tiny_generator.normalizer.motion_np(frames)
    assert off["FD_frame"]["n"] == min(50, len(z), len(halves[0]), len(halves[1]))
    assert np.isfinite(frechet_distance(z, halves[0]))
    assert eps[0].meta["variant"] == "run" and "schedule" in eps[0].meta


def test_report_lists_every_variant_setting_with_episode_counts(evaluated):
    res, _, _ = evaluated
    md = markdown_report(
        {"run": res},
        {
            "policy_run": "x",
            "generator": "g",
            "store_version": 1,
            "policy_seed": 0,
            "cmg_seed": 0,
            "train": {"run": {"env_steps": 16, "wall_s": 1.0}},
        },
    )
    rows = [line for line in md.splitlines() if line.startswith(("| run | off |", "| run | on |"))]
    assert len(rows) == 2 and "| off | 4 |" in rows[0] and "| on | 4 |" in rows[1]


@pytest.mark.parametrize("prior_gain", [0.0, 0.6])
def test_sim2sim_player_with_onnx_matches_the_environment(
    evaluated, tiny_generator, sim_model, tmp_path, prior_gain
):
    """Also with the prior conditioned on the measured speed: the player's filter and blend are
    the environment's."""
    import dataclasses

    from runlab.models.export import export_onnx
    from runlab.policy.evaluate import load_actor
    from runlab.policy.player import play
    from runlab.policy.rollout import policy_act_fn, run_episodes
    from runlab.sim.env import G1Env
    from runlab.sim.prior_command import PriorSpeedFeedback

    _, out, _ = evaluated
    train = out.parent.parent / "train" / "run"
    tiny_generator.save(tmp_path / "gen.pt")
    export_onnx(tmp_path / "gen.pt", tmp_path / "cmg.onnx")
    cfg = load_sim_config(["randomization.enabled=false"])
    pcfg = load_policy_config(overrides=TINY)
    steps = 15
    command = np.array([0.8, 0.0, 0.2])
    variant = dataclasses.replace(pcfg.variant("run"), prior_speed_feedback=prior_gain)
    env = G1Env(cfg, tiny_generator, variant, 1, seed=0, nthread=1, sim=sim_model)
    env.set_command_schedule(lambda s: torch.as_tensor(command, dtype=torch.float32)[None])
    actor = load_actor(train / "checkpoints" / "last.pt", env, pcfg)
    ep = run_episodes(env, policy_act_fn(actor), steps)
    env.close()
    res = play(
        sim_model,
        cfg,
        train / "policy.onnx",
        tmp_path / "cmg.onnx",
        tiny_generator.standing.numpy().astype(np.float64),
        np.repeat(command[None], steps, 0),
        prior_feedback=PriorSpeedFeedback(prior_gain),
    )
    n = min(res.steps, int(ep.valid[0].sum()))
    assert n >= 10
    np.testing.assert_allclose(res.joint_target[:n], ep.arrays["joint_target"][0, :n], atol=2e-4)
    np.testing.assert_allclose(res.qpos[:n], ep.arrays["qpos"][0, :n], atol=2e-3)
