"""The rollout view from MCAP episode logs: load_rollouts reads them, record_rollout draws them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runlab.review import blueprint as bp
from runlab.review.config import load_review_config
from runlab.review.robot_model import geometry_from_config
from runlab.review.rollout_view import load_rollouts, record_rollout
from runlab.review.verify import rrd_contents, verify_rrd
from runlab.robot import load_g1
from runlab.sim.episode import EpisodeLog
from runlab.sim.mcap_log import EpisodeFileError, write_episode

CONFIG = load_review_config()


@pytest.fixture(scope="module")
def g1():
    return load_g1()


def _walk(g1, name: str, n: int = 30) -> EpisodeLog:
    """A robot sliding forward on its default pose, a reference that differs by a residual."""
    rng = np.random.default_rng(len(name))
    q = np.tile(g1.default_qpos(), (n, 1))
    q[:, 0] = np.linspace(0, 0.6, n)
    nj = len(g1.joint_names)
    done = np.zeros(n, bool)
    done[-1] = True
    return EpisodeLog(
        name=name, fps=50.0, joint_names=g1.joint_names, time=np.arange(n) / 50.0, qpos=q,
        qvel=np.zeros((n, nj + 6)), joint_torque=rng.normal(size=(n, nj)),
        q_ref=q[:, 7:] + 0.05, qd_ref=np.zeros((n, nj)), command=np.tile([1.0, 0, 0], (n, 1)),
        velocity=np.tile([0.9, 0.05, 0], (n, 1)), actor_obs=rng.normal(size=(n, 12)),
        critic_obs=rng.normal(size=(n, 20)), action=rng.normal(0, 0.1, (n, nj)),
        joint_target=q[:, 7:], reward=np.linspace(0, 1, n),
        reward_terms={"tracking": np.linspace(0, 1, n), "energy": -np.ones(n)}, done=done,
        fell=False, meta={"variant": "residual", "seed": 0, "randomize": False},
    )  # fmt: skip


def test_mcap_episodes_to_verified_rollout_recordings(tmp_path, g1):
    logs = tmp_path / "episodes"
    for name in ("ep1", "ep0"):
        write_episode(logs / f"{name}.mcap", _walk(g1, name))
    rollouts = load_rollouts(logs)
    assert [r.name for r in rollouts] == ["ep0", "ep1"]
    assert [r.name for r in load_rollouts([logs / "ep1.mcap", str(logs / "ep0.mcap")])] == [
        "ep1",
        "ep0",
    ]
    geometry = geometry_from_config(g1.mj_model, CONFIG)
    out = record_rollout(tmp_path / "ep0.rrd", rollouts[0], geometry, g1, CONFIG)
    verify_rrd(out["path"])
    assert out["frames"] == 30 and out["rewards"] == ["energy", "total", "tracking"]
    contents = rrd_contents(out["path"])
    for path in (f"/{bp.ROLLOUT_ROBOT}/pelvis", f"/{bp.ROLLOUT_GHOST}/pelvis"):
        assert contents[path].rows == 30
    assert {f"/{bp.VELOCITY}/{a}" for a in ("vx", "vy", "wz")} <= set(contents)
    assert {f"/{bp.REWARDS}/{t}" for t in ("tracking", "energy", "total")} <= set(contents)
    assert contents[f"/{bp.ROLLOUT_INFO}"].static


def test_load_rollouts_reports_a_bad_file(tmp_path):
    (tmp_path / "bad.mcap").write_text("not mcap")
    with pytest.raises(EpisodeFileError, match=r"bad\.mcap: not an MCAP file"):
        load_rollouts(tmp_path)
    with pytest.raises(FileNotFoundError):
        load_rollouts(tmp_path / "missing.mcap")


def test_review_stage_records_the_eval_policy_ramp_and_turn_episodes(tmp_path, g1):
    import json

    from runlab.review.review_stage import _rollout_recordings
    from runlab.stages import StageContext

    ctx = StageContext(tmp_path / "data", {})
    geometry = geometry_from_config(g1.mj_model, CONFIG)
    assert _rollout_recordings(ctx, tmp_path / "out", g1, geometry, CONFIG)[0] == []
    run = tmp_path / "eval"
    for name in ("ramp-0", "turn-0", "speed_1.0-0", "ramp-1"):  # config: ramp + turn, 1 each
        path = run / "run" / "mcap" / "randomization_off" / f"{name}.mcap"
        write_episode(path, _walk(g1, f"run_{name}"))
    ctx.summaries.mkdir(parents=True)
    ctx.summary_path("eval-policy").write_text(json.dumps({"run_dir": str(run)}))
    done, note = _rollout_recordings(ctx, tmp_path / "out", g1, geometry, CONFIG)
    assert note is None
    broken = run / "run" / "mcap" / "randomization_on" / "ramp-0.mcap"
    broken.parent.mkdir(parents=True)
    broken.write_bytes(b"not an mcap file")
    again, note = _rollout_recordings(ctx, tmp_path / "out2", g1, geometry, CONFIG)
    assert len(again) == 2 and str(broken) in note  # named, skipped, the others still recorded
    names = sorted(Path(r["path"]).name for r in done)
    assert names == ["randomization_off-ramp-0.rrd", "randomization_off-turn-0.rrd"]
    for r in done:
        verify_rrd(r["path"])
