"""Metric definitions (docs/metrics.md): Fréchet distance, floors, window features, L_rec, gait."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.models.gait_metrics import anti_phase, stride_period, transition_speed
from runlab.models.metrics import (
    block_halves,
    command_cell,
    fd_with_floor,
    frechet_distance,
    l_rec,
    window_features,
)


def test_fd_of_a_set_with_itself_is_zero_and_grows_with_a_mean_shift():
    x = np.random.default_rng(0).normal(size=(4000, 8))
    assert frechet_distance(x, x) == pytest.approx(0.0, abs=1e-8)
    shifts = [frechet_distance(x, x + s) for s in (0.5, 1.0, 2.0)]
    np.testing.assert_allclose(shifts, [8 * 0.25, 8 * 1.0, 8 * 4.0], rtol=1e-9)


def test_fd_matches_the_closed_form_for_diagonal_gaussians():
    rng = np.random.default_rng(1)
    a = rng.normal(0.0, 1.0, (200_000, 2))
    b = rng.normal(1.0, 2.0, (200_000, 2))
    # |Δμ|² + Σ (σa − σb)² = 2 + 2
    assert frechet_distance(a, b) == pytest.approx(4.0, rel=0.02)


def test_fd_with_floor_uses_one_n_and_the_floor_is_small_for_one_distribution():
    rng = np.random.default_rng(2)
    ref = rng.normal(size=(6000, 5))
    half = block_halves(len(ref), 50)
    res = fd_with_floor(rng.normal(size=(9000, 5)), ref[half == 0], ref[half == 1], 20_000)
    assert res.n == 3000
    assert res.floor < 0.05 and res.fd < 0.05
    shifted = fd_with_floor(
        rng.normal(size=(9000, 5)) + 1.0, ref[half == 0], ref[half == 1], 20_000
    )
    assert shifted.ratio > 50


def test_fd_is_infinite_for_diverged_samples():
    x = np.ones((10, 3))
    x[0, 0] = np.nan
    assert frechet_distance(x, np.zeros((10, 3))) == float("inf")


def test_block_halves_alternate():
    np.testing.assert_array_equal(block_halves(6, 2), [0, 0, 1, 1, 0, 0])


def test_window_features_find_the_dominant_frequency():
    fps, f = 50.0, 2.0
    t = np.arange(300) / fps
    q = np.column_stack([np.sin(2 * np.pi * f * t), 0.1 * t])
    feats = window_features(q, fps, 50, 25)
    assert feats.shape == (11, 10)
    dom = feats[:, 8]  # dominant frequency of joint 0
    assert np.all(np.abs(dom - f) < 0.15)
    np.testing.assert_allclose(feats[:, 4], np.sqrt(0.5) * 2 * np.pi * f, rtol=0.05)  # RMS vel


def test_l_rec_averages_cells_uniformly_and_skips_sparse_ones():
    cells = [(0, 1, 1)] * 6 + [(1, 1, 1)] * 5 + [(2, 1, 1)] * 2
    err = np.r_[np.full(6, 1.0), np.full(5, 3.0), np.full(2, 100.0)]
    out = l_rec({1: err}, cells, min_segments=5, grid_cells=99)
    assert out["h1"] == pytest.approx(2.0)
    assert out["cells_used"] == 2 and out["cells_too_few"] == 1 and out["cells_skipped"] == 97


def test_command_cell_is_nearest():
    assert command_cell(
        np.array([1.1, 0.2, -0.4]), (0.0, 1.0, 2.0), (-0.3, 0.0, 0.3), (-0.5, 0.0, 0.5)
    ) == (1, 2, 0)


def test_stride_period_and_anti_phase():
    fps, period = 50.0, 1.1
    t = np.arange(500) / fps
    left = np.sin(2 * np.pi * t / period)
    right = np.sin(2 * np.pi * (t / period - 0.5))
    assert stride_period(left, fps) == pytest.approx(period, abs=0.03)
    assert anti_phase(left, right, period, fps) == pytest.approx(0.5, abs=0.03)
    assert np.isnan(stride_period(np.zeros(500), fps))


def test_transition_speed_interpolates_the_crossing():
    assert transition_speed([1.0, 2.0, 3.0], [0.6, 0.55, 0.45]) == pytest.approx(2.5)
    assert np.isnan(transition_speed([1.0, 2.0], [0.6, 0.55]))
    assert transition_speed([1.0, 1.5, 2.0], [0.6, np.nan, 0.4]) == pytest.approx(1.5)


def test_stance_model_learns_contacts_from_foot_kinematics():
    from runlab.models.gait_metrics import FootTrack
    from runlab.models.stance import StanceModel

    fps, t = 50.0, np.arange(1000) / 50.0
    phase = np.stack([2 * np.pi * t, 2 * np.pi * t + np.pi], axis=1)
    z = 0.05 * np.maximum(0.0, np.sin(phase)) - 0.7  # feet lift in half of each stride
    pos = np.zeros((1000, 2, 3))
    pos[:, :, 0], pos[:, :, 2] = 0.3 * np.cos(phase), z
    track = FootTrack(z, pos, np.gradient(pos, 1 / fps, axis=0))
    contact = (np.sin(phase) <= 0.05).astype(float)
    model = StanceModel.fit([track], [contact], fps)
    assert (model.predict(track, fps) == (contact > 0.5)).mean() > 0.95


def test_speed_reference_uses_steady_windows_so_standing_still_is_not_judged_frozen():
    from runlab.models.config import EvalConfig
    from runlab.models.data import Clip, ClipArrays
    from runlab.models.stability import frozen, speed_reference
    from runlab.robot import load_g1

    fps, t = 50.0, np.arange(400) / 50.0
    walking = t >= 1.5  # 1.5 s of standing, then 6.5 s of walking at 1 m/s
    q = np.zeros((400, 29))
    q[:, :12] = 0.3 * np.sin(2 * np.pi * 1.8 * t)[:, None] * walking[:, None]
    cmd = np.c_[walking.astype(float), np.zeros(400), np.zeros(400)]
    clip = Clip("c", q, np.gradient(q, 1 / fps, axis=0), cmd)
    ref = speed_reference(ClipArrays((clip,), fps, load_g1().joint_names), window=100)
    assert np.isnan(ref.std[0]) or ref.std[0] < 0.02  # no steady standing window moves the legs
    assert ref.at(1.0) > 0.15  # the walking bin sees the 0.3 rad swing
    cfg = EvalConfig()
    still = np.zeros((1, 600, 58))
    frz, judged = frozen(still, np.zeros((1, 3)), ref, fps, cfg)
    assert not judged[0]  # standing still at a zero command is not a freeze
    frz, judged = frozen(still, np.array([[1.0, 0.0, 0.0]]), ref, fps, cfg)
    assert judged[0] and frz[0]  # standing still at 1 m/s is


def test_speed_reference_bins_are_centred_on_the_command_grid():
    """Standing and a 0.25 m/s stroll are different references: 0 m/s reads standing only."""
    from runlab.models.data import Clip, ClipArrays
    from runlab.models.stability import speed_reference
    from runlab.robot import load_g1

    fps, t = 50.0, np.arange(500) / 50.0
    clips = []
    for i, (speed, amp) in enumerate([(0.0, 0.0), (0.24, 0.1), (0.5, 0.2)]):
        q = np.zeros((500, 29))
        q[:, :12] = amp * np.sin(2 * np.pi * 1.5 * t)[:, None]
        cmd = np.c_[np.full(500, speed), np.zeros(500), np.zeros(500)]
        clips.append(Clip(f"c{i}", q, np.gradient(q, 1 / fps, axis=0), cmd))
    ref = speed_reference(ClipArrays(tuple(clips), fps, load_g1().joint_names), window=100)
    assert ref.at(0.0) < 0.01  # standing only, not the 0.24 m/s stroll
    assert ref.at(0.25) == pytest.approx(0.1 / np.sqrt(2), rel=0.05)  # the stroll
    assert ref.at(0.5) == pytest.approx(0.2 / np.sqrt(2), rel=0.05)
