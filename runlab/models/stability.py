"""Long open-loop rollouts (docs/metrics.md "Stability"): divergence, freeze and drift.

Every grid command is held for ``stability_s`` seconds from the data's standing frame and from
test frames. A rollout diverges when any z-score exceeds ``divergence_z``, a joint leaves its MJCF
range by more than ``joint_limit_margin``, or a value is not finite. It freezes when, after the
first 5 s, the rolling (``freeze_window_s``) leg-joint standard deviation drops below
``freeze_ratio`` of the data's at that gait speed (planar speed and yaw rate, see gait_speed);
cells whose data barely moves (below ``freeze_min_data_std``, e.g. standing) are not judged and
are counted as such. Drift is FD_win between the windows of 5-15 s and of 50-60 s of all
non-diverged rollouts, with its floor (5-15 s windows of two halves of the rollouts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from runlab.models.config import EvalConfig
from runlab.models.data import ClipArrays
from runlab.models.gait_metrics import rolling_std
from runlab.models.gait_speed import gait_speed
from runlab.models.metrics import FeatureScale, fd_with_floor, window_features

LEG_JOINTS = slice(0, 12)
SETTLE_S = 5.0
BOUND_TOL = 1e-3  # rad: a joint this close to its MJCF limit sits on the bound


def grid(cfg: EvalConfig) -> np.ndarray:
    """The grid commands (C, 3), vx-major: the data's cells when ``grid_cells`` names them, else
    every cell of the axes."""
    if cfg.grid_cells:
        return np.array(cfg.grid_cells, dtype=np.float64).reshape(-1, 3)
    return np.array(
        [(vx, vy, wz) for vx in cfg.grid_vx for vy in cfg.grid_vy for wz in cfg.grid_wz],
        dtype=np.float64,
    )


@dataclass(frozen=True)
class SpeedReference:
    """The data's rolling leg-joint std by :func:`gait_speed` bin. Bins are centred on multiples
    of the bin width (0, 0.25, 0.5, ... m/s: the command grid), so a grid speed is judged
    against data at that speed: with edges on the grid points instead, 0 and 0.25 m/s both read
    the [0, 0.25) bin, a mix of standing and 0.2 m/s strolling."""

    edges: np.ndarray
    std: np.ndarray  # NaN for empty bins

    def at(self, speed: float) -> float:
        centres = 0.5 * (self.edges[1:] + self.edges[:-1])
        ok = np.isfinite(self.std)
        if not ok.any():
            return float("nan")
        i = np.argmin(np.where(ok, np.abs(centres - speed), np.inf))
        return float(self.std[i])


def speed_reference(data: ClipArrays, window: int, bin_width: float = 0.25) -> SpeedReference:
    """Median rolling leg std per gait-speed bin, over steady windows only: a window whose
    commanded speed spans more than one bin (a start, a stop, a speed change) says nothing about
    how the legs move at one speed (with it, the 2 s windows around the fixtures' short standing
    spells made standing itself look like a 0.04 rad shuffle, so standing still at a zero command
    was judged frozen)."""
    stds, speeds = [], []
    for clip in data.clips:
        if clip.frames < window:
            continue
        g = gait_speed(clip.command)
        spread = maximum_filter1d(g, window, mode="nearest") - minimum_filter1d(
            g, window, mode="nearest"
        )
        steady = spread < bin_width
        stds.append(rolling_std(clip.joint_pos[:, LEG_JOINTS], window).mean(1)[steady])
        speeds.append(g[steady])
    half = 0.5 * bin_width
    if not stds or not sum(len(s) for s in stds):  # no steady window: nothing is judged
        edges = np.arange(-half, 2.5 + 2 * bin_width, bin_width)
        return SpeedReference(edges, np.full(len(edges) - 1, np.nan))
    s, v = np.concatenate(stds), np.concatenate(speeds)
    edges = np.arange(-half, max(v.max(), 2.5) + 2 * bin_width, bin_width)
    idx = np.clip(np.digitize(v, edges) - 1, 0, len(edges) - 2)
    med = np.array(
        [np.median(s[idx == i]) if (idx == i).any() else np.nan for i in range(len(edges) - 1)]
    )
    return SpeedReference(edges, med)


def divergence_causes(
    traj: np.ndarray, z: np.ndarray, lower: np.ndarray, upper: np.ndarray, cfg: EvalConfig
) -> dict[str, np.ndarray]:
    """(B,) flags per cause: non-finite values, |z| beyond the limit, a joint-limit breach; and
    (B, 29) which joints breached their limits."""
    q = traj[..., :29]
    with np.errstate(invalid="ignore"):
        m = cfg.joint_limit_margin
        # (B, 29); np.asarray: numpy types a reduction over an axis as a scalar or an array
        joints = np.asarray(((q < lower - m) | (q > upper + m)).any(axis=1))
        bound = (q <= lower + BOUND_TOL) | (q >= upper - BOUND_TOL)
        return {
            "at_bound": bound.any(axis=2).mean(axis=1),  # (B,) share of frames with a joint there
            "non_finite": ~np.isfinite(traj).all(axis=(1, 2)),
            "z_score": (np.abs(np.nan_to_num(z, nan=np.inf)) > cfg.divergence_z).any(axis=(1, 2)),
            "joint_limit": np.asarray(joints.any(axis=1)),
            "limit_joints": joints,
        }


def diverged(
    traj: np.ndarray, z: np.ndarray, lower: np.ndarray, upper: np.ndarray, cfg: EvalConfig
) -> np.ndarray:
    """(B,) per rollout: non-finite, |z| beyond the limit, or a joint-limit breach."""
    c = divergence_causes(traj, z, lower, upper, cfg)
    return c["non_finite"] | c["z_score"] | c["joint_limit"]


def frozen(
    traj: np.ndarray, commands: np.ndarray, ref: SpeedReference, fps: float, cfg: EvalConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(frozen, judged) per rollout."""
    window = int(cfg.freeze_window_s * fps)
    settle = int(SETTLE_S * fps)
    out, judged = np.zeros(len(traj), bool), np.zeros(len(traj), bool)
    for i, (x, c) in enumerate(zip(traj, commands, strict=True)):
        data_std = ref.at(float(gait_speed(c)))
        if not np.isfinite(data_std) or data_std < cfg.freeze_min_data_std:
            continue
        judged[i] = True
        std = rolling_std(np.nan_to_num(x[settle:, LEG_JOINTS]), window).mean(1)
        out[i] = bool(std[window // 2 : len(std) - window // 2].min() < cfg.freeze_ratio * data_std)
    return out, judged


def drift(
    traj: np.ndarray,
    ok: np.ndarray,
    scale: FeatureScale,
    fps: float,
    cfg: EvalConfig,
    n_max: int,
    seed: int,
) -> dict[str, float | int]:
    win, stride = int(cfg.window_s * fps), int(cfg.window_stride_s * fps)

    def feats(rows: np.ndarray, span: tuple[float, float]) -> np.ndarray:
        lo, hi = int(span[0] * fps), int(span[1] * fps) + 1
        parts = [window_features(x[lo:hi, :29], fps, win, stride) for x in traj[rows]]
        return scale(np.concatenate(parts)) if parts else np.zeros((0, 1))

    rows = np.flatnonzero(ok)
    if rows.size < 2:
        return {"fd": float("nan"), "floor": float("nan"), "n": 0, "rollouts": int(rows.size)}
    early, late = feats(rows, cfg.drift_early_s), feats(rows, cfg.drift_late_s)
    half = np.arange(rows.size) % 2 == 0
    early_a, early_b = feats(rows[half], cfg.drift_early_s), feats(rows[~half], cfg.drift_early_s)
    res = fd_with_floor(late, early_a, early_b, n_max, seed)
    full = fd_with_floor(late, early, early, n_max, seed)  # informative: late vs all early
    return {**res.as_dict(), "fd_vs_all_early": full.fd_a, "rollouts": int(rows.size)}
