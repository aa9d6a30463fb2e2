"""Config hashes cover the typed values with the defaults filled in: writing a documented key
down at its default value keeps the hash (no renamed run, no rerun stage); a new value does not."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from runlab.paths import REPO_ROOT


def _without(text: str, section: str, key: str, value: str | None = None) -> str:
    """``text`` with ``key`` of ``[section]`` removed (or set to ``value``)."""
    head, sep, rest = text.partition(f"[{section}]\n")
    line = "" if value is None else f"{key} = {value}\n"
    return head + sep + re.sub(rf"^{key}\s*=.*\n", line, rest, count=1, flags=re.M)


def test_a_cmg_key_written_at_its_default_keeps_the_hashes(tmp_path: Path):
    from runlab.models.config import DataConfig, load_cmg_config
    from runlab.stage_registry import get_stage
    from runlab.stages import StageContext

    text = (REPO_ROOT / "assets" / "cmg.toml").read_text()
    written = tomllib.loads(text)["data"]
    key = next(k for k, v in written.items() if v == getattr(DataConfig(), k) and v is not True)
    default = getattr(DataConfig(), key)
    left_out, at_default = tmp_path / "left_out.toml", tmp_path / "at_default.toml"
    left_out.write_text(_without(text, "data", key))  # the typed default applies
    at_default.write_text(text)  # the same value, written down
    changed = tmp_path / "changed.toml"
    changed.write_text(_without(text, "data", key, repr(not default if isinstance(default, bool)
                                                        else default + 1)))  # fmt: skip

    hashes = {p.stem: load_cmg_config(p).hash for p in (left_out, at_default, changed)}
    assert hashes["at_default"] == hashes["left_out"]  # the run name v<version>-<hash> stays
    assert hashes["changed"] != hashes["left_out"]

    for name in ("train-cmg", "eval-cmg"):
        stage = get_stage(name)
        signature = {
            p.stem: stage.settings(StageContext(tmp_path, {"config": str(p)}))[str(p)]
            for p in (left_out, at_default, changed)
        }
        assert signature["at_default"] == signature["left_out"], name  # still up to date
        assert signature["changed"] != signature["left_out"], name


def test_a_policy_variant_switch_written_at_its_default_keeps_the_hash(tmp_path: Path):
    from runlab.policy.config import load_policy_config
    from runlab.stage_registry import get_stage
    from runlab.stages import StageContext

    raw = tomllib.loads((REPO_ROOT / "assets" / "policy.toml").read_text())
    name = next(n for n, r in raw["variants"].items() if "asymmetric" not in r)
    base = tmp_path / "base.toml"
    base.write_text("seed = 0\n" if "seed" not in raw else f"seed = {raw['seed']}\n")
    extra = tmp_path / "extra.toml"
    extra.write_text(base.read_text() + f"[variants.{name}]\nasymmetric = true\n")
    changed = tmp_path / "changed.toml"
    changed.write_text(base.read_text() + f"[variants.{name}]\nasymmetric = false\n")

    assert load_policy_config(str(extra)).hash() == load_policy_config(str(base)).hash()
    assert load_policy_config(str(changed)).hash() != load_policy_config(str(base)).hash()
    stage = get_stage("train-policy")

    def settings(path: Path) -> str:
        return stage.settings(StageContext(tmp_path, {"config": str(path)}))[str(path)]

    assert settings(extra) == settings(base) and settings(changed) != settings(base)


def test_a_file_without_a_typed_loader_counts_by_its_parsed_values(tmp_path: Path):
    from runlab.config import config_hash
    from runlab.stages import file_hash

    path = tmp_path / "plain.toml"
    path.write_text("[a]\nb = 1  # a comment\n")
    assert file_hash(path) == config_hash({"a": {"b": 1}})
