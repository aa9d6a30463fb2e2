"""The one robot-model lookup: MENAGERIE_ROOT, else the package cache, else a sibling checkout,
else an error that says what to set."""

from __future__ import annotations

import os

import mujoco_menagerie
import pytest

from runlab import robot
from runlab.robot import RobotModelError, menagerie_root, resolve_model_path


@pytest.fixture
def real_root():
    return resolve_model_path("g1").parents[1]


def _no_cache(monkeypatch):
    monkeypatch.setattr(mujoco_menagerie.Cache, "is_cached", lambda self, r: False)


def test_menagerie_root_honours_the_environment(monkeypatch, real_root):
    monkeypatch.setenv("MENAGERIE_ROOT", str(real_root))
    assert menagerie_root() == real_root
    assert resolve_model_path("g1_mjlab") == real_root / "unitree_g1" / "g1_mjlab.xml"


def test_a_root_without_the_g1_is_an_error_naming_the_variable(monkeypatch, tmp_path):
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(RobotModelError, match=r"MENAGERIE_ROOT=.*unitree_g1"):
        resolve_model_path("g1")


def test_a_sibling_checkout_is_found_and_exported(monkeypatch, tmp_path, real_root):
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    _no_cache(monkeypatch)
    sibling = tmp_path.joinpath("shared", "menagerie")  # a checkout's sibling, in tmp
    sibling.mkdir(parents=True)
    (sibling / "unitree_g1").symlink_to(real_root / "unitree_g1")
    monkeypatch.setattr(robot, "__file__", str(tmp_path / "checkout" / "runlab" / "robot.py"))
    assert menagerie_root() == sibling
    assert os.environ["MENAGERIE_ROOT"] == str(sibling)
    assert resolve_model_path("g1").is_file()


def test_nothing_found_says_to_set_menagerie_root(monkeypatch, tmp_path):
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    _no_cache(monkeypatch)
    monkeypatch.setattr(robot, "__file__", str(tmp_path / "checkout" / "runlab" / "robot.py"))
    with pytest.raises(RobotModelError, match="set MENAGERIE_ROOT"):
        menagerie_root()
