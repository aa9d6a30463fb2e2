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


def test_a_config_override_reruns_the_stage(tmp_path, one_second_source):
    src, data = one_second_source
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


def test_a_bad_setting_is_one_clear_message_not_a_traceback(tmp_path, one_second_source):
    src, data = one_second_source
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


def test_an_edit_deep_in_the_retarget_path_reruns_retarget(tmp_path, one_second_source):
    """The stage's code is its import closure: a limit module four imports below the stage entry
    counts. Run on a copy of the repository so the edit cannot touch the checkout."""
    import shutil

    from runlab.stage_registry import get_stage

    closure = {p.relative_to(REPO).as_posix() for p in get_stage("retarget").code_files()}
    for deep in ("runlab/pipeline/retarget/ik_limits.py", "runlab/pipeline/sources/smpl_fk.py",
                 "runlab/pipeline/retarget/config.py", "runlab/robot.py"):  # fmt: skip
        assert deep in closure
    assert "runlab/policy/train.py" not in closure

    repo = tmp_path / "repo"
    repo.mkdir()
    for part in ("runlab", "assets"):
        shutil.copytree(REPO / part, repo / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(REPO / "workflow.py", repo / "workflow.py")
    src, data = one_second_source

    from runlab.robot import menagerie_root

    model = menagerie_root()  # the copy has no checkout beside it to find the model from

    def retarget() -> subprocess.CompletedProcess:
        env = {**os.environ, "RUNLAB_DATA": str(data), "COLUMNS": "120"}
        if model is not None:
            env["MENAGERIE_ROOT"] = str(model)
        return subprocess.run(
            [sys.executable, str(repo / "workflow.py"), "retarget", "--source", str(src)],
            capture_output=True, text=True, env=env, cwd=data, timeout=600,
        )  # fmt: skip

    first = retarget()
    assert first.returncode == 0, first.stdout + first.stderr
    assert "up to date" in retarget().stdout
    limits = repo / "runlab/pipeline/retarget/ik_limits.py"
    limits.write_text(limits.read_text() + "\n# an edit deep in the retarget path\n")
    edited = retarget()
    assert edited.returncode == 0, edited.stdout + edited.stderr
    assert "up to date" not in edited.stdout


def _repo_copy(tmp_path: Path) -> Path:
    """runlab, assets and workflow.py copied, so an edit elsewhere cannot rerun a stage."""
    import shutil

    repo = tmp_path / "repo"
    repo.mkdir()
    for part in ("runlab", "assets"):
        shutil.copytree(REPO / part, repo / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy2(REPO / "workflow.py", repo / "workflow.py")
    return repo


def test_a_refused_call_leaves_the_other_stages_up_to_date_and_says_why_on_stderr(tmp_path):
    from runlab.robot import menagerie_root

    repo, data = _repo_copy(tmp_path), tmp_path / "data"
    data.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}  # as in a pipe
    env.update({"RUNLAB_DATA": str(data), "MENAGERIE_ROOT": str(menagerie_root() or "")})

    def workflow(*args: str) -> subprocess.CompletedProcess:
        command = [sys.executable, str(repo / "workflow.py"), *args]
        return subprocess.run(command, capture_output=True, text=True, env=env, cwd=data,
                              timeout=600)  # fmt: skip

    first = workflow("fixtures", "--small")
    assert first.returncode == 0, first.stderr
    assert "stand_walk_stand" in first.stdout  # piped: full names, not cut to 80 columns
    missing, costs = tmp_path / "no_such_source", 'ik.posture_joint_costs={"*_typo*": 1.0}'
    for call, reason in (
        (("eval-cmg", "--run", "nope"), "eval-cmg: "),
        (("retarget", "--source", str(missing)), f"retarget: retarget source {missing} does not"),
        (
            ("retarget", "--source", str(data / "fixtures"), "--set", costs),
            "retarget: configuration error: [ik.posture_joint_costs]",
        ),
    ):
        out = workflow(*call)
        assert out.returncode != 0
        assert out.stderr.startswith(reason) and out.stderr.count("\n") == 1, out.stderr
        assert "TaskFailed" not in out.stdout + out.stderr and "Traceback" not in out.stderr
    again = workflow("fixtures", "--small")
    assert again.returncode == 0 and "fixtures: up to date" in again.stdout


def test_a_refused_call_keeps_the_stages_own_last_success(tmp_path, monkeypatch, capsys):
    from runlab.config import ConfigError
    from runlab.stages import RunNotFound, Stage, StageContext

    workflow = _load_workflow()
    runs: list[str] = []

    def run(ctx: StageContext) -> dict:
        mode = ctx.options["mode"]
        if mode == "bad-setting":
            raise ConfigError("[train] epochs must be positive")
        if mode == "no-run":
            raise RunNotFound("runs/nope is not a run")
        if mode == "crash":
            raise RuntimeError("a bug")
        runs.append(mode)
        return {}

    stage = Stage("s", "trains", run)
    monkeypatch.setattr(workflow, "STAGES", (stage,))
    ok = StageContext(tmp_path, {"mode": "ok"})
    assert workflow._run(stage, ok, force=False) == 0
    capsys.readouterr()
    for mode in ("bad-setting", "no-run"):
        assert workflow._run(stage, StageContext(tmp_path, {"mode": mode}), force=False) != 0
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("s: "), err
    assert workflow._run(stage, ok, force=False) == 0
    assert runs == ["ok"]  # still up to date: the refused calls did not make it forget
    # A stage that crashed may have half-written its outputs: doit forgets its success.
    assert workflow._run(stage, StageContext(tmp_path, {"mode": "crash"}), force=False) != 0
    assert "RuntimeError: a bug" in capsys.readouterr().err
    assert workflow._run(stage, ok, force=False) == 0
    assert runs == ["ok", "ok"]


def test_data_goes_before_or_after_the_stage(tmp_path, monkeypatch):
    workflow = _load_workflow()
    seen: list[Path] = []
    monkeypatch.setattr(workflow, "_run", lambda stage, ctx, force: seen.append(ctx.data_root))
    workflow.main(["--data", str(tmp_path / "a"), "fixtures", "--small"])
    workflow.main(["fixtures", "--small", "--data", str(tmp_path / "b")])
    assert seen == [(tmp_path / "a").resolve(), (tmp_path / "b").resolve()]


def test_a_users_store_never_pulls_in_the_fixtures(tmp_path, one_second_source):
    """Upstream stages are brought up to date with the options the data was made with."""
    src, data = one_second_source
    first = _workflow("retarget", "--source", str(src), data=data)
    assert first.returncode == 0, first.stderr
    curate = _workflow("curate", "--set", "reject.feasibility.enabled=false",
                       "--json", str(tmp_path / "c.json"), data=data)  # fmt: skip
    assert curate.returncode == 0, curate.stdout + curate.stderr
    assert not (data / "fixtures").exists(), "curate ran the fixtures stage"
    assert ".  retarget" not in curate.stdout  # the user's retarget run is up to date
    counts = json.loads((tmp_path / "c.json").read_text())["counts"]
    assert counts["accepted"] + counts["rejected"] == 1
    refused = _workflow("all", data=data)
    assert refused.returncode == 2 and "was made from" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1


def test_a_bad_value_found_only_when_the_config_is_built_is_refused_before_upstream(tmp_path):
    """Keys and types are checked on the command line; a value that is wrong only together with
    another (a drift window outside the stability rollout) is found by the stage's preflight,
    before its upstream stages would be rebuilt on an empty data root."""
    data = tmp_path / "data"
    data.mkdir()
    out = _workflow("eval-cmg", "--set", "eval.stability_s=20", data=data)
    assert out.returncode == 2
    assert out.stderr.strip().startswith("eval-cmg: configuration error: [eval] drift_late_s")
    assert len(out.stderr.strip().splitlines()) == 1
    assert not any(data.iterdir())


def test_a_given_store_is_curated_as_it_is_without_the_default_chain(tmp_path, one_second_source):
    src, data = one_second_source
    store = tmp_path / "their_store"
    made = _workflow("retarget", "--source", str(src), "--store", str(store), data=data)
    assert made.returncode == 0, made.stderr
    other = tmp_path / "other_root"
    other.mkdir()
    args = ("curate", "--store", str(store), "--set", "reject.feasibility.enabled=false")
    first = _workflow(*args, data=other)
    assert first.returncode == 0, first.stdout + first.stderr
    assert ".  fixtures" not in first.stdout and ".  retarget" not in first.stdout
    assert not (other / "fixtures").exists() and not (other / "store").exists()
    assert "up to date" in _workflow(*args, data=other).stdout
