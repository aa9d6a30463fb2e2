"""An evaluation grid shaped by the data: the commands its clips cover, not a fixed forward box.

A user's store may walk backwards, step sideways and turn where the fixtures do not; judging a
generator only on forward commands leaves that unjudged, and judging it where the data has no
frames asks for motion it never saw. ``data_grid`` takes each command axis over the central
``coverage`` of the training frames, snapped outwards to the fixed grid's step and always with
0, and the checks then run on the cells of those axes the data covers (``covered_cells``);
``cell_coverage`` says which cells of any grid have data.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from runlab.models.config import CMGConfig, EvalConfig

STEPS = (0.25, 0.3, 0.5)  # vx, vy, wz: the fixed grid's spacing
MIN_CELL_FRAMES = 25  # half a second of data near a cell's command counts as data there


def _axis(values: np.ndarray, step: float, coverage: float, sides_only: bool) -> list[float]:
    lo, hi = np.quantile(values, [(1 - coverage) / 2, (1 + coverage) / 2])
    lo_k, hi_k = min(int(np.round(lo / step)), 0), max(int(np.round(hi / step)), 0)
    # lateral and turning: the extremes and 0, as the fixed grid has; forward: every step
    ks = sorted({lo_k, 0, hi_k}) if sides_only else list(range(lo_k, hi_k + 1))
    return [round(k * step, 6) for k in ks]


def data_grid(commands: np.ndarray, coverage: float = 0.98) -> tuple[list[float], ...]:
    """(vx, vy, wz) grid values from (N, 3) training commands."""
    commands = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    return tuple(_axis(commands[:, i], STEPS[i], coverage, sides_only=i > 0) for i in range(3))


def covered_cells(commands: np.ndarray, vx, vy, wz) -> list[tuple[float, float, float]]:
    """The cells of the axes' product with at least MIN_CELL_FRAMES training frames within half
    a step: the commands the data has, jointly (walking backwards and turning hard at once is a
    cell of the product that data with each alone does not cover)."""
    commands = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    half = np.asarray(STEPS) / 2
    return [
        (float(a), float(b), float(c))
        for a in vx
        for b in vy
        for c in wz
        if int(np.all(np.abs(commands - (a, b, c)) <= half, axis=1).sum()) >= MIN_CELL_FRAMES
    ]


def with_data_grid(cfg: CMGConfig, commands: np.ndarray) -> CMGConfig:
    """``cfg`` with its evaluation grid from the data when ``[eval] grid = "data"``: the axes
    over the data's range, and the checks on the cells it covers (all cells if it covers none)."""
    if cfg.eval.grid != "data":
        return cfg
    vx, vy, wz = data_grid(commands, cfg.eval.grid_coverage)
    cells = covered_cells(commands, vx, vy, wz)
    ev: EvalConfig = dataclasses.replace(
        cfg.eval, grid_vx=tuple(vx), grid_vy=tuple(vy), grid_wz=tuple(wz), grid_cells=tuple(cells)
    )
    return dataclasses.replace(cfg, eval=ev)


def cell_coverage(commands: np.ndarray, ec: EvalConfig) -> dict[str, Any]:
    """Training frames within half a step of each grid cell's command, and which cells have
    at least MIN_CELL_FRAMES of them."""
    commands = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    cells: list[tuple[list[float], int]] = []
    for vx in ec.grid_vx:
        for vy in ec.grid_vy:
            for wz in ec.grid_wz:
                near = np.all(np.abs(commands - (vx, vy, wz)) <= np.asarray(STEPS) / 2, axis=1)
                cells.append(([vx, vy, wz], int(near.sum())))
    with_data = [c for c, n in cells if n >= MIN_CELL_FRAMES]
    return {
        "grid": ec.grid,
        "vx": list(ec.grid_vx),
        "vy": list(ec.grid_vy),
        "wz": list(ec.grid_wz),
        "cells": len(cells),
        "cells_with_data": len(with_data),
        "without_data": [c for c, n in cells if n < MIN_CELL_FRAMES],
        "judged_cells": len(ec.grid_cells) if ec.grid_cells else len(cells),
        "data_range": {
            axis: [float(np.min(commands[:, i])), float(np.max(commands[:, i]))]
            for i, axis in enumerate(("vx", "vy", "wz"))
        }
        if len(commands)
        else {},
    }
