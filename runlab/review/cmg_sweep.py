"""What a CMG sweep view shows, as arrays: generated motion for a command ramp and a command
grid, and stored data windows at the same commands.

The view itself (``cmg_view``) takes these arrays, so it draws any generator's output (or a
synthetic one in tests); ``generate_sweep`` fills them from a trained generator through its
batched open-loop rollout (``runlab.models.rollout``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from runlab.review.clip_data import ReviewError
from runlab.review.config import ReviewConfig


@dataclass(frozen=True)
class MotionLane:
    """One robot's motion: joints (T, 29) under commands (T, 3). The root is stored data's own
    when known; a generator makes joints only, so its root is integrated from the command."""

    label: str
    joint_pos: np.ndarray
    command: np.ndarray
    root_pos: np.ndarray | None = None  # (T, 3)
    root_quat: np.ndarray | None = None  # (T, 4) w x y z

    @property
    def n_frames(self) -> int:
        return int(self.joint_pos.shape[0])


@dataclass(frozen=True)
class CMGSweep:
    fps: float
    ramp: MotionLane
    grid: tuple[MotionLane, ...]  # generated, one per grid command
    data: tuple[MotionLane | None, ...]  # a stored window per grid command (None: none close)
    source: dict[str, Any] = field(default_factory=dict)  # what generated it


def ramp_commands(peak: float, seconds: float, fps: float) -> np.ndarray:
    """(T, 3): vx rising linearly 0 -> peak and back to 0 (vy = ωz = 0), as the paper's sweep."""
    n = max(2, round(seconds * fps))
    cmd = np.zeros((n, 3))
    cmd[:, 0] = peak * (1.0 - np.abs(np.linspace(-1.0, 1.0, n)))
    return cmd


def grid_commands(config: ReviewConfig) -> np.ndarray:
    """(K, 3) every (vx, vy, ωz) combination of the configured grid, vx fastest-varying last."""
    c = config.section("cmg")
    return np.array(
        [(vx, vy, wz) for vy in c["grid_vy"] for wz in c["grid_wz"] for vx in c["grid_vx"]],
        dtype=np.float64,
    )


def integrate_root(command: np.ndarray, fps: float, height: float) -> tuple[np.ndarray, np.ndarray]:
    """A planar root path from heading-frame commands: yaw += ωz dt, position += R(yaw) v dt, at a
    constant height. Only for display: a kinematic generator has no root dynamics."""
    dt = 1.0 / fps
    yaw = np.concatenate([[0.0], np.cumsum(command[:-1, 2]) * dt])
    c, s = np.cos(yaw), np.sin(yaw)
    vel = np.column_stack(
        [c * command[:, 0] - s * command[:, 1], s * command[:, 0] + c * command[:, 1]]
    )
    xy = np.concatenate([[[0.0, 0.0]], np.cumsum(vel[:-1], axis=0) * dt])
    pos = np.column_stack([xy, np.full(len(command), height)])
    quat = np.column_stack(
        [np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)]
    )
    return pos, quat


