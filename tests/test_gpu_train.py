"""The GPU training script end to end at a tiny size, on MuJoCo Warp's CPU device: the same code
path a CUDA machine runs, so it works the first time a GPU is there."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("mujoco_warp")

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "gpu_train.py"


def _script():
    spec = importlib.util.spec_from_file_location("gpu_train", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_gpu_script_trains_for_its_wall_time_and_reports(tmp_path, tiny_generator, capsys):
    cmg = tmp_path / "generator.pt"
    tiny_generator.save(cmg)
    out = tmp_path / "run"
    rc = _script().main(
        [
            "--cmg", str(cmg), "--out", str(out), "--minutes", "0.001",
            "--backend", "warp", "--device", "cpu", "--num-envs", "4", "--variants", "run",
            "--set", "runner.num_steps_per_env=4", "--set", "train.baseline_episodes=1",
            "--set", "train.baseline_episode_s=0.2", "--set", "train.iterations=50",
            "--set", "eval.episodes_per_schedule=1",
        ]
    )  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out
    assert "env steps/s" in printed and "survival" in printed
    summary = json.loads((out / "summary.json").read_text())
    (run,) = summary["variants"]
    assert run["iterations"] < 50  # the wall-time budget stopped it
    assert run["env_steps"] == run["iterations"] * 4 * 4
    assert (out / "run" / "checkpoints" / "last.pt").is_file()
    assert (out / "run" / "policy.onnx").is_file()


def test_gpu_script_refuses_a_missing_generator(tmp_path, capsys):
    rc = _script().main(["--cmg", str(tmp_path / "none.pt"), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "none.pt" in capsys.readouterr().err
