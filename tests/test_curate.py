"""Curation: classes, zero-phase command labels, mirroring, rejection with reasons, idempotent
store updates, and (slow) the real retarget → curate chain on the small AMASS fixtures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from scipy.signal import butter, sosfilt
from scipy.spatial.transform import Rotation

from runlab.config import ConfigError
from runlab.datasets.diff import diff_versions
from runlab.datasets.records import clips_table, frames_table
from runlab.datasets.splits import split_of
from runlab.datasets.store import ClipStore
from runlab.datasets.synthetic import BODY_ROLES, failed_row, synthetic_batch, synthetic_clip
from runlab.pipeline.curate.commands import raw_command, smooth_command
from runlab.pipeline.curate.config import load_curate_config
from runlab.pipeline.curate.gait import OTHER, STAND, WALK, Posture, classify, merge_short
from runlab.pipeline.curate.mirror import body_permutation, mirror_columns
from runlab.pipeline.curate.reject import reject_reasons
from runlab.pipeline.curate.run import plan_curation, run_curate
from runlab.robot import load_g1

# The synthetic gaits are joint-space sine waves, not poses a G1 stands on: the physics check
# has its own test below (and tests/test_feasibility.py); the rest judges classes and filters.
CFG = load_curate_config({"reject.feasibility.enabled": False})
N = 400


def gait_specs() -> list[dict]:
    ramp = np.linspace(1.0, 3.0, N)
    duty = np.where(np.arange(N) < N // 2, 0.62, 0.38)
    return [
        dict(clip_id="walk", n=N, speed=1.2, duty=0.62, cadence_spm=110, seed=1),
        dict(clip_id="run", n=N, speed=2.8, duty=0.38, cadence_spm=165, seed=2),
        dict(clip_id="stand", n=N, speed=0.0, duty=1.0, seed=3),
        dict(clip_id="walk_run", n=N, speed=ramp, duty=duty, cadence_spm=140, seed=4),
        dict(clip_id="skate", n=N, speed=1.0, duty=0.6, seed=5, metrics={"foot_skate_cm_s": 25.0}),
        dict(clip_id="turn", n=N, speed=1.0, yaw_rate=0.4, lateral=0.1, seed=6),
    ]


# --- command labels -------------------------------------------------------------------------------


def test_smoothing_has_no_lag():
    fps = 50.0
    t = np.arange(500) / fps
    intended = np.column_stack([0.4 * t, np.zeros_like(t), np.tanh(t - 5.0)])
    wobble = 0.15 * np.sin(2 * np.pi * 2.0 * t)[:, None]  # the step-frequency oscillation
    smooth, how = smooth_command(intended + wobble, fps, CFG.command)
    assert "zero phase" in how
    inner = slice(50, -50)
    assert np.abs(smooth[inner] - intended[inner]).max() < 0.02
    # The same low-pass run causally lags the ramp by a large margin: what the test guards.
    sos = butter(CFG.command["order"], CFG.command["cutoff_hz"], fs=fps, output="sos")
    causal = sosfilt(sos, intended + wobble, axis=0)
    assert (
        np.abs(causal[inner, 0] - intended[inner, 0]).max()
        > 5 * np.abs(smooth[inner, 0] - intended[inner, 0]).max()
    )
    lags = np.arange(-10, 11)
    d_true, d_smooth = np.diff(intended[:, 2]), np.diff(smooth[:, 2])
    corr = [np.dot(np.roll(d_smooth, -k)[20:-20], d_true[20:-20]) for k in lags]
    assert lags[int(np.argmax(corr))] == 0


def test_raw_command_matches_the_root_motion():
    cols, _ = synthetic_clip("a", 300, speed=1.3, yaw_rate=0.5, lateral=0.2)
    raw = raw_command(cols["root_pos"], cols["root_quat"], 50.0)
    np.testing.assert_allclose(raw, cols["command"], atol=2e-3)
    assert np.allclose(raw[50:-50, 0], 1.3, atol=0.02) and np.allclose(
        raw[50:-50, 1], 0.2, atol=0.02
    )


# --- classes --------------------------------------------------------------------------------------


def _classify(spec: dict):
    spec = dict(spec)
    cols, _ = synthetic_clip(spec.pop("clip_id"), spec.pop("n"), **spec)
    cmd, _ = smooth_command(
        raw_command(cols["root_pos"], cols["root_quat"], 50.0), 50.0, CFG.command
    )
    return classify(np.hypot(cmd[:, 0], cmd[:, 1]), cols["contact"], 50.0, CFG.classify)


def test_clips_and_segments_are_classified_from_speed_duty_and_cycle():
    got = {s["clip_id"]: _classify(s) for s in gait_specs()}
    assert got["walk"].motion_class == "walk" and got["run"].motion_class == "run"
    assert got["stand"].motion_class == "stand" and got["stand"].cadence_spm is None
    assert got["walk"].cadence_spm == pytest.approx(110, rel=0.03)
    assert got["run"].cadence_spm == pytest.approx(165, rel=0.03)
    assert got["walk"].duty.mean() == pytest.approx(0.62, abs=0.02)
    mixed = got["walk_run"]
    assert mixed.motion_class == "mixed"
    assert [s["motion_class"] for s in mixed.segments] == ["walk", "run"]
    assert abs(mixed.segments[0]["stop"] - N // 2) < 0.5 * 50  # boundary within half a second


def _contacts(n: int, events: list[tuple[float, int, float]]) -> np.ndarray:
    """(n, 2) contacts at 50 Hz from (touchdown time, side or 2 for both feet, stance s)."""
    c = np.zeros((n, 2))
    for t, side, stance in events:
        a, b = round(t * 50), round((t + stance) * 50)
        for foot in (0, 1) if side == 2 else (side,):
            c[a:b, foot] = 1.0
    return c


def test_only_periodic_alternating_steps_make_walking_or_running():
    rng = np.random.default_rng(0)
    n = 500  # 10 s
    walking = [(0.1 + 0.55 * k, k % 2, 0.68) for k in range(18)]
    jumps = [(0.2 + 0.6 * k, 2, 0.3) for k in range(16)]  # both feet land together: no steps
    pivot = [(0.0, 0, 10.0)] + [(0.3 + t, 1, 0.15) for t in np.cumsum(rng.uniform(0.3, 1.2, 12))]
    dance_times = np.cumsum(rng.uniform(0.15, 0.9, 20))
    dance = [
        (float(t), int(s), 0.2) for t, s in zip(dance_times, rng.integers(0, 2, 20), strict=True)
    ]
    speed = {"walking": 1.0, "jumps": 0.3, "pivot": 0.05, "dance": 0.42, "skate": 3.0}
    skate = [(0.1 + 0.55 * k, k % 2, 0.68) for k in range(18)]  # 3 m/s at 109 steps/min: 1.65 m
    got = {
        name: classify(
            np.full(n, speed[name]), _contacts(n, events)[:n], 50.0, CFG.classify
        )
        for name, events in [("walking", walking), ("jumps", jumps), ("pivot", pivot),
                             ("dance", dance), ("skate", skate)]
    }  # fmt: skip
    assert got["walking"].motion_class == "walk"
    for name in ("jumps", "pivot", "dance", "skate"):
        assert got[name].motion_class == "other", (name, got[name].shares)
        assert got[name].shares["other"] > CFG.classify["max_other_share"]
    row = {"status": "ok", "motion_class": "other", "duration": 10.0, "speed_max": 0.4}
    reasons = reject_reasons(row, CFG)
    assert any("motion_class: other" in r for r in reasons)


def _standing_posture(n: int, g1, height=None, arm=None) -> Posture:
    q = np.tile(g1.default_qpos()[7:], (n, 1))
    if arm is not None:
        q[:, g1.joint_index("left_shoulder_pitch_joint")] += arm
    root = np.zeros((n, 3))
    root[:, 2] = 0.79 if height is None else height
    return Posture.of(root, q, g1)


def test_standing_is_standing_still_not_crouching_reaching_or_dancing():
    g1 = load_g1()
    n = 500  # 10 s at 50 Hz, both feet down, no speed
    t = np.arange(n) / 50.0
    speed, contact = np.zeros(n), np.ones((n, 2))
    still = classify(speed, contact, 50.0, CFG.classify, _standing_posture(n, g1))
    squat = 0.79 - 0.25 * np.clip(np.sin(np.pi * (t - 2) / 6), 0, None) * (t > 2) * (t < 8)
    cases = {
        "squats": _standing_posture(n, g1, height=squat),
        "reach": _standing_posture(n, g1, arm=-1.6 * ((t > 2) & (t < 9))),  # arm up and held
        "dance": _standing_posture(
            n, g1, arm=0.7 * np.sin(2 * np.pi * 1.2 * t) * ((t > 2) & (t < 8))
        ),
    }
    assert still.motion_class == "stand" and still.shares["stand"] == 1.0
    for name, posture in cases.items():
        got = classify(speed, contact, 50.0, CFG.classify, posture)
        assert got.motion_class == "other", (name, got.shares)
        assert (got.labels == OTHER).any() and (got.labels == STAND).any(), name
    # A small, slow arm movement while standing stays standing.
    small = _standing_posture(n, g1, arm=0.2 * np.sin(2 * np.pi * 0.2 * t))
    assert classify(speed, contact, 50.0, CFG.classify, small).motion_class == "stand"


def test_turning_in_place_is_locomotion_a_spin_on_one_foot_is_not():
    """Turning on the spot with the feet down (shuffles, a short pivot step) is "turn", which
    curation keeps; a spin on one foot, or turning with the arms overhead, is "other"."""
    g1 = load_g1()
    n = 400
    t = np.arange(n) / 50.0
    speed = np.zeros(n)
    yaw = np.where((t > 1) & (t < 7), 0.6, 0.0)
    feet = np.ones((n, 2))
    feet[(t > 3.0) & (t < 3.3), 1] = 0.0  # one short pivot step
    posture = _standing_posture(n, g1)
    turn = classify(speed, feet, 50.0, CFG.classify, posture, yaw)
    assert turn.motion_class in ("turn", "mixed") and turn.shares["turn"] > 0.6, turn.shares
    assert turn.shares["other"] == 0.0
    assert not [r for r in reject_reasons({"status": "ok", "motion_class": "turn",
                                           "duration": 8.0, "speed_max": 0.1}, CFG)
                if "motion_class" in r]  # fmt: skip
    # without the yaw rate the same clip is standing (the classes before turning existed)
    assert classify(speed, feet, 50.0, CFG.classify, posture).shares["turn"] == 0.0
    one_foot = feet.copy()
    one_foot[(t > 1) & (t < 7), 1] = 0.0  # spinning on the left foot
    spin = classify(speed, one_foot, 50.0, CFG.classify, posture, yaw)
    assert spin.shares["turn"] < 0.1 and spin.motion_class == "other", spin.shares
    arms_up = _standing_posture(n, g1, arm=-1.6 * ((t > 1) & (t < 7)))
    overhead = classify(speed, feet, 50.0, CFG.classify, arms_up, yaw)
    assert overhead.motion_class == "other", overhead.shares


def test_short_segments_merge_into_their_neighbour():
    labels = np.array([WALK] * 40 + [STAND] * 5 + [WALK] * 40 + [STAND] * 60)
    merged = merge_short(labels, 30)
    assert (merged[:85] == WALK).all() and (merged[85:] == STAND).all()


# --- mirroring ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def g1():
    return load_g1()


def test_mirroring_twice_is_the_identity_and_matches_the_reflection(g1):
    cols, _ = synthetic_clip("a", 200, speed=1.1, yaw_rate=0.6, lateral=0.15, seed=3)
    perm = body_permutation(BODY_ROLES)
    once = mirror_columns(cols, g1, perm)
    twice = mirror_columns(once, g1, perm)
    for name in cols:
        np.testing.assert_allclose(twice[name], cols[name], atol=1e-6, err_msg=name)
    # The mirrored command is the command of the mirrored root trajectory.
    np.testing.assert_allclose(
        raw_command(once["root_pos"], once["root_quat"], 50.0),
        raw_command(cols["root_pos"], cols["root_quat"], 50.0) * [1, -1, -1],
        atol=1e-4,
    )
    np.testing.assert_allclose(once["command"], cols["command"] * [1, -1, -1], atol=1e-6)
    # Root orientation: M R M with M = diag(1, -1, 1).
    m = np.diag([1.0, -1.0, 1.0])
    r = Rotation.from_quat(cols["root_quat"][:, [1, 2, 3, 0]]).as_matrix()
    r_m = Rotation.from_quat(once["root_quat"][:, [1, 2, 3, 0]]).as_matrix()
    np.testing.assert_allclose(r_m, m @ r @ m, atol=1e-5)
    # Left and right swap: the mirrored left hip is the reflected right hip, contacts swap.
    body, body_m = cols["body_pos"].reshape(200, -1, 3), once["body_pos"].reshape(200, -1, 3)
    li, ri = BODY_ROLES.index("left_hip"), BODY_ROLES.index("right_hip")
    np.testing.assert_allclose(body_m[:, li], body[:, ri] * [1, -1, 1], atol=1e-6)
    np.testing.assert_array_equal(once["contact"], cols["contact"][:, ::-1])
    np.testing.assert_allclose(once["joint_pos"], g1.mirror_joints(cols["joint_pos"]), atol=1e-7)


# --- the store ------------------------------------------------------------------------------------


@pytest.fixture
def store(tmp_path) -> ClipStore:
    s = ClipStore(tmp_path / "store")
    frames, clips = synthetic_batch(gait_specs())
    clips = pa.concat_tables([clips, clips_table([failed_row("broken")])])
    s.commit(frames, clips, [], {"stage": "retarget", "config_hash": "r" * 64})
    return s


def _rows(store: ClipStore, version=None) -> dict[str, dict]:
    return {r["clip_id"]: r for r in store.clips(version).to_pylist()}


def test_curate_classifies_rejects_with_reasons_and_mirrors(store):
    out = run_curate(store.root, CFG)
    assert out["store_version"] == 1 and out["changed"]
    rows = _rows(store)
    assert {k: rows[k]["motion_class"] for k in ("walk", "run", "stand", "walk_run")} == {
        "walk": "walk",
        "run": "run",
        "stand": "stand",
        "walk_run": "mixed",
    }
    # Rejected clips are kept, with their reasons; the failed retarget too.
    assert rows["skate"]["accepted"] is False
    assert rows["skate"]["reject_reasons"] == ["q_foot_skate_cm_s: 25 > 10 (max)"]
    assert rows["broken"]["reject_reasons"] == ["retarget_failed: IK diverged"]
    # Accepted clips get a mirrored copy linked to the original; rejected ones do not.
    mirrors = {r["mirror_of"]: r for r in rows.values() if r["mirror"]}
    assert set(mirrors) == {"walk", "run", "stand", "walk_run", "turn"}
    assert mirrors["turn"]["clip_id"] == "turn#mirror" and mirrors["turn"]["accepted"]
    assert split_of("turn#mirror", "turn") == split_of("turn")
    # Mirrored frames carry the reflected command; originals the smoothed one.
    frames = store.frames(1, columns=["clip_id", "command"], clip_ids=["turn", "turn#mirror"])
    by = {
        c: np.stack(
            frames.filter(pa.compute.equal(frames["clip_id"], c))["command"].to_numpy(
                zero_copy_only=False
            )
        )
        for c in ("turn", "turn#mirror")
    }
    np.testing.assert_allclose(by["turn#mirror"], by["turn"] * [1, -1, -1], atol=1e-6)
    assert abs(by["turn"][100:300, 2].mean() - 0.4) < 0.02
    assert "zero phase" in rows["turn"]["command_filter"]
    meta = store.version_info(1).metadata
    assert meta["stage"] == "curate" and meta["config"]["reject"]["max_speed_m_s"] == 4.5
    assert set(meta["input_sha256"]) == set(gait_specs_ids()) | {"broken"}


def test_one_set_changes_one_limit_and_a_mostly_rejected_source_says_so(store):
    from rich.console import Console

    from runlab.pipeline.curate.stage import render

    strict = load_curate_config(
        {"reject.feasibility.enabled": False, "reject.max.q_foot_skate_cm_s": 0.0}
    )
    rules = {r.column: r.max for r in strict.metric_rules}
    assert rules["q_foot_skate_cm_s"] == 0.0
    assert {k: v for k, v in rules.items() if k != "q_foot_skate_cm_s"} == {
        r.column: r.max for r in CFG.metric_rules if r.column != "q_foot_skate_cm_s"
    }
    out = run_curate(store.root, strict)
    skate = next(row for row in out["limits"] if row["column"] == "q_foot_skate_cm_s")
    assert skate["max"] == 0.0 and skate["failing"] == skate["n"] > 0
    assert skate["min_value"] <= skate["median"] <= skate["p90"] <= skate["max_value"] == 25.0
    assert out["sources"] and sum(out["sources"].values()) == len(_rows(store))
    console = Console(width=200, record=True)
    console.print(render(out))
    text = console.export_text()
    assert "curated clips rejected" in text and "q_foot_skate_cm_s" in text
    with pytest.raises(ConfigError, match="nearest: q_foot_skate_cm_s"):
        load_curate_config({"reject.max.q_foot_skate_cm": 1.0})


def test_the_physics_check_rejects_a_standing_start_that_falls(store):
    """The synthetic "stand" clip holds a pose the PD controller cannot: rejected, with the time;
    clips that open mid-stride are not judged."""
    run_curate(store.root, load_curate_config())
    rows = _rows(store)
    (reason,) = rows["stand"]["reject_reasons"]
    assert reason.startswith("feasibility: fell at") and "standing start" in reason
    assert rows["walk"]["accepted"] and rows["run"]["accepted"]
    assert "stand#mirror" not in rows


def gait_specs_ids() -> list[str]:
    return [s["clip_id"] for s in gait_specs()]


def test_curate_is_idempotent_and_a_new_setting_makes_a_version_that_diff_explains(store):
    run_curate(store.root, CFG)
    again = run_curate(store.root, CFG)
    assert not again["changed"] and again["store_version"] == 1
    strict = load_curate_config({"reject.max_speed_m_s": 2.5, "reject.feasibility.enabled": False})
    out = run_curate(store.root, strict)
    assert out["store_version"] == 2
    d = diff_versions(store, 1, 2)
    text = "\n".join(d["explanation"])
    assert "setting reject.max_speed_m_s: 4.5 → 2.5" in text
    assert "newly rejected run: speed_max_m_s: 2.8 > 2.5 (max)" in text
    assert set(d["removed"]) == {"run#mirror", "walk_run#mirror"}
    json.dumps(d)


def test_a_re_retargeted_clip_is_curated_again_and_its_mirror_replaced(store):
    run_curate(store.root, CFG)
    old_mirror = _rows(store)["walk#mirror"]["frames_sha256"]
    cols, row = synthetic_clip("walk", 300, speed=1.5, seed=42)
    store.commit(frames_table("walk", cols, 50.0), clips_table([row]), [], {"stage": "retarget"})
    plan = plan_curation(store.clips().to_pylist(), CFG)
    assert [r["clip_id"] for r in plan.to_curate] == ["walk"] and plan.remove == ["walk#mirror"]
    run_curate(store.root, CFG)
    rows = _rows(store)
    assert (
        rows["walk#mirror"]["n_frames"] == 300
        and rows["walk#mirror"]["frames_sha256"] != old_mirror
    )
    # An original that disappears takes its mirror with it.
    store.commit(frames_table("x", cols, 50.0).slice(0, 0), clips_table([]), ["turn"], {})
    assert plan_curation(store.clips().to_pylist(), CFG).remove == ["turn#mirror"]
    run_curate(store.root, CFG)
    assert "turn#mirror" not in _rows(store)


def test_the_curate_stage_writes_a_summary_and_histogram_png(tmp_path):
    from runlab.pipeline.curate import stage as curate_stage
    from runlab.stage_registry import STAGES, get_stage
    from runlab.stages import StageContext

    names = [s.name for s in STAGES]
    assert names.index("curate") == names.index("retarget") + 1
    assert get_stage("curate").requires == ("retarget",)
    s = ClipStore(tmp_path / "store")
    frames, clips = synthetic_batch(gait_specs()[:3])
    s.commit(frames, clips, [], {"stage": "retarget"})
    summary = curate_stage.run(StageContext(tmp_path, {"set": ["classify.min_segment_s=0.8"]}))
    assert summary["store_version"] == 1
    # walk, run, stand: the synthetic stand falls in the physics check, so no mirror
    assert summary["counts"]["mirrored"] == 2
    assert summary["counts"]["reject_reasons"] == {"feasibility": 1}
    png = summary["histogram_png"]
    assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    curate_stage.render(summary)
    json.dumps(summary)
    with pytest.raises(ConfigError, match=r"has no key 'reject\.nope'"):
        load_curate_config({"reject.nope": 1})


# --- the real chain -------------------------------------------------------------------------------


@pytest.mark.slow
def test_retarget_then_curate_on_the_small_fixtures(tmp_path):
    from runlab.datasets.queries import content_hash
    from runlab.pipeline.fixtures import clips as fixtures
    from runlab.pipeline.retarget.batch import run_retarget
    from runlab.pipeline.retarget.config import load_retarget_config
    from runlab.pipeline.sources.body_model import resolve_body_model_folder

    fixtures.generate_fixtures(tmp_path / "amass", small=True)
    folder, synthetic = resolve_body_model_folder(None, tmp_path)
    hashes = []
    for name in ("store", "again"):
        run_retarget(
            tmp_path / "amass",
            tmp_path / name,
            load_retarget_config(),
            folder,
            synthetic,
            backend="local",
            progress=False,
        )
        hashes.append(ClipStore(tmp_path / name).version_info(0).metadata["content_hash"])
    assert hashes[0] == hashes[1]  # same inputs and config: same content hash
    store = ClipStore(tmp_path / "store")
    out = run_curate(store.root, CFG)
    assert out["store_version"] == 1 and out["counts"]["mirrored"] >= 1
    classes = {r["motion_class"] for r in store.clips().to_pylist()}
    assert {"walk", "run"} <= classes
    run_curate(store.root, load_curate_config({"command.cutoff_hz": 1.5}))
    d = diff_versions(store, 1, 2)
    assert "setting command.cutoff_hz: 0.7 → 1.5" in d["explanation"]
    assert d["change_counts"]["frames"] == store.clips(2).num_rows
    assert content_hash(store, 0, recompute=True).ok


def test_self_contact_is_judged_by_depth_not_by_grazing():
    base = {"status": "ok", "motion_class": "walk", "duration": 10.0, "speed_max": 1.0}
    grazing = {**base, "q_self_collision_pct": 40.0, "q_self_collision_deep_pct": 0.0,
               "q_self_collision_depth_mm": 6.0}  # fmt: skip
    through = {**grazing, "q_self_collision_deep_pct": 20.0, "q_self_collision_depth_mm": 35.0}
    assert not [r for r in reject_reasons(grazing, CFG) if "self_collision" in r]
    reasons = [r for r in reject_reasons(through, CFG) if "self_collision" in r]
    assert len(reasons) == 1 and "q_self_collision_deep_pct" in reasons[0]
