"""``workflow.py all --profile``: each stage gets its profile's options, checked before any run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

import runlab.profiles
from runlab.config import ConfigError, load_toml
from runlab.stages import StageContext

REPO = Path(__file__).resolve().parents[1]


def _workflow():
    spec = importlib.util.spec_from_file_location("runlab_workflow_profiles", REPO / "workflow.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_shipped_profiles_name_real_stages_options_and_keys():
    workflow = _workflow()
    for name in runlab.profiles.profile_names():
        options = workflow._profile(StageContext(Path("unused"), {"profile": name}))
        assert set(options) <= {"fixtures", "retarget", "curate", "train-cmg", "eval-cmg",
                                "train-policy", "eval-policy", "review"}  # fmt: skip
    small = workflow._profile(StageContext(Path("unused"), {"profile": "small"}))
    assert small["train-cmg"]["seeds"] == "0"
    assert any(s.startswith("train.iterations=") for s in small["train-policy"]["set"])
    assert workflow._profile(StageContext(Path("unused"), {"profile": "full"})) == {}
    long = workflow._profile(StageContext(Path("unused"), {"profile": "long"}))
    assert long["train-policy"]["resume"] is True  # an interrupted overnight run continues
    steps = 4070 * 256 * 24  # iterations x environments x steps per environment
    assert "train.iterations=4070" in long["train-policy"]["set"] and steps >= 25_000_000
    assert "actor.distribution_cfg.init_std=0.5" in long["train-policy"]["set"]  # wide exploration


def _profile_file(tmp_path: Path, body: str, monkeypatch) -> None:
    path = tmp_path / "profiles.toml"
    path.write_text(body)
    load_toml(path)  # valid TOML, so the error below is the profile's own
    monkeypatch.setattr(runlab.profiles, "PROFILES_CONFIG", str(path))


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[profiles.p]\ntrain-cmgg = { seeds = "0" }\n', "no stage 'train-cmgg'"),
        ('[profiles.p]\ntrain-cmg = { seedz = "0" }\n', "unknown options ['seedz']"),
        ('[profiles.p]\ntrain-policy = { set = ["train.iterationz=5"] }\n', "nearest: train.it"),
        ('[profiles.p]\ntrain-policy = { set = ["train.iterations=abc"] }\n', "integer"),
    ],
)  # fmt: skip
def test_a_bad_profile_is_refused_before_anything_runs(tmp_path, monkeypatch, body, message):
    _profile_file(tmp_path, body, monkeypatch)
    workflow = _workflow()
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        workflow._profile(StageContext(tmp_path, {"profile": "p"}))
    data = tmp_path / "data"
    assert workflow.main(["all", "--profile", "p", "--data", str(data)]) == 2
    assert not (data / ".doit.db").exists() and not (data / "summaries").exists()


def test_an_unknown_profile_names_the_known_ones():
    with pytest.raises(ConfigError, match=r"known: \['full', 'long', 'small'\]"):
        runlab.profiles.profile_options("nope", {})
