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


def test_a_slowed_walk_has_the_same_path_at_a_fraction_of_the_speed():
    from runlab.models.slow_clips import slowed, with_slow_clips

    walk = _gait(4.0)
    slow = slowed(walk, 2.0)
    assert len(slow.joint_pos) == 2 * (len(walk.joint_pos) - 1) + 1
    np.testing.assert_allclose(slow.joint_pos[::2], walk.joint_pos)  # the same poses, in order
    np.testing.assert_allclose(slow.command, 0.5 * walk.command[:1].repeat(len(slow.command), 0))
    fd = np.gradient(slow.joint_pos, 1 / FPS, axis=0)[2:-2]
    assert np.abs(fd - slow.joint_vel[2:-2]).max() < 0.05 * np.abs(slow.joint_vel).max()
    jog = _gait(4.0, phase=0.5)
    jog.contact[::3] = 0.0  # both feet off in a third of the frames: a flight phase
    fast = Clip("fast", walk.joint_pos, walk.joint_vel, 3.0 * walk.command, walk.contact)
    data = ClipArrays((walk, jog, fast), FPS, (), {})
    out, added = with_slow_clips(data, (1.5, 2.0), max_speed=1.2)
    assert added == 2 and [c.clip_id for c in out.clips[3:]] == ["gait0.0@slow1.5", "gait0.0@slow2"]
