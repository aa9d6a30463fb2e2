"""Synthetic starts out of the standing frame: where they begin, join and how they move."""

from __future__ import annotations

import numpy as np

from runlab.joints import NUM_JOINTS
from runlab.models.data import Clip, ClipArrays
from runlab.models.start_clips import opens_still, with_start_clips

FPS = 50.0


def _gait(seconds: float, phase: float = 0.0, still_s: float = 0.0) -> Clip:
    """Joints swinging at 1 Hz around 0.3 rad (after ``still_s`` at rest), command 1 m/s."""
    t = np.arange(round(seconds * FPS)) / FPS
    moving = np.clip(t - still_s, 0.0, None)
    amp = np.where(t < still_s, 0.0, 0.4)[:, None]
    q = 0.3 + amp * np.sin(2 * np.pi * moving[:, None] + phase + np.arange(NUM_JOINTS) * 0.1)
    qd = np.gradient(q, 1 / FPS, axis=0)
    command = np.tile([1.0, 0.0, 0.0], (len(t), 1))
    return Clip(f"gait{phase}", q, qd, command, np.ones((len(t), 2)))


def test_a_start_holds_the_standing_frame_then_fades_into_the_nearest_frame():
    standing = np.concatenate([np.full(NUM_JOINTS, 0.3), np.zeros(NUM_JOINTS)])
    gait = _gait(6.0, phase=1.0)
    data = ClipArrays((gait,), FPS, tuple(f"j{i}" for i in range(NUM_JOINTS)), {})
    out, added = with_start_clips(data, standing, hold_s=0.3, blend_s=1.0, follow_s=2.0)
    assert added == 1 and len(out.clips) == 2
    start = out.clips[1]
    hold, blend = 15, 50
    np.testing.assert_allclose(start.joint_pos[:hold], 0.3)
    np.testing.assert_allclose(start.joint_vel[:hold], 0.0)
    assert len(start.joint_pos) == hold + blend + 100
    np.testing.assert_allclose(start.command, 1.0 * (np.arange(3) == 0) * np.ones((165, 3)))
    # the join: the gait frame nearest the standing frame, reached at the end of the fade
    last = len(gait.joint_pos) - blend - 100
    join = int(np.argmin(np.sum((gait.joint_pos[:last] - 0.3) ** 2, axis=1)))
    np.testing.assert_allclose(start.joint_pos[hold + blend], gait.joint_pos[join + blend])
    # velocities are the derivative of the positions (central differences, 50 fps)
    fd = (start.joint_pos[2:] - start.joint_pos[:-2]) * FPS / 2
    assert np.abs(fd - start.joint_vel[1:-1]).max() < 0.05 * np.abs(start.joint_vel).max()


def test_clips_that_open_still_and_clips_too_short_get_no_start():
    standing = np.concatenate([np.full(NUM_JOINTS, 0.3), np.zeros(NUM_JOINTS)])
    recorded_start = _gait(6.0, still_s=1.0)
    assert opens_still(recorded_start, FPS) and not opens_still(_gait(6.0), FPS)
    data = ClipArrays((recorded_start, _gait(2.0)), FPS, (), {})
    out, added = with_start_clips(data, standing, hold_s=0.3, blend_s=1.0, follow_s=2.0)
    assert added == 0 and out.clips == data.clips


def test_the_standing_frame_is_one_the_pd_can_hold():
    """The stillest still frame unless it falls under zero residual; then the next that holds;
    the robot's default pose when none does."""
    from runlab.models.data import Split
    from runlab.models.train_cmg import standing_frame
    from runlab.robot import load_g1
    from runlab.sim.feasibility import poses_hold

    g1 = load_g1()
    names, default = g1.joint_names, g1.default_qpos()[7:]
    straight = default.copy()  # straight knees, hips and ankles at zero: falls in about a second
    for side in ("left", "right"):
        for joint, value in (("knee", 0.05), ("hip_pitch", 0.0), ("ankle_pitch", 0.0)):
            straight[names.index(f"{side}_{joint}_joint")] = value

    def still_clip(name: str, pose: np.ndarray, speed: float) -> Clip:
        q = np.repeat(pose[None], 50, axis=0)
        return Clip(name, q, np.full_like(q, speed), np.zeros((50, 3)), np.ones((50, 2)))

    def split(*clips: Clip) -> Split:
        data = ClipArrays(clips, FPS, names, {})
        return Split(data, data, data)

    both = split(still_clip("straight", straight, 0.0), still_clip("bent", default, 0.01))
    np.testing.assert_allclose(standing_frame(both, 5.0)[:NUM_JOINTS], straight)  # no check
    np.testing.assert_allclose(standing_frame(both, 5.0, poses_hold)[:NUM_JOINTS], default)
    fallback = standing_frame(split(still_clip("straight", straight, 0.0)), 5.0, poses_hold)
    np.testing.assert_allclose(fallback, np.concatenate([default, np.zeros(NUM_JOINTS)]))


def test_start_and_standing_settings_are_checked_before_training():
    import pytest

    from runlab.config import ConfigError
    from runlab.models.config import load_cmg_config

    for override, message in [
        ("train.start_clips=sometimes", "start_clips must be one of"),
        ("train.start_blend_s=0", "start_blend_s > 0"),
        ("train.standing_hold_s=-1", "standing_hold_s must be >= 0"),
    ]:
        with pytest.raises(ConfigError, match=message):
            load_cmg_config("cmg.toml", [override])
