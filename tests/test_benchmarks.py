"""Every benchmark script at a tiny size, so none can rot unnoticed: the policy throughput
benchmark with and without a generator file (every number it reports is there and is a ratio of
two rates measured in the run), the contact model comparison, and the CMG latency, store read,
torch thread, retarget and retarget-at-scale scripts run as shipped, in their own process.
(benchmarks/gpu_train.py has its own test, tests/test_gpu_train.py.)"""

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
    cpu = ppo["cpu_share"]
    assert set(cpu) == set(shares) and sum(cpu.values()) == pytest.approx(1, 0.01)
    assert ppo["cores_busy"] > 0 and ppo["ratio_ceiling"] > 0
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
    before, rows = "capsules, frictionloss", "points, frictionloss"
    dampers = "points, friction dampers"
    assert set(models) == {before, rows, dampers, "points, dampers, feet-only floor"}
    assert models[before]["ratio"] == 1.0
    for m in models.values():
        assert m["us_per_mj_step"] > 0 and len(m["passes_us"]) == 2
    # standing on flat soles: two contacts per capsule against one per point
    assert models[rows]["contacts"] < models[before]["contacts"]
    # the same states and contacts, one friction-loss row per dof fewer
    assert models[dampers]["contacts"] == pytest.approx(models[rows]["contacts"], abs=0.5)
    extra = models[rows]["constraint_rows"] - models[dampers]["constraint_rows"]
    assert extra == pytest.approx(29, abs=2)


def _run_script(name: str, args: list[str], tmp_path: Path) -> dict:
    """Run ``benchmarks/<name>.py`` as shipped (its own process and argument parser) with
    ``--json`` and return what it wrote."""
    import json
    import subprocess
    import sys

    out = tmp_path / f"{name}.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT.with_name(f"{name}.py")), *args, "--json", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())


def test_cmg_latency_benchmark_runs_and_compares_with_its_limit(tmp_path):
    result = _run_script("cmg", ["--steps", "5", "--big-batch", "4"], tmp_path)
    for key, row in result["batch1_vs_limit"].items():
        p99 = result[key]["p99_us"]
        assert p99 > 0 and row["p99_over_limit"] == pytest.approx(p99 / result["p99_limit_us"])
    assert result["batch4"]["max_abs_diff"] < 1e-4  # the batched blend is the same model


def test_store_read_benchmark_runs_against_plain_parquet(tmp_path):
    args = ["--clips", "3", "--frames", "50", "--repeat", "1"]
    result = _run_script("store_read", args, tmp_path)
    assert result["rows"] == 150
    assert result["ratio_store_over_plain_speed"] == pytest.approx(
        result["store_rows_per_s"] / result["plain_rows_per_s"]
    )


def test_torch_threads_benchmark_runs(tmp_path):
    args = ["--threads", "1", "--loads", "0", "--reps", "1", "--steps", "1", "--quiet"]
    result = _run_script("torch_threads", args, tmp_path)
    (row,) = result["results"]
    assert row["threads"] == 1 and row["busy_processes"] == 0 and row["median_step_ms"] > 0


def test_retarget_benchmark_runs_against_its_in_run_limit(tmp_path, small_data):
    args = ["--data", str(small_data), "--clips", "1", "--hard-clips", "1", "--reps", "2"]
    result = _run_script("retarget", args, tmp_path)
    for group in ("locomotion", "hard"):
        g = result["groups"][group]
        assert g["clips"] == 1 and g["solves_per_frame"] >= 1
        assert g["ratio_to_limit"] == pytest.approx(
            g["throughput_frames_per_s_per_core"] / g["limit_frames_per_s"]
        )
        assert 0 < g["ratio_to_limit"] < 1  # nothing beats one evaluation per frame
    assert set(result["solver_iteration_ms"]) == {"retargeter", "mink.solve_ik"}
    assert all(t["ok"] for t in result["targets_locomotion"])


def test_retarget_scale_benchmark_runs_one_worker_and_a_pool(tmp_path, small_data):
    result = _run_script("retarget_scale", ["--data", str(small_data), "--clips", "2", "--no-ray"],
                         tmp_path)  # fmt: skip
    assert [r["backend"] for r in result["runs"]] == ["local", "process"]
    assert all(r["failed"] == 0 and r["frames"] > 0 for r in result["runs"])
    assert result["projection_process"]["hours_one_core"] > 0
