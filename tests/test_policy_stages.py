"""train-policy and eval-policy as stages, on a synthetic store and an untrained CMG run: the
summaries, the run folders, the report, the plots and the MCAP episodes they promise."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from runlab.stages import StageContext, write_summary

TINY = [
    "env.num_envs=2", "env.threads=1", "runner.num_steps_per_env=4", "train.iterations=1",
    "train.baseline_episodes=2", "train.baseline_episode_s=0.1", "actor.rnn_hidden_dim=8",
    "critic.rnn_hidden_dim=8", "actor.hidden_dims=[8]", "critic.hidden_dims=[8]",
    "eval.episode_s=0.2", "eval.speeds=[1.0]", "eval.episodes_per_schedule=1",
    "eval.fd_samples=20", "eval.skip_s=0.1", "algorithm.num_mini_batches=2",
]  # fmt: skip


@pytest.fixture(scope="module")
def data_root(tmp_path_factory, tiny_generator) -> Path:
    from runlab.models.synthetic import synthetic_clips, write_store
    from runlab.robot import load_g1

    root = tmp_path_factory.mktemp("policy_stages")
    write_store(
        root / "store", synthetic_clips(30, duration=4.0, joint_names=load_g1().joint_names)
    )
    run = root / "runs" / "train-cmg" / "tiny"
    tiny_generator.save(run / "cmg" / "seed0" / "generator.pt")
    (run / "run.json").write_text(json.dumps({"stage": "train-cmg", "store_version": 0}))
    ctx = StageContext(root)
    write_summary(ctx, "train-cmg", {"run_dir": str(run), "store_version": 0})
    return root


def _stage(name: str, root: Path, **options):
    from runlab.stage_registry import get_stage

    ctx = StageContext(root, options)
    stage = get_stage(name)
    summary = stage.run(ctx)
    write_summary(ctx, name, summary)
    stage.render(summary)  # the one-screen summary must render from what the stage returned
    return summary


def test_train_then_eval_policy_stages(data_root):
    train = _stage("train-policy", data_root, set=TINY, variants="run,no_cmg")
    assert [v["variant"] for v in train["variants"]] == ["run", "no_cmg"]
    run_dir = Path(train["run_dir"])
    for variant in ("run", "no_cmg"):
        for name in ("checkpoints/last.pt", "policy.onnx", "history.json", "result.json"):
            assert (run_dir / variant / name).is_file(), (variant, name)
    info = json.loads((run_dir / "run.json").read_text())
    assert {"git_commit", "runlab_version", "generator", "policy_config"} <= set(info)

    ev = _stage("eval-policy", data_root)
    out = Path(ev["run_dir"])
    rows = {(r["variant"], r["randomization"]) for r in ev["table"]}
    assert rows == {("run", False), ("run", True), ("no_cmg", False), ("no_cmg", True)}
    assert ev["mcap_files"] == 2 * 2 * 3  # variants × settings × (1 speed + ramp + turn)
    for fig in ev["figures"]:
        assert Path(fig).stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "| run | off |" in report and "| no_cmg | on |" in report
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["results"]["no_cmg"]["settings"]["randomization_off"]["E_qpos"] > 0
