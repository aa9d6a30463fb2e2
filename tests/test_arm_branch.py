"""The shoulder branch planner: an arm raised sideways past the roll limit goes up through
flexion, continuously, and the IK follows it onto the human's elbow."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.pipeline.retarget.arm_branch import arm_table, plan_branch
from runlab.robot import load_g1


@pytest.fixture(scope="module")
def left():
    return arm_table(load_g1(), "left")


def _direction(table, pitch, roll):
    i = int(np.argmin(np.abs(table.pitch - pitch)))
    j = int(np.argmin(np.abs(table.roll - roll)))
    return table.direction[i, j]


def test_a_sideways_raise_past_the_roll_limit_goes_up_through_flexion(left):
    down = _direction(left, 0.0, 0.0)  # hanging
    side = _direction(left, 0.0, np.pi / 2)  # horizontal, sideways
    side = side - (side @ down) * down
    side /= np.linalg.norm(side)
    angle = np.deg2rad(np.linspace(0, 160, 200))  # abduction in the frontal plane, 4 s at 50 Hz
    human = np.cos(angle)[:, None] * down + np.sin(angle)[:, None] * side
    path = plan_branch(left, human)
    got = np.array([_direction(left, p, r) for p, r in path])
    err = np.degrees(np.arccos(np.clip(np.einsum("tk,tk->t", got, human), -1, 1)))
    assert err[-1] < 10.0  # the overhead arm is reached ...
    assert path[-1, 0] < -2.5 and path[-1, 1] < 1.5  # ... through flexion, not by rolling
    best_by_roll = max(float(_direction(left, 0.0, r) @ human[-1]) for r in left.roll)
    assert np.degrees(np.arccos(best_by_roll)) > 25.0  # the roll branch alone could not
    steps = np.abs(np.diff(path, axis=0))
    cell = np.array([np.diff(left.pitch)[0], np.diff(left.roll)[0]])
    assert (steps <= 2 * cell + 1e-9).all()  # no jump: at most two grid cells a frame


def test_an_arm_that_hangs_stays_on_the_ordinary_branch(left):
    down = _direction(left, 0.0, 0.0)
    path = plan_branch(left, np.tile(down, (50, 1)))
    assert np.abs(path[:, 0]).max() < 0.2 and np.abs(path[:, 1]).max() < 0.2
