"""The throughput benchmark at a tiny size, with and without a generator file, so it cannot rot
unnoticed: every number it reports is there and is a ratio of two rates measured in the run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "env.py"


def _script():
    spec = importlib.util.spec_from_file_location("bench_env", SCRIPT)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TINY = [
    "--envs", "4", "--steps", "3", "--threads", "2", "--ppo-iterations", "3",
    "--policy-set", "runner.num_steps_per_env=4",
    "--policy-set", "actor.rnn_hidden_dim=16", "--policy-set", "critic.rnn_hidden_dim=16",
]  # fmt: skip


@pytest.mark.parametrize("with_checkpoint", [False, True])
def test_env_benchmark_reports_ppo_against_raw_physics(tmp_path, tiny_generator, with_checkpoint):
    args = [*TINY, "--json", str(tmp_path / "out.json")]
    if with_checkpoint:
        path = tmp_path / "generator.pt"
        tiny_generator.save(path)
        args += ["--checkpoint", str(path)]
    result = _script().main(args)
    env, ppo = result["env"], result["ppo"]
    for rate in ("env_steps_per_s", "raw_control_steps_per_s", "raw_loop_control_steps_per_s"):
        assert env[rate] > 0
    limit = max(env["raw_control_steps_per_s"], env["raw_loop_control_steps_per_s"])
    assert env["ratio_env_to_raw"] == pytest.approx(env["env_steps_per_s"] / limit)
    assert ppo["iterations_timed"] == 2 and ppo["num_envs"] == 4
    assert 0 < ppo["ratio_ppo_to_raw"] < 1.5
    assert ppo["steps_per_hour"] == pytest.approx(3600 * ppo["samples_per_s"])
    shares = ppo["breakdown_share"]
    assert set(shares) == {"physics", "env_other", "policy_and_storage", "update"}
    assert all(v >= 0 for v in shares.values()) and sum(shares.values()) == pytest.approx(1, 0.01)
    assert (tmp_path / "out.json").is_file()


def test_contact_benchmark_compares_the_models_on_the_same_states(tmp_path, tiny_generator):
    spec = importlib.util.spec_from_file_location("bench_contacts", SCRIPT.with_name("contacts.py"))
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    path = tmp_path / "generator.pt"
    tiny_generator.save(path)
    result = module.main(["--checkpoint", str(path), "--envs", "2", "--steps", "3", "--reps", "2"])
    models = result["models"]
    assert set(models) == {"capsules", "points", "points, feet-only floor"}
    assert models["capsules"]["ratio"] == 1.0
    for m in models.values():
        assert m["us_per_mj_step"] > 0 and len(m["passes_us"]) == 2
    # standing on flat soles: two contacts per capsule against one per point
    assert models["points"]["contacts"] < models["capsules"]["contacts"]