def _yaw(quat_wxyz: np.ndarray) -> float:
    w, x, y, z = quat_wxyz
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def anchored(root_pos: np.ndarray, root_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A stored root path moved to start at the origin, heading +x (yaw removed at frame 0)."""
    yaw = _yaw(root_quat[0])
    c, s = np.cos(-yaw), np.sin(-yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    start = np.array([root_pos[0, 0], root_pos[0, 1], 0.0])
    pos = (root_pos - start) @ rot.T
    qz = np.array([np.cos(-yaw / 2), 0.0, 0.0, np.sin(-yaw / 2)])
    w0, _, _, z0 = qz
    w, x, y, z = root_quat.T
    quat = np.column_stack(
        [
            w0 * w - z0 * z,
            w0 * x - z0 * y,
            w0 * y + z0 * x,
            w0 * z + z0 * w,
        ]
    )  # qz * q for a pure-z qz
    return pos, quat


def data_windows(
    clip_ids: list[str],
    clips: list[dict[str, np.ndarray]],
    commands: np.ndarray,
    n_frames: int,
    tolerance: np.ndarray,
    stride: int = 5,
) -> list[MotionLane | None]:
    """For each command, the stored window of ``n_frames`` whose mean command is closest to it
    (scaled by ``tolerance``), or None if no window is within tolerance on every axis."""
    tol = np.asarray(tolerance, dtype=np.float64)
    best: list[tuple[float, int, int] | None] = [None] * len(commands)
    for ci, cols in enumerate(clips):
        cmd = cols["command"].astype(np.float64)
        if len(cmd) < n_frames:
            continue
        csum = np.concatenate([np.zeros((1, 3)), np.cumsum(cmd, axis=0)])
        starts = np.arange(0, len(cmd) - n_frames + 1, stride)
        means = (csum[starts + n_frames] - csum[starts]) / n_frames  # (W, 3)
        for k, target in enumerate(commands):
            gap = np.abs(means - target) / tol
            ok = (gap <= 1.0).all(axis=1)
            if not ok.any():
                continue
            score = np.where(ok, np.linalg.norm(gap, axis=1), np.inf)
            w = int(np.argmin(score))
            held = best[k]
            if held is None or score[w] < held[0]:
                best[k] = (float(score[w]), ci, int(starts[w]))
    out: list[MotionLane | None] = []
    for pick in best:
        if pick is None:
            out.append(None)
            continue
        _, ci, s = pick
        cols = clips[ci]
        sl = slice(s, s + n_frames)
        pos, quat = anchored(
            cols["root_pos"][sl].astype(np.float64), cols["root_quat"][sl].astype(np.float64)
        )
        out.append(
            MotionLane(
                f"data {clip_ids[ci]} @ {s}", cols["joint_pos"][sl], cols["command"][sl], pos, quat
            )
        )
    return out


def store_windows(
    store, version, commands: np.ndarray, n_frames: int, tolerance: np.ndarray
) -> list[MotionLane | None]:
    """``data_windows`` over a store version's accepted clips and mirrors."""
    from runlab.datasets.arrays import read_arrays

    arrays = read_arrays(store, version, ("root_pos", "root_quat", "joint_pos", "command"))
    clips = [arrays.clip(i) for i in range(arrays.n_clips)]
    return data_windows(arrays.clip_ids, clips, commands, n_frames, tolerance)


def generate_sweep(gen, config: ReviewConfig, joint_names: tuple[str, ...]):
    """Ramp and grid lanes from a trained generator (``runlab.models.checkpoint.Generator``),
    all from its standing frame, in one batched rollout each."""
    from runlab.models.rollout import rollout

    names = tuple(gen.meta.get("joint_names") or joint_names)
    if names != tuple(joint_names):
        raise ReviewError("the generator's joint order differs from the G1's MJCF order")
    c = config.section("cmg")
    fps = float(gen.meta.get("fps", 50.0))
    start = gen.standing.detach().cpu().numpy().astype(np.float64)[None]
    ramp_cmd = ramp_commands(float(c["ramp_peak"]), float(c["ramp_s"]), fps)
    ramp_q = rollout(gen, start, ramp_cmd[None], seed=int(c["seed"]))[0, 1:, :29]
    grid = grid_commands(config)
    n = max(2, round(float(c["grid_s"]) * fps))
    grid_cmd = np.repeat(grid[:, None], n, axis=1)
    grid_q = rollout(gen, np.repeat(start, len(grid), 0), grid_cmd, seed=int(c["seed"]))[:, 1:, :29]
    ramp = MotionLane("ramp", ramp_q, ramp_cmd)
    lanes = tuple(MotionLane(_label(g), grid_q[k], grid_cmd[k]) for k, g in enumerate(grid))
    return fps, ramp, lanes


def _label(command: np.ndarray) -> str:
    return f"vx {command[0]:.2f} vy {command[1]:.2f} wz {command[2]:.2f}"


def load_cmg_run(run: str | Path | None, runs_root: Path):
    """A train-cmg run folder (a path, a name under ``runs_root``, or the newest run) and the
    first CMG generator it trained: returns (generator, run info)."""
    from runlab.models.checkpoint import load_generator

    if run:
        folder = Path(run) if Path(run).is_dir() else runs_root / str(run)
    else:
        found = sorted(runs_root.glob("*/run.json"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise ReviewError(f"no train-cmg run under {runs_root} (run `workflow.py train-cmg`)")
        folder = found[-1].parent
    info_path = folder / "run.json"
    if not info_path.is_file():
        raise ReviewError(f"{folder} is not a train-cmg run (no run.json)")
    info = json.loads(info_path.read_text())
    gens = [g for g in info.get("generators", []) if g.get("kind") == "cmg"]
    if not gens:
        raise ReviewError(f"{folder}: the run trained no CMG generator")
    path = folder / gens[0]["path"]
    return load_generator(path), {
        "run_dir": str(folder),
        "generator": str(path),
        "seed": gens[0].get("seed"),
        "store_version": info.get("store_version"),
    }
