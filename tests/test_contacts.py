"""Human foot-contact detection on synthetic contact patterns."""

from __future__ import annotations

import numpy as np

from runlab.pipeline.retarget.contacts import foot_contacts, hysteresis, runs

FPS = 50.0


def _foot(heights: np.ndarray, xs: np.ndarray) -> np.ndarray:
    pts = np.zeros((heights.size, 2, 3))
    pts[:, 0, 0] = xs
    pts[:, 1, 0] = xs + 0.14
    pts[:, 0, 2] = heights + 0.08  # ankle
    pts[:, 1, 2] = heights + 0.02  # toe ball
    return pts


def _gait(n_cycles: int, stance_frames: int, swing_frames: int, lift: float, step: float):
    heights, xs, truth = [], [], []
    x = 0.0
    for _ in range(n_cycles):
        heights += [0.0] * stance_frames
        xs += [x] * stance_frames
        truth += [True] * stance_frames
        phase = np.linspace(0, np.pi, swing_frames + 2)[1:-1]
        heights += list(lift * np.sin(phase))
        xs += list(x + step * (phase / np.pi))
        truth += [False] * swing_frames
        x += step
    return np.array(heights), np.array(xs), np.array(truth)


def _detect(heights, xs, **kw):
    params = dict(height_on=0.03, height_off=0.045, speed_on=0.35, speed_off=0.6, min_frames=2)
    params.update(kw)
    return foot_contacts(_foot(heights, xs), FPS, **params)[0]


def test_walking_pattern_is_recovered():
    heights, xs, truth = _gait(6, stance_frames=20, swing_frames=15, lift=0.12, step=0.7)
    mask = _detect(heights, xs)
    assert len(runs(mask)) == 6
    assert (mask == truth).mean() > 0.9


def test_ground_offset_does_not_matter():
    heights, xs, _truth = _gait(5, 20, 15, 0.12, 0.7)
    np.testing.assert_array_equal(_detect(heights, xs), _detect(heights + 0.37, xs))


def test_a_sliding_foot_is_not_in_contact():
    n = 100
    heights = np.zeros(n)
    xs = np.arange(n) / FPS * 1.5  # 1.5 m/s on the ground: skating, not standing
    assert not _detect(heights, xs).any()


def test_hysteresis_suppresses_chatter_near_threshold():
    n = 120
    heights = np.full(n, 0.2)
    heights[20:100] = 0.0
    heights[40:80] = 0.035 + 0.005 * np.sin(np.arange(40))  # between height_on and height_off
    xs = np.zeros(n)
    mask = _detect(heights, xs)
    assert runs(mask) == [(20, 100)]


def test_short_blips_are_dropped():
    heights = np.full(60, 0.3)
    heights[30] = 0.0
    xs = np.zeros(60)
    # The percentile ground is 0.3 here: only relative drops count, so use an explicit pattern.
    heights[:10] = 0.0
    mask = _detect(heights, xs, min_frames=3)
    assert not mask[30]


def test_hysteresis_switches_on_and_off():
    on = np.array([0, 1, 0, 0, 0, 0], dtype=bool)
    off = np.array([0, 0, 0, 1, 0, 0], dtype=bool)
    np.testing.assert_array_equal(hysteresis(on, off), [0, 1, 1, 0, 0, 0])


def test_flight_phase_leaves_both_feet_off():
    heights, xs, _truth = _gait(6, stance_frames=8, swing_frames=22, lift=0.18, step=1.0)
    mask = _detect(heights, xs)
    assert 0.2 < mask.mean() < 0.4
