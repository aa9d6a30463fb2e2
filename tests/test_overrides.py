"""The one ``--set`` language: dotted keys of any depth, TOML (and JSON) values, checked keys and
types, one-line errors."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import pytest

from runlab.config import ConfigError
from runlab.config_schema import Open, Schema, merge, template_of
from runlab.overrides import apply_overrides, check_overrides, parse_item

RAW = {
    "name": "g1",
    "ik": {
        "max_iterations": 8,
        "damping": 1e-3,
        "solver": "daqp",
        "collision": {"gain": 0.85, "pairs": [["a", "b"]]},
        "joint_costs": {"*_wrist_*": 1.0},
    },
    "grid": [0.25, 0.5],
    "enabled": True,
    "rule": [{"column": "x", "max": 1.0}],
}
SCHEMA = Schema(
    merge(RAW, {"ik": {"joint_costs": Open(0.0)}}),
    "assets/test.toml",
    example="ik.max_iterations=4",
)


def _set(*items: str) -> dict:
    return apply_overrides(RAW, list(items), SCHEMA)


def test_nested_keys_of_any_depth_and_toml_values():
    out = _set("ik.collision.gain=0.5", "ik.max_iterations=4", "enabled=false", 'name="h1"')
    assert out["ik"]["collision"] == {"gain": 0.5, "pairs": [["a", "b"]]}
    assert out["ik"]["max_iterations"] == 4 and out["enabled"] is False and out["name"] == "h1"
    assert RAW["ik"]["collision"]["gain"] == 0.85  # the input is not changed


def test_lists_tables_and_json():
    out = _set("grid=[1, 2.5]", "ik.collision={gain = 0.1}", 'rule=[{"column": "y", "max": 2}]')
    assert out["grid"] == [1.0, 2.5] and isinstance(out["grid"][0], float)
    assert out["ik"]["collision"] == {"gain": 0.1, "pairs": [["a", "b"]]}  # merged into the table
    assert out["rule"] == [{"column": "y", "max": 2.0}]
    costs = _set('ik.joint_costs={"*_hip_*": 2}')["ik"]["joint_costs"]
    assert costs == {"*_hip_*": 2.0}  # an open table is replaced
    assert _set("ik.joint_costs.knee=3")["ik"]["joint_costs"] == {"*_wrist_*": 1.0, "knee": 3.0}


def test_ints_widen_to_floats_and_bare_words_are_strings_only_where_a_string_goes():
    out = _set("ik.damping=1", "ik.solver=osqp", "name=true")
    assert out["ik"]["damping"] == 1.0 and isinstance(out["ik"]["damping"], float)
    assert out["ik"]["solver"] == "osqp" and out["name"] == "true"
    with pytest.raises(ConfigError, match=r"^--set ik.damping=fast: expected a number$"):
        _set("ik.damping=fast")


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("ik.max_iterations=abc", "--set ik.max_iterations=abc: expected an integer"),
        ("ik.max_iterations=4.5", "--set ik.max_iterations=4.5: expected an integer"),
        ("enabled=1", "--set enabled=1: expected true or false"),
        ("grid=0.5", "--set grid=0.5: expected a list"),
        ("grid=[1, true]", "--set grid=[1, true]: grid.1: expected a number"),
        ("ik.collision=3", "--set ik.collision=3: expected a table"),
        ("ik.collision={gain = true}", "ik.collision.gain: expected a number"),
        ("name=[1]", "--set name=[1]: expected a string"),
        ("ik.max_iterations.x=1", "ik.max_iterations is a single setting, not a table"),
    ],
)
def test_a_badly_typed_value_names_the_key_and_the_type(item, message):
    with pytest.raises(ConfigError) as err:
        _set(item)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_an_unknown_key_names_the_file_and_the_nearest_keys():
    with pytest.raises(ConfigError) as err:
        _set("ik.max_iterationz=4")
    assert str(err.value) == (
        "--set ik.max_iterationz=4: assets/test.toml has no key 'ik.max_iterationz'; "
        "nearest: ik.max_iterations"
    )
    with pytest.raises(
        ConfigError, match=re.escape("has no key 'ik.collision.gian'; nearest: ik.collision.gain")
    ):
        _set("ik.collision={gian = 1}")  # inside an inline table as well
    with pytest.raises(
        ConfigError, match=re.escape("has no key 'ik.zzzz'; nearest: ik.max_iterations, ")
    ):
        _set("ik.zzzz=1")  # nothing close: the keys next to it


@pytest.mark.parametrize("item", ["foo", "=3", "ik..gain=1"])
def test_a_missing_key_or_equals_sign_is_one_line_with_an_example(item):
    with pytest.raises(ConfigError, match=r"expected KEY=VALUE, e.g. --set ik.max_iterations=4$"):
        parse_item(item, SCHEMA.example)


def test_the_python_api_takes_dotted_keys_to_values_through_the_same_checks():
    assert apply_overrides(RAW, {"ik.collision.gain": 1}, SCHEMA)["ik"]["collision"]["gain"] == 1.0
    with pytest.raises(ConfigError, match="expected an integer"):
        apply_overrides(RAW, {"ik.max_iterations": "8"}, SCHEMA)
    check_overrides(["ik.max_iterations=3"], SCHEMA)  # no configuration needed to check


@dataclass(frozen=True)
class _Inner:
    rate: float = 0.5


@dataclass(frozen=True)
class _Outer:
    name: str  # no default: not a setting
    steps: int = 3
    inner: _Inner = field(default_factory=_Inner)
    horizons: tuple[int, ...] = (1, 10)


def test_a_dataclass_default_is_a_key_even_where_the_file_omits_it():
    schema = Schema(merge({"train": {"steps": 5}}, {"train": template_of(_Outer)}), "f.toml")
    assert schema.template == {"train": {"steps": 3, "inner": {"rate": 0.5}, "horizons": [1, 10]}}
    out = apply_overrides({"train": {"steps": 5}}, ["train.inner.rate=1"], schema)
    assert out == {"train": {"steps": 5, "inner": {"rate": 1.0}}}  # the omitted table is made
    with pytest.raises(ConfigError, match=re.escape("has no key 'train.name'")):
        apply_overrides({}, ["train.name=x"], schema)


def test_every_stage_config_rejects_a_typo_with_its_nearest_key():
    from runlab.models.config import cmg_schema
    from runlab.pipeline.curate.config import curate_schema
    from runlab.pipeline.retarget.config import retarget_schema
    from runlab.policy.config import policy_schema
    from runlab.policy.train_stage import train_policy_schema
    from runlab.review.config import review_schema
    from runlab.sim.config import sim_schema

    cases = [
        (
            retarget_schema(),
            "ik.collision.gian=0.5",
            "assets/retarget/g1.toml",
            "ik.collision.gain",
        ),
        (curate_schema(), "reject.max_sped_m_s=3", "assets/curate.toml", "reject.max_speed_m_s"),
        (cmg_schema(), "train.long_rollout.evry=2", "assets/cmg.toml", "train.long_rollout.every"),
        (policy_schema(), "eval.log_mcp=false", "assets/policy.toml", "eval.log_mcap"),
        (train_policy_schema(), "randomisation.enabled=0", "assets/policy.toml", "randomization"),
        (sim_schema(), "rewards.imitation.qpos.wieght=1", "assets/sim/rewards.toml", "weight"),
        (review_schema(), "clips.cont=7", "assets/review.toml", "clips.count"),
    ]
    for schema, item, file, near in cases:
        with pytest.raises(ConfigError) as err:
            check_overrides([item], schema)
        text = str(err.value)
        assert file in text and near in text.partition("nearest:")[2], text


def test_stage_configs_take_their_optional_and_open_keys():
    from runlab.pipeline.retarget.config import load_retarget_config
    from runlab.policy.config import load_policy_config
    from runlab.sim.config import load_sim_config

    cfg = load_retarget_config(
        overrides=["ik.extrapolate_warm_start=false", "ik.collision.gain=0.5"]
    )
    assert cfg.raw["ik"]["extrapolate_warm_start"] is False
    assert cfg.raw["ik"]["collision"]["gain"] == 0.5  # not a dead top-level key
    pcfg = load_policy_config(overrides=["variants.run.reward_weights={qpos = 0.5}"])
    assert pcfg.variant("run").reward_weights == {"qpos": 0.5}
    sim = load_sim_config(["sim.episode.gait_start.fraction=0", "randomization.enabled=false"])
    assert sim.sim["episode"]["gait_start"]["fraction"] == 0.0
    assert sim.randomization["enabled"] is False
