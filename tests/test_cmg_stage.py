"""train-cmg and eval-cmg end to end on a small synthetic store, plus config validation."""

from __future__ import annotations

import json

import pytest

from runlab.config import ConfigError
from runlab.models.config import config_from_raw, load_cmg_config
from runlab.stages import StageContext

FAST = [
    "model.hidden=16", "model.experts=2", "model.gate_hidden=8", "baseline.hidden=16",
    "baseline.latent=4", "train.epochs=2", "train.iterations_per_epoch=3", "train.batch_size=16",
    "train.rollout=3", "train.val_windows=16", "train.schedule.teacher_epochs=1",
    "train.schedule.ramp_epochs=1", "eval.stability_s=16", "eval.drift_early_s=[2.0, 6.0]",
    "eval.drift_late_s=[10.0, 16.0]", "eval.ramp_s=4", "eval.grid_vx=[0.0, 1.0, 2.0, 2.5]",
    "eval.grid_vy=[0.0]", "eval.grid_wz=[0.0]", "eval.horizons=[1, 10]",
]  # fmt: skip


def test_both_configs_load_and_unknown_keys_are_refused():
    for name in ("cmg.toml", "cmg_large.toml"):
        cfg = load_cmg_config(name)
        assert len(cfg.seeds) >= 3 and cfg.model.layers == 3
    with pytest.raises(ConfigError, match="unknown keys"):
        config_from_raw({"model": {"hiden": 3}})
    with pytest.raises(ConfigError, match=r"train\.lr=fast: expected a number"):
        load_cmg_config("cmg.toml", ["train.lr=fast"])


@pytest.mark.slow
def test_train_and_eval_stages_end_to_end(tmp_path):
    from runlab.models import eval_cmg_stage, train_cmg_stage
    from runlab.models.synthetic import synthetic_clips, write_store
    from runlab.robot import load_g1

    write_store(
        tmp_path / "store", synthetic_clips(30, duration=8.0, joint_names=load_g1().joint_names)
    )
    opts = {"set": FAST, "seeds": "0,1,2"}
    ctx = StageContext(tmp_path, opts)
    summary = train_cmg_stage.run(ctx)
    assert summary["store_version"] == 0 and len(summary["generators"]) == 6
    assert summary["onnx"]["max_abs_diff"] < 1e-4
    run = json.loads((tmp_path / "runs/train-cmg" / summary["run"] / "run.json").read_text())
    assert run["store_version"] == 0 and run["split"]["test"]["clips"] > 0
    (tmp_path / "summaries").mkdir()
    (tmp_path / "summaries/train-cmg.json").write_text(json.dumps(summary))
    train_cmg_stage.render(summary)
    result = eval_cmg_stage.run(StageContext(tmp_path, {}))
    eval_cmg_stage.render(result)
    out = tmp_path / "runs/eval-cmg" / summary["run"]
    report = (out / "report.md").read_text()
    assert "FD_frame floor" in report and "| cmg | baseline |" in report.replace("metric | ", "")
    metrics = json.loads((out / "metrics.json").read_text())
    assert "## Command grid (fixed)" in report and "cells have training data" in report
    cov = metrics["grid_coverage"]
    assert cov["cells"] == len(cov["vx"]) * len(cov["vy"]) * len(cov["wz"])
    assert metrics["generators"]["cmg"]["seeds"] == [0, 1, 2]
    assert metrics["generators"]["cmg"]["per_seed"][0]["fd_frame"]["n"] > 0
    for png in result["plots"].values():
        assert (out / "plots").exists() and png.endswith(".png")
