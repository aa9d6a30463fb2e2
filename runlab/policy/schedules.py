"""The fixed command schedules of the evaluation (docs/metrics.md): constant speeds across the
range, a 0 → peak → 0 m/s ramp and a turn. Each is a (T, 3) array of (vx, vy, ωz) per control
step."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def eval_schedules(ecfg: dict[str, Any], steps: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for v in ecfg["speeds"]:
        c = np.zeros((steps, 3))
        c[:, 0] = v
        out[f"speed_{v:.1f}"] = c
    half = steps / 2.0
    t = np.arange(steps)
    ramp = np.zeros((steps, 3))
    ramp[:, 0] = float(ecfg["ramp_peak"]) * (1.0 - np.abs(t - half) / half)
    out["ramp"] = ramp
    turn = np.zeros((steps, 3))
    turn[:, 0], turn[:, 2] = ecfg["turn"]["vx"], ecfg["turn"]["wz"]
    out["turn"] = turn
    return out


def table_schedule(table: np.ndarray):
    """``env.set_command_schedule`` callable over a per-environment (N, T, 3) table."""
    tab = torch.as_tensor(table, dtype=torch.float32)
    rows = torch.arange(tab.shape[0])
    last = tab.shape[1] - 1

    def schedule(steps: torch.Tensor) -> torch.Tensor:
        i = steps.clamp(max=last).cpu()
        return tab[rows, i].to(steps.device)

    return schedule
