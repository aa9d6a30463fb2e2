"""rsl_rl PPO on the G1 environment: exact resume, weights-only checkpoints, ONNX export, and the
untrained/trained check plumbing, at a tiny scale."""

from __future__ import annotations

import itertools
import json

import pytest
import torch

from runlab.policy.checkpoint import load_checkpoint
from runlab.policy.config import load_policy_config
from runlab.policy.train import train_variant
from runlab.sim.config import load_sim_config

TINY = [
    "env.num_envs=4",
    "env.threads=1",
    "runner.num_steps_per_env=4",
    "train.save_interval=1",
    "train.baseline_episodes=2",
    "train.baseline_episode_s=0.2",
    "actor.rnn_hidden_dim=16",
    "critic.rnn_hidden_dim=16",
    "actor.hidden_dims=[16]",
    "critic.hidden_dims=[16]",
    "algorithm.num_mini_batches=2",
]


# The feed-forward critic: the recurrent keys still in [critic] must not reach rsl_rl's MLPModel.
MLP_CRITIC = ["critic.class_name=MLPModel", "algorithm.num_learning_epochs=1"]


def _train(tmp, name, iterations, gen, sim, resume=False, extra=()):
    pcfg = load_policy_config(overrides=[*TINY, *extra, f"train.iterations={iterations}"])
    return train_variant(pcfg, load_sim_config(), gen, "run", tmp / name, resume=resume, sim=sim)


@pytest.mark.parametrize("critic", [(), MLP_CRITIC], ids=["lstm_critic", "mlp_critic"])
def test_resume_takes_the_same_next_step(tmp_path, tiny_generator, sim_model, critic):
    torch.set_num_threads(1)
    straight = _train(tmp_path, "straight", 3, tiny_generator, sim_model, extra=critic)
    _train(tmp_path, "split", 2, tiny_generator, sim_model, extra=critic)
    resumed = _train(tmp_path, "split", 3, tiny_generator, sim_model, resume=True, extra=critic)
    a = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")
    b = load_checkpoint(tmp_path / "split" / "checkpoints" / "last.pt")
    assert a["iter"] == b["iter"] == 2
    assert (a["critic_hidden"] is None) == bool(critic)  # a feed-forward critic has no state
    for part in ("actor_state_dict", "critic_state_dict"):
        for key, value in a[part].items():
            torch.testing.assert_close(b[part][key], value, rtol=0, atol=0, msg=key)
    torch.testing.assert_close(b["env"]["physics"], a["env"]["physics"], rtol=0, atol=0)
    hist = json.loads((tmp_path / "split" / "history.json").read_text())["history"]
    assert [h["iteration"] for h in hist] == [0, 1, 2]
    assert resumed["untrained"] == straight["untrained"]


def test_checkpoints_load_weights_only_and_onnx_matches(tmp_path, tiny_generator, sim_model):
    result = _train(tmp_path, "one", 1, tiny_generator, sim_model)
    ckpt = tmp_path / "one" / "checkpoints" / "last.pt"
    payload = torch.load(ckpt, weights_only=True)  # raises if anything but tensors/plain data
    assert payload["format"] == "runlab.policy/1"
    assert result["onnx"]["max_abs_diff"] < 1e-5
    for key in ("mean_return", "survival", "mean_length_s"):
        assert key in result["untrained"] and key in result["trained"]
    episodes = result["trained"]["episodes_by_command"]
    assert len(episodes) == result["trained"]["episodes"]
    assert episodes[0]["vx"] == 0.0 and episodes[-1]["vx"] == 2.5  # the check's speed sweep
    fell = [e["fell"] for e in episodes]
    assert result["trained"]["survival"] == 1.0 - sum(fell) / len(fell)
    mean_length = sum(e["length_s"] for e in episodes) / len(episodes)
    assert abs(mean_length - result["trained"]["mean_length_s"]) < 0.01
    rsl = sorted((tmp_path / "one" / "tensorboard").glob("model_*.pt"))
    assert rsl and "actor_state_dict" in torch.load(rsl[-1], weights_only=True)


def test_unknown_variant_is_a_clear_error():
    from runlab.config import ConfigError

    with pytest.raises(ConfigError, match="unknown policy variant 'nope'"):
        load_policy_config(overrides=['run_variants=["nope"]'])


def _assisted(tmp, name, iterations, gen, sim, sim_overrides, resume=False):
    pcfg = load_policy_config(overrides=[*TINY, f"train.iterations={iterations}"])
    cfg = load_sim_config(["sim.assist.enabled=true", *sim_overrides])
    train_variant(pcfg, cfg, gen, "run", tmp / name, resume=resume, sim=sim)
    hist = json.loads((tmp / name / "history.json").read_text())["history"]
    return [h["assist_scale"] for h in hist]


def test_the_trainer_fades_the_assist_on_its_schedule(tmp_path, tiny_generator, sim_model):
    torch.set_num_threads(1)
    fade = ["sim.assist.fade_start=0.2", "sim.assist.fade_end=0.6"]
    scales = _assisted(tmp_path, "fade", 5, tiny_generator, sim_model, fade)
    assert scales == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0])  # iteration / 5 against the fade


def test_the_adaptive_assist_resumes_where_it_stopped(tmp_path, tiny_generator, sim_model):
    # Curriculum off, so the assist adapts from the first iteration: it starts at full scale,
    # moves in steps of 0.05, and a resumed run continues with the scale it had.
    torch.set_num_threads(1)
    adaptive = ["sim.assist.adaptive=true", "sim.commands.curriculum.enabled=false"]
    straight = _assisted(tmp_path, "straight", 3, tiny_generator, sim_model, adaptive)
    _assisted(tmp_path, "split", 2, tiny_generator, sim_model, adaptive)
    resumed = _assisted(tmp_path, "split", 3, tiny_generator, sim_model, adaptive, resume=True)
    assert straight[0] == 1.0 and resumed == straight
    steps = [round(abs(b - a) / 0.05, 6) for a, b in itertools.pairwise(straight)]
    assert all(s in (0.0, 1.0) for s in steps)
    a = load_checkpoint(tmp_path / "straight" / "checkpoints" / "last.pt")
    b = load_checkpoint(tmp_path / "split" / "checkpoints" / "last.pt")
    torch.testing.assert_close(b["env"]["physics"], a["env"]["physics"], rtol=0, atol=0)
