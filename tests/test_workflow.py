"""workflow.py: stages as doit tasks — run, skip when up to date, rerun on a config change."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _workflow(*args: str, data: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "RUNLAB_DATA": str(data), "COLUMNS": "120"}
    return subprocess.run(
        [sys.executable, str(REPO / "workflow.py"), *args],
        capture_output=True, text=True, env=env, cwd=data, timeout=600,
    )  # fmt: skip


def test_listing_the_stages():
    out = subprocess.run([sys.executable, str(REPO / "workflow.py")], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0
    for stage in ("fixtures", "retarget"):
        assert f"  {stage}" in out.stdout


def test_fixtures_stage_writes_json_and_skips_when_up_to_date(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    first = _workflow("fixtures", "--small", "--json", str(tmp_path / "out.json"), data=data)
    assert first.returncode == 0, first.stderr
    summary = json.loads((tmp_path / "out.json").read_text())
    assert summary["stage"] == "fixtures"
    clip = summary["clips"][0]
    assert Path(clip["path"]).is_file()
    for key in ("speed_range_m_s", "cadence_spm", "duty_factor", "stance_skate_cm_s"):
        assert key in clip["stats"], key

    second = _workflow("fixtures", "--small", "--json", str(tmp_path / "again.json"), data=data)
    assert second.returncode == 0
    assert "up to date" in second.stdout
    assert json.loads((tmp_path / "again.json").read_text()) == summary


def _one_second_source(tmp_path: Path, small_data: Path) -> tuple[Path, Path]:
    """A source folder with one 1 s AMASS clip, and a data root that has the body models."""
    import numpy as np

    src = tmp_path / "src"
    src.mkdir()
    (clip,) = (small_data / "fixtures").rglob("side_step_left_poses.npz")
    with np.load(clip) as npz:
        arrays = {k: npz[k] for k in npz.files}
    n = int(arrays["mocap_framerate"])  # one second
    np.savez(
        src / "short_poses.npz",
        **{k: v[:n] if k in ("poses", "trans", "dmpls") else v for k, v in arrays.items()},
    )
    data = tmp_path / "data"
    data.mkdir()
    (data / "body_models").symlink_to(small_data / "body_models")
    return src, data


def test_a_config_override_reruns_the_stage(tmp_path, small_data):
    src, data = _one_second_source(tmp_path, small_data)
    args = ("retarget", "--source", str(src))
    first = _workflow(*args, "--set", "ik.posture_cost=0.02", data=data)
    assert first.returncode == 0, first.stderr
    again = _workflow(*args, "--set", "ik.posture_cost=0.02", data=data)
    assert "up to date" in again.stdout
    changed = _workflow(*args, "--set", "ik.posture_cost=0.05", "--json", str(tmp_path / "o.json"),
                        data=data)  # fmt: skip
    assert changed.returncode == 0 and "up to date" not in changed.stdout
    assert json.loads((tmp_path / "o.json").read_text())["counts"]["retargeted"] == 1


def _load_workflow():
    import importlib.util

    spec = importlib.util.spec_from_file_location("runlab_workflow", REPO / "workflow.py")
    workflow = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(workflow)
    return workflow


def test_force_reruns_the_named_stage_but_not_the_ones_it_depends_on(tmp_path, monkeypatch):
    from runlab.stages import Stage, StageContext

    workflow = _load_workflow()
    runs: list[str] = []

    def counting(name: str):
        return lambda ctx: runs.append(name) or {"made": name}

    upstream = Stage("upstream", "makes the input", counting("upstream"))
    downstream = Stage("downstream", "reads it", counting("downstream"), requires=("upstream",))
    monkeypatch.setattr(workflow, "STAGES", (upstream, downstream))
    ctx = StageContext(tmp_path, {})
    assert workflow._run(downstream, ctx, force=False) == 0
    assert workflow._run(downstream, ctx, force=False) == 0  # both up to date
    assert runs == ["upstream", "downstream"]
    assert workflow._run(downstream, ctx, force=True) == 0
    assert runs == ["upstream", "downstream", "downstream"]  # the dependency is not redone


def test_a_failing_stage_exits_non_zero(tmp_path):
    out = _workflow("retarget", "--source", str(tmp_path / "missing"), data=tmp_path)
    assert out.returncode != 0


def test_a_bad_setting_is_one_clear_message_not_a_traceback(tmp_path, small_data):
    src, data = _one_second_source(tmp_path, small_data)
    costs = 'ik.posture_joint_costs={"*_typo*": 1.0}'
    out = _workflow("retarget", "--source", str(src), "--set", costs, data=data)
    assert out.returncode != 0
    text = " ".join((out.stdout + out.stderr).split())  # rich may wrap the line
    assert "retarget: configuration error: [ik.posture_joint_costs] joint pattern" in text
    assert "Traceback" not in text
    assert not (data / "store").exists() or not any((data / "store").rglob("*.parquet"))


def test_resume_does_not_change_a_stages_up_to_date_signature(tmp_path):
    from runlab.stage_registry import STAGES
    from runlab.stages import StageContext

    workflow = _load_workflow()
    stage = next(s for s in STAGES if s.name == "train-cmg")

    def signature(**options):
        task = workflow._task(stage, StageContext(tmp_path, options), {})
        return task["uptodate"][0].config

    plain = signature(resume=False, seeds=None)
    assert signature(resume=True, seeds=None) == plain  # an exact resume makes the same outputs
    assert signature(resume=False, seeds="0") != plain  # a real option still counts


def test_a_given_upstream_run_is_read_as_it_is(tmp_path):
    from runlab.stage_registry import get_stage
    from runlab.stages import StageContext

    run = tmp_path / "runs" / "train-cmg" / "probe"
    run.mkdir(parents=True)
    (run / "run.json").write_text("{}")
    for name, option, upstream in (
        ("eval-cmg", "run", "train-cmg"),
        ("train-policy", "cmg_run", "train-cmg"),
        ("eval-policy", "run", "train-policy"),
    ):
        stage = get_stage(name)
        default = StageContext(tmp_path, {})
        assert stage.required(default) == (upstream,)  # the default run must be up to date
        assert stage.inputs(default) == [default.summary_path(upstream)]
        given = StageContext(tmp_path, {option: str(run)})
        assert stage.required(given) == ()  # a given run is not retrained first
        assert stage.inputs(given) == [run / "run.json"]  # ... but a change to it reruns
    by_name = StageContext(tmp_path, {"run": "probe"})
    assert get_stage("eval-cmg").inputs(by_name) == [run / "run.json"]
    # The evaluations read the config recorded in run.json: cmg.toml / policy.toml are not theirs
    # (editing them retrains; it must not re-evaluate a given, unchanged run); eval-cmg's
    # feasibility section runs the policy simulator, so the simulator's gains are ...
    sim_files = ["sim/g1.toml", "sim/randomization.toml"]
    assert sorted(get_stage("eval-cmg").settings(by_name)) == sim_files
    assert get_stage("eval-policy").settings(StageContext(tmp_path, {"run": str(run)})) == {}
    # ... and a config passed for its [eval] section is one
    chosen = StageContext(tmp_path, {"run": "probe", "config": "cmg_large.toml"})
    assert sorted(get_stage("eval-cmg").settings(chosen)) == sorted([*sim_files, "cmg_large.toml"])


def test_a_missing_run_is_one_clear_message_not_a_traceback(tmp_path):
    out = _workflow("eval-cmg", "--run", "no_such_run", data=tmp_path)
    assert out.returncode != 0
    text = " ".join((out.stdout + out.stderr).split())
    assert "eval-cmg:" in text and "no_such_run is not a train-cmg run (no run.json)" in text
    assert "Traceback" not in text
    assert not (tmp_path / "runs" / "train-cmg").exists()  # nothing was trained first


def test_configs_count_by_value_not_by_text(tmp_path, monkeypatch):
    from runlab.stages import Stage, StageContext

    workflow = _load_workflow()
    runs: list[str] = []
    config = tmp_path / "stage.toml"
    chosen = tmp_path / "chosen.toml"
    config.write_text("[train]\nepochs = 4\n")
    chosen.write_text("x = 1\n")
    stage = Stage("s", "reads its config", lambda ctx: runs.append("s") or {},
                  configs=(str(config),), config_option="config")  # fmt: skip
    monkeypatch.setattr(workflow, "STAGES", (stage,))
    ctx = StageContext(tmp_path / "data", {"config": str(chosen)})

    assert workflow._run(stage, ctx, force=False) == 0
    config.write_text("# a comment, new layout\n[train]\nepochs    = 4   # the same value\n")
    assert workflow._run(stage, ctx, force=False) == 0
    assert runs == ["s"]  # a comment does not rerun the stage
    config.write_text("[train]\nepochs = 5\n")
    assert workflow._run(stage, ctx, force=False) == 0
    assert runs == ["s", "s"]  # a value does
    chosen.write_text("x = 2\nwhen = 2026-12-18T10:00:00\n")  # --config counts; TOML dates too
    assert workflow._run(stage, ctx, force=False) == 0
    assert runs == ["s", "s", "s"]
