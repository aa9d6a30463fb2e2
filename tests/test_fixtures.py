"""AMASS-format fixtures: file format, determinism and gait realism measured from the files."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from runlab.config import ConfigError
from runlab.pipeline.fixtures import clips as fixtures
from runlab.pipeline.fixtures.gait_stats import clip_stats
from runlab.pipeline.sources.amass import read_amass

AMASS_KEYS = {"poses", "trans", "betas", "gender", "mocap_framerate", "dmpls"}
FORWARD = ("walk_1p3", "run_3p0", "walk_run_walk", "stand_walk_stand", "turn_left_walk")


@pytest.fixture(scope="module")
def stage(tmp_path_factory) -> dict:
    """The small set through the real stage: generated, then measured via read_amass/BodyModel."""
    return fixtures.run_fixtures_stage(tmp_path_factory.mktemp("data"), small=True)


@pytest.fixture(scope="module")
def clips(stage) -> dict[str, dict]:
    return {c["name"]: c for c in stage["clips"]}


def _bin(stats: dict, lo: float, hi: float) -> list[dict]:
    return [b for b in stats["by_speed"] if lo <= b["speed_m_s"][0] and b["speed_m_s"][1] <= hi]


def test_summary_is_json_and_lists_the_small_set(stage):
    blob = json.loads(json.dumps(stage))
    names = {c["name"] for c in blob["clips"]}
    assert names == set(fixtures.load_config()["output"]["small"])
    assert 4 <= len(names) <= 6
    for c in blob["clips"]:
        path = Path(c["path"])
        assert path.is_file() and path.name == f"{c['name']}_poses.npz"
        assert path.parent.name == c["subject"]  # <dataset>/<subject>/<clip>_poses.npz
        assert path.parent.parent.name == blob["dataset"]


def test_files_have_exact_amass_keys_dtypes_and_shapes(clips):
    fps_seen = set()
    for c in clips.values():
        with zipfile.ZipFile(c["path"]) as zf:
            assert {n.removesuffix(".npy") for n in zf.namelist()} == AMASS_KEYS
        with np.load(c["path"], allow_pickle=False) as npz:
            n = npz["poses"].shape[0]
            assert npz["poses"].shape == (n, 156) and npz["poses"].dtype == np.float64
            assert npz["trans"].shape == (n, 3) and npz["trans"].dtype == np.float64
            assert npz["betas"].shape == (16,) and npz["betas"].dtype == np.float64
            assert npz["dmpls"].shape == (n, 8) and npz["dmpls"].dtype == np.float64
            assert not npz["dmpls"].any()
            gender = npz["gender"]
            assert gender.shape == () and gender.dtype == np.dtype(f"<U{len(str(gender))}")
            assert str(gender) in ("male", "female")
            rate = npz["mocap_framerate"]
            assert rate.shape == () and rate.dtype == np.float64
            fps_seen.add(float(rate))
            assert n == c["n_frames"] == round(c["duration"] * float(rate)) + 1
        motion = read_amass(c["path"])
        assert motion.model_type == "smplh" and motion.fps == c["fps"]
    assert fps_seen == {60.0, 120.0}


def test_generation_is_deterministic(tmp_path, clips):
    small = fixtures.generate_fixtures(tmp_path / "again", small=True)
    for again in small:
        first = Path(clips[again.name]["path"])
        with np.load(first) as a, np.load(again.path) as b:
            for key in AMASS_KEYS:
                np.testing.assert_array_equal(a[key], b[key])
        assert first.read_bytes() == again.path.read_bytes()


def test_walking_cadence_and_duty_near_1p3(clips):
    for name in ("walk_1p3", "walk_run_walk", "stand_walk_stand"):
        rows = _bin(clips[name]["stats"], 1.25, 1.5)
        assert rows and rows[0]["steps"] >= 4, name
        assert 100 <= rows[0]["cadence_spm"] <= 120, (name, rows)
        assert rows[0]["duty"] > 0.5 and rows[0]["flight"] == 0.0, (name, rows)


def test_running_cadence_duty_and_flight_near_3(clips):
    stats = clips["run_3p0"]["stats"]
    rows = _bin(stats, 2.75, 3.25)
    steps = sum(r["steps"] for r in rows)
    cadence = sum(r["cadence_spm"] * r["steps"] for r in rows) / steps
    assert steps >= 10 and 160 <= cadence <= 180, rows
    assert stats["duty_run"] < 0.5 and stats["strides_walk"] == 0
    assert stats["flight_fraction"] > 0.1  # both feet off the ground, every step


def test_walk_run_transition_in_both_directions(clips):
    c = clips["walk_run_walk"]
    assert c["commanded"]["speed"][0] < 1.9 and c["commanded"]["speed"][1] > 2.1
    stats = c["stats"]
    assert stats["strides_walk"] >= 4 and stats["strides_run"] >= 4
    assert stats["duty_walk"] > 0.5 > stats["duty_run"]
    slow, fast = _bin(stats, 1.0, 1.75), _bin(stats, 2.5, 3.0)
    assert all(r["flight"] == 0.0 for r in slow if r["strides"])
    assert all(r["flight"] > 0.1 for r in fast if r["strides"])


def test_pelvis_bounces_and_rotates(clips):
    walk, run = clips["walk_1p3"]["stats"], clips["run_3p0"]["stats"]
    assert 2.0 <= walk["pelvis_bounce_cm"] <= 7.0 and 2.0 <= walk["pelvis_rotation_deg"] <= 10.0
    assert 3.0 <= run["pelvis_bounce_cm"] <= 10.0 and 2.0 <= run["pelvis_rotation_deg"] <= 12.0


def test_stance_feet_do_not_skate_or_sink(clips):
    for name, c in clips.items():
        stats = c["stats"]
        assert stats["stance_skate_cm_s"] < 2.0, (name, stats["stance_skate_cm_s"])
        assert stats["max_penetration_mm"] <= 10.0, (name, stats["max_penetration_mm"])


def test_arms_swing_opposite_to_the_same_side_leg(clips):
    for name in FORWARD:
        corr = clips[name]["stats"]["arm_leg_correlation"]
        assert corr["left"] < -0.5 and corr["right"] < -0.5, (name, corr)


def test_measured_speed_yaw_and_lateral_ranges_follow_the_schedule(clips):
    keys = {
        "speed": ("speed_range_m_s", 0.05),
        "lateral": ("lateral_speed_range_m_s", 0.05),
        "yaw_rate": ("yaw_rate_range_rad_s", 0.08),
    }
    for name, c in clips.items():
        for cmd_key, (stat_key, tol) in keys.items():
            want, got = c["commanded"][cmd_key], c["stats"][stat_key]
            assert abs(got[0] - want[0]) < tol and abs(got[1] - want[1]) < tol, (
                name,
                cmd_key,
                want,
                got,
            )


def test_skate_metric_sees_a_sliding_foot(tmp_path, clips):
    """Guard against a metric that is zero by construction: drag the whole body at 5 cm/s."""
    src = clips["walk_1p3"]["path"]
    with np.load(src) as npz:
        arrays = {k: npz[k] for k in npz.files}
    t = np.arange(arrays["trans"].shape[0]) / float(arrays["mocap_framerate"])
    arrays["trans"] = arrays["trans"] + np.outer(0.05 * t, [0.0, 1.0, 0.0])
    out = tmp_path / "S01" / "dragged_poses.npz"
    fixtures.write_npz(out, arrays)
    assert 4.0 < clip_stats(out)["stance_skate_cm_s"] < 6.0


def test_config_errors_name_the_problem():
    cfg = fixtures.load_config()
    bad = {**cfg, "clips": [{**cfg["clips"][0], "subject": "nobody"}], "output": {"small": []}}
    with pytest.raises(ConfigError, match="unknown subject"):
        fixtures.load_config(bad)
