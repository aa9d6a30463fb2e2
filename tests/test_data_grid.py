"""The evaluation grid shaped by the data, and which grid cells have data."""

from __future__ import annotations

import numpy as np
import pytest

from runlab.config import ConfigError
from runlab.models.config import config_from_raw
from runlab.models.data_grid import cell_coverage, data_grid, with_data_grid


def _commands(rng, n=20_000):
    """Backward to forward walking, sideways steps and turns, like a user's G1 dataset."""
    vx = rng.uniform(-1.0, 1.5, n)
    vy = np.where(rng.random(n) < 0.3, rng.uniform(-0.9, 0.9, n), 0.0)
    wz = np.where(rng.random(n) < 0.3, rng.uniform(-1.5, 1.5, n), 0.0)
    return np.stack([vx, vy, wz], 1)


def test_the_grid_follows_the_data_backward_lateral_and_turning():
    vx, vy, wz = data_grid(_commands(np.random.default_rng(0)))
    assert vx[0] == pytest.approx(-1.0) and vx[-1] == pytest.approx(1.5) and 0.0 in vx
    assert np.allclose(np.diff(vx), 0.25)
    assert vy == pytest.approx([-0.9, 0.0, 0.9]) and wz == pytest.approx([-1.5, 0.0, 1.5])
    forward_only = np.stack([np.linspace(0, 2.5, 5000), np.zeros(5000), np.zeros(5000)], 1)
    assert data_grid(forward_only) == (
        [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5], [0.0], [0.0],
    )  # fmt: skip


def test_the_config_switch_and_the_cells_with_data():
    commands = _commands(np.random.default_rng(1))
    fixed = config_from_raw({})
    assert with_data_grid(fixed, commands) is fixed  # the default keeps the fixed grid
    cfg = with_data_grid(config_from_raw({"eval": {"grid": "data"}}), commands)
    assert cfg.eval.grid_vx[0] < 0 and cfg.eval.grid_vy == pytest.approx((-0.9, 0.0, 0.9))
    cov = cell_coverage(commands, fixed.eval)  # the fixed grid on this data
    assert cov["cells"] == 99 and cov["cells_with_data"] < cov["cells"]
    assert [2.5, 0.0, 0.0] in cov["without_data"]  # nothing above 1.5 m/s in this data
    assert cov["data_range"]["vx"][0] == pytest.approx(-1.0, abs=0.01)
    with pytest.raises(ConfigError, match="grid must be"):
        config_from_raw({"eval": {"grid": "histogram"}})


def test_the_checks_run_on_the_cells_the_data_covers_jointly():
    """Data that walks backwards and data that turns hard, never both at once: the axes' product
    has the cell (-1, 0, 1.5), the checks do not."""
    from runlab.models.stability import grid

    n = 6000
    rng = np.random.default_rng(2)
    back = np.stack([rng.uniform(-1.0, 0.0, n), np.zeros(n), np.zeros(n)], 1)
    turn = np.stack([np.zeros(n), np.zeros(n), rng.uniform(-1.5, 1.5, n)], 1)
    cfg = with_data_grid(config_from_raw({"eval": {"grid": "data"}}), np.vstack([back, turn]))
    cells = {tuple(c) for c in grid(cfg.eval).round(6).tolist()}
    product = len(cfg.eval.grid_vx) * len(cfg.eval.grid_vy) * len(cfg.eval.grid_wz)
    assert (-1.0, 0.0, 0.0) in cells and (0.0, 0.0, 1.5) in cells and (0.0, 0.0, 0.0) in cells
    assert (-1.0, 0.0, 1.5) not in cells and len(cells) < product
    assert len(grid(config_from_raw({}).eval)) == 99  # the fixed grid: every cell of its axes
