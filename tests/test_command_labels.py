"""Command labels the generator trains on: smoothing and the intention lead."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.models.store_adapter import lead_commands, smooth_commands


def _start_from_standing(frames: int = 200, start: int = 80) -> np.ndarray:
    vx = np.clip((np.arange(frames) - start) / 50.0, 0.0, 1.0)  # 1 s ramp to 1 m/s
    return np.stack([vx, np.zeros(frames), np.zeros(frames)], -1)


def test_lead_zero_is_identity_and_length_is_kept():
    c = _start_from_standing()
    assert lead_commands(c, 50.0, 0.0) is c
    for lead in (0.1, 0.5, 10.0):  # longer than the clip: every frame takes the last label
        assert lead_commands(c, 50.0, lead).shape == c.shape


def test_lead_moves_the_start_of_motion_earlier_by_the_lead():
    c = _start_from_standing(start=80)
    led = lead_commands(c, 50.0, 0.5)
    first = lambda x: int(np.flatnonzero(x[:, 0] > 0)[0])  # noqa: E731
    assert first(c) - first(led) == 25
    np.testing.assert_array_equal(led[:-25], c[25:])
    np.testing.assert_array_equal(led[-25:], np.repeat(c[-1:], 25, 0))


def test_lead_after_smoothing_labels_standing_frames_with_the_coming_command():
    c = _start_from_standing(start=80)
    led = lead_commands(smooth_commands(c, 50.0, 0.3), 50.0, 0.5)
    assert led[70, 0] > 0.05  # 0.2 s before the ramp, the label already asks for motion
    assert smooth_commands(c, 50.0, 0.3)[70, 0] < led[70, 0]


def test_a_negative_lead_is_refused():
    with pytest.raises(ValueError, match="command_lead_s must be >= 0"):
        lead_commands(_start_from_standing(), 50.0, -0.1)
