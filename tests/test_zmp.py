"""The reference's zero-moment point against the support polygon, checked against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.pipeline.retarget.zmp import (
    GRAVITY,
    signed_distance,
    support_margins,
    zero_moment_point,
    zmp_metrics,
)

FPS = 50.0
SQUARE = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])


def _soles(n: int, lifted: np.ndarray | None = None) -> np.ndarray:
    """(n, 2, 4, 3): both feet's sole points on one 0.2 m square on the floor."""
    pts = np.zeros((n, 2, 4, 3))
    pts[..., :2] = SQUARE
    if lifted is not None:
        pts[lifted, :, :, 2] = 0.3
    return pts


def test_signed_distance_inside_outside_and_degenerate():
    assert signed_distance(np.array([0.0, 0.0]), SQUARE) == pytest.approx(0.1)
    assert signed_distance(np.array([0.05, 0.0]), SQUARE) == pytest.approx(0.05)
    assert signed_distance(np.array([0.3, 0.0]), SQUARE) == pytest.approx(-0.2)
    assert signed_distance(np.array([0.2, 0.2]), SQUARE) == pytest.approx(-np.sqrt(0.02))
    line = np.array([[0.0, 0.0], [0.1, 0.0]])  # a foot edge: no area
    assert signed_distance(np.array([0.0, 0.1]), line) == pytest.approx(-0.1)


def test_zmp_of_a_swaying_com_matches_the_cart_table_formula():
    t = np.arange(250) / FPS
    h, amp, omega = 0.75, 0.02, 2 * np.pi * 0.8
    com = np.column_stack([amp * np.sin(omega * t), np.zeros_like(t), np.full_like(t, h)])
    zmp, defined = zero_moment_point(com, FPS)
    expected = amp * np.sin(omega * t) * (1 + h * omega**2 / GRAVITY)
    inner = slice(10, -10)
    assert defined.all()
    np.testing.assert_allclose(zmp[inner, 0], expected[inner], atol=0.03 * amp * 3)
    assert np.abs(zmp[:, 1]).max() < 1e-12


def test_a_still_com_over_the_foot_is_feasible_and_a_fast_sway_is_not():
    n = 250
    t = np.arange(n) / FPS
    still = np.tile([0.0, 0.0, 0.75], (n, 1))
    m = zmp_metrics(still, _soles(n), FPS)
    assert m["zmp_inside_pct"] == 100.0 and m["zmp_margin_median_mm"] == pytest.approx(100, abs=1)
    sway = still.copy()
    sway[:, 0] = 0.05 * np.sin(2 * np.pi * 1.5 * t)  # the CoM itself never leaves the square
    dyn, static = support_margins(sway, _soles(n), FPS)
    assert (static > 0).all()
    assert (dyn < 0).mean() > 0.4  # the floor would have to push outside the feet
    assert zmp_metrics(sway, _soles(n), FPS)["zmp_inside_pct"] < 60


def test_frames_in_flight_or_without_a_foot_down_are_not_judged():
    n = 100
    t = np.arange(n) / FPS
    com = np.tile([0.0, 0.0, 0.75], (n, 1))
    flight = (t > 0.8) & (t < 1.2)
    tau = np.where(flight, t - 0.8, 0.0)
    com[:, 2] += np.where(flight, 1.0 * tau - 0.5 * GRAVITY * tau**2, 0.0)  # a 0.4 s hop
    lifted = flight.copy()
    dyn, _ = support_margins(com, _soles(n, lifted), FPS)
    assert dyn.size <= n - lifted.sum()
    assert np.isfinite(dyn).all()
