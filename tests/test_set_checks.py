"""Every stage's ``--set`` and numeric / choice options are checked before any work: a typo or a
badly typed value is one line on stderr, and the data root (store, summaries, doit's up-to-date
state) is left exactly as it was."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# stage: (an unknown key, its nearest valid key, a badly typed value, the type it names)
CASES = {
    "retarget": ("ik.max_iterationz=4", "ik.max_iterations", "ik.max_iterations=abc", "integer"),
    "curate": ("reject.max_sped_m_s=3", "reject.max_speed_m_s", "reject.max_speed_m_s=x", "number"),
    "train-cmg": ("train.epochz=4", "train.epochs", "train.epochs=4.5", "integer"),
    "eval-cmg": ("eval.stability_z=30", "eval.stability_s", "eval.stability_s=long", "number"),
    "train-policy": ("train.no_such=1", "train.", "train.iterations=many", "integer"),
    "eval-policy": ("eval.log_mcp=false", "eval.log_mcap", "eval.log_mcap=maybe", "true or false"),
    "review": ("clips.cont=7", "clips.count", "clips.count=[1]", "integer"),
}
FILES = {
    "retarget": "assets/retarget/g1.toml",
    "curate": "assets/curate.toml",
    "train-cmg": "assets/cmg.toml",
    "eval-cmg": "assets/cmg.toml",
    "train-policy": "assets/policy.toml",
    "eval-policy": "assets/policy.toml",
    "review": "assets/review.toml",
}


def _run(*args: str, data: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "RUNLAB_DATA": str(data)}
    env.pop("COLUMNS", None)
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          cwd=data, timeout=120)  # fmt: skip


def _snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def data(tmp_path: Path) -> Path:
    """A data root with a store, a summary and doit's state: none of it may change."""
    root = tmp_path / "data"
    (root / "store" / "clips").mkdir(parents=True)
    (root / "store" / "clips" / "part-0.parquet").write_bytes(b"stored clips")
    (root / "summaries").mkdir()
    (root / "summaries" / "fixtures.json").write_text(json.dumps({"stage": "fixtures"}))
    (root / ".doit.db").write_text(json.dumps({"fixtures": {"_values_:": {}}}))
    return root


def _one_line_refusal(out: subprocess.CompletedProcess, *expected: str) -> str:
    assert out.returncode == 2, out.stdout + out.stderr
    assert "Traceback" not in out.stderr and out.stderr.count("\n") == 1, out.stderr
    for text in expected:
        assert text in out.stderr, out.stderr
    return out.stderr


@pytest.mark.parametrize("stage", sorted(CASES))
def test_an_unknown_key_or_a_badly_typed_value_is_refused_before_any_work(stage, data):
    unknown, nearest, badly_typed, kind = CASES[stage]
    before = _snapshot(data)
    out = _run(str(REPO / "workflow.py"), stage, "--set", unknown, data=data)
    err = _one_line_refusal(out, f"{stage}: configuration error: --set {unknown}: ", FILES[stage])
    assert f"has no key '{unknown.partition('=')[0]}'" in err
    assert nearest in err.partition("nearest:")[2], err
    out = _run(str(REPO / "workflow.py"), stage, "--set", badly_typed, data=data)
    _one_line_refusal(out, f"--set {badly_typed}: expected ", kind)
    out = _run(str(REPO / "workflow.py"), stage, "--set", "foo", data=data)
    _one_line_refusal(out, "--set foo: expected KEY=VALUE, e.g. --set ")
    assert _snapshot(data) == before  # no store write, no summary, doit's state untouched


def test_train_policy_checks_its_simulator_keys_too(data):
    out = _run(str(REPO / "workflow.py"), "train-policy", "--set", "sim.episode.lenght_s=1",
               data=data)  # fmt: skip
    _one_line_refusal(out, "assets/sim/g1.toml has no key 'sim.episode.lenght_s'",
                      "nearest: sim.episode.length_s")  # fmt: skip
    out = _run(str(REPO / "workflow.py"), "train-policy", "--set", "randomisation.enabled=0",
               data=data)  # fmt: skip
    _one_line_refusal(out, "nearest: randomization.enabled")


def test_the_feasibility_report_checks_its_sim_overrides(data):
    before = _snapshot(data)
    args = ("-m", "runlab.sim.feasibility_report", "--store")
    out = _run(*args, "--set", "sim.actuation.natural_frequency=10", data=data)
    head = "configuration error: --set sim.actuation.natural_frequency=10: assets/sim/g1.toml"
    _one_line_refusal(out, head, "nearest: sim.actuation.natural_frequency_hz")
    out = _run(*args, "--set", "randomization.enabled=sometimes", data=data)
    _one_line_refusal(out, "--set randomization.enabled=sometimes: expected true or false")
    out = _run(*args, "--draws", "0", data=data)
    assert out.returncode == 2 and "argument --draws: expected an integer >= 1" in out.stderr
    assert _snapshot(data) == before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("retarget", "--workers", "0"), "argument --workers: expected an integer >= 1, got '0'"),
        (("retarget", "--workers", "two"), "argument --workers: expected an integer >= 1"),
        (
            ("retarget", "--backend", "xyz"),
            "argument --backend: invalid choice 'xyz' (choose from local, process, ray)",
        ),
        (("train-cmg", "--seeds", "0,one"), "argument --seeds: expected comma-separated integers"),
        (("eval-cmg", "--seeds", "x"), "argument --seeds: expected comma-separated integers"),
    ],
)
def test_numbers_and_choices_are_argparse_errors_not_tracebacks(args, message, data):
    before = _snapshot(data)
    out = _run(str(REPO / "workflow.py"), *args, data=data)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert message in out.stderr.strip().splitlines()[-1], out.stderr
    assert _snapshot(data) == before


def test_a_bad_retarget_value_keeps_the_store_and_the_up_to_date_state(one_second_source):
    """``--set ik.max_iterations=abc`` stops before the IK: no version in which the good clips
    are marked failed, no change to the summary or to doit's state."""
    from runlab.datasets.store import ClipStore

    src, data = one_second_source
    workflow = (str(REPO / "workflow.py"), "retarget", "--source", str(src))
    first = _run(*workflow, data=data)
    assert first.returncode == 0, first.stderr
    store = ClipStore(data / "store")
    latest = store.latest_version()
    before = _snapshot(data)

    out = _run(*workflow, "--set", "ik.max_iterations=abc", data=data)
    _one_line_refusal(out, "retarget: configuration error: --set ik.max_iterations=abc: "
                      "expected an integer")  # fmt: skip
    assert ClipStore(data / "store").latest_version() == latest
    assert _snapshot(data) == before  # the store, the summary and doit's state
    again = _run(*workflow, data=data)
    assert again.returncode == 0 and "up to date" in again.stdout


@pytest.mark.parametrize("stage", sorted(CASES))
def test_a_stage_given_its_options_directly_refuses_before_any_work(stage, data):
    """Options that do not come through the command line (``all --profile``'s ``set`` lists, a
    caller's StageContext) meet the same check when the stage starts."""
    from runlab.config import ConfigError
    from runlab.stage_registry import get_stage
    from runlab.stages import StageContext

    run = data / "runs" / "given"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"config_values": {}, "policy_config": {}}))
    before = _snapshot(data)
    unknown, _, badly_typed, kind = CASES[stage]
    for item, message in ((unknown, "has no key"), (badly_typed, kind)):
        ctx = StageContext(data, {"set": [item], "run": str(run)})
        with pytest.raises(ConfigError, match=message):
            get_stage(stage).run(ctx)
    assert _snapshot(data) == before
