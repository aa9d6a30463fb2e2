"""Synthetic periodic gaits in the G1 joint layout, for tests and for developing without a store.

Not a motion model: a phase oscillator whose stride frequency rises with speed and jumps at a
walk-run transition (2.0 m/s), driving the leg, waist and arm joints with speed-dependent
amplitudes. It has the structure a generator must learn (a command-dependent limit cycle with
anti-phase legs) and nothing else.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from runlab.models.data import Clip, ClipArrays

TRANSITION = 2.0
_L_HIP_PITCH, _L_HIP_ROLL, _L_HIP_YAW, _L_KNEE, _L_ANKLE = 0, 1, 2, 3, 4
_LEG, _WAIST, _L_SHOULDER, _L_ELBOW, _ARM = 6, 12, 15, 18, 7


def stride_frequency(speed: np.ndarray) -> np.ndarray:
    """Strides per second: cadence 80→136 spm walking, 150→165 spm running (steps = 2 strides)."""
    run = 1.0 / (1.0 + np.exp(-(speed - TRANSITION) / 0.05))
    walk_spm = 80.0 + 24.0 * np.minimum(speed, 2.4)
    run_spm = 150.0 + 10.0 * np.maximum(speed - TRANSITION, 0.0)
    return ((1 - run) * walk_spm + run * run_spm) / 120.0


def gait_joints(command: np.ndarray, fps: float, phase0: float = 0.0, style: float = 1.0):
    """Joint positions (T, 29) for a command sequence (T, 3)."""
    speed = np.hypot(command[:, 0], 2.5 * command[:, 1])
    moving = np.clip(speed / 0.2, 0.0, 1.0) + np.clip(np.abs(command[:, 2]) / 0.2, 0, 1)
    moving = np.clip(moving, 0.0, 1.0)
    phase = phase0 + 2 * np.pi * np.cumsum(stride_frequency(speed) * moving) / fps
    run = 1.0 / (1.0 + np.exp(-(speed - TRANSITION) / 0.05))
    q = np.zeros((command.shape[0], 29))
    for side, offset in ((0, 0.0), (1, np.pi)):
        ph = phase + offset
        sign = 1.0 if side == 0 else -1.0
        base = side * _LEG
        amp = moving * style * (0.25 + 0.12 * np.minimum(speed, 3.0))
        q[:, base + _L_HIP_PITCH] = -0.31 - amp * np.sin(ph) - 0.15 * run
        q[:, base + _L_HIP_ROLL] = sign * (0.03 + 0.4 * command[:, 1] * np.sin(ph)) * moving
        q[:, base + _L_HIP_YAW] = sign * 0.2 * command[:, 2] * np.sin(ph) * moving
        swing = np.maximum(0.0, np.sin(ph + 0.6)) ** 2
        q[:, base + _L_KNEE] = 0.67 + moving * (0.5 + 0.9 * run) * swing * style
        q[:, base + _L_ANKLE] = -0.36 + moving * 0.25 * np.sin(ph + 1.2)
        arm = _L_SHOULDER + side * _ARM
        q[:, arm] = 0.2 + moving * (0.15 + 0.15 * speed) * np.sin(ph + np.pi)
        q[:, arm + 1] = sign * 0.2
        q[:, arm + 3] = 0.6 + 0.8 * run + moving * 0.1 * np.sin(ph)
    q[:, _WAIST] = 0.08 * moving * np.sin(phase) + 0.1 * command[:, 2]
    q[:, _WAIST + 2] = 0.05 + 0.1 * run
    sway = 0.01 * np.sin(2 * np.pi * 0.23 * np.arange(len(q)) / fps)
    q[:, _L_HIP_ROLL] += sway
    q[:, _L_HIP_ROLL + _LEG] += sway
    return q


def schedule(keys: list[tuple[float, float, float, float]], duration: float, fps: float):
    """Piecewise-constant (t, vx, vy, ωz) keypoints, smoothed to human-like changes (T, 3)."""
    t = np.arange(round(duration * fps)) / fps
    cmd = np.zeros((t.size, 3))
    for start, vx, vy, wz in keys:
        cmd[t >= start] = (vx, vy, wz)
    return gaussian_filter1d(cmd, 0.4 * fps, axis=0, mode="nearest")


DEFAULT_SCHEDULES: tuple[list[tuple[float, float, float, float]], ...] = (
    [(0.0, 0.0, 0.0, 0.0)],
    [(0.0, 0.5, 0.0, 0.0)],
    [(0.0, 1.0, 0.0, 0.0)],
    [(0.0, 1.5, 0.0, 0.0)],
    [(0.0, 2.0, 0.0, 0.0)],
    [(0.0, 2.5, 0.0, 0.0)],
    [(0.0, 0.0, 0.0, 0.0), (2.0, 1.0, 0.0, 0.0), (5.0, 2.5, 0.0, 0.0), (8.0, 0.5, 0.0, 0.0)],
    [(0.0, 1.2, 0.0, 0.0), (3.0, 1.2, 0.0, 0.5), (7.0, 1.2, 0.0, -0.5)],
    [(0.0, 0.3, 0.3, 0.0), (4.0, 0.3, -0.3, 0.0)],
    [(0.0, 2.2, 0.0, 0.4), (5.0, 1.8, 0.0, -0.4)],
)


def synthetic_clips(
    n_clips: int = 30,
    duration: float = 10.0,
    fps: float = 50.0,
    seed: int = 0,
    joint_names: tuple[str, ...] | None = None,
) -> ClipArrays:
    """``n_clips`` clips cycling through :data:`DEFAULT_SCHEDULES` with jittered style/phase."""
    rng = np.random.default_rng(seed)
    clips = []
    for i in range(n_clips):
        keys = DEFAULT_SCHEDULES[i % len(DEFAULT_SCHEDULES)]
        jitter = 1.0 + 0.1 * (rng.random() - 0.5)
        keys = [(t, vx * jitter, vy, wz) for t, vx, vy, wz in keys]
        cmd = schedule(keys, duration, fps)
        q = gait_joints(cmd, fps, phase0=rng.uniform(0, 2 * np.pi), style=jitter)
        q += rng.normal(0.0, 0.002, q.shape)
        q = gaussian_filter1d(q, 1.0, axis=0, mode="nearest")
        qd = np.gradient(q, 1.0 / fps, axis=0)
        clips.append(Clip(f"synth_{i:03d}", q, qd, cmd))
    names = joint_names or tuple(f"joint_{j}" for j in range(29))
    return ClipArrays(tuple(clips), fps, names, {"synthetic": True, "seed": seed})


def write_store(root, data: ClipArrays, metadata: dict | None = None) -> int:
    """Commit ``data`` to a clip store at ``root`` as the retarget stage would (tests, demos).

    Columns the generator does not read (root pose, contacts, bodies) come from the store's own
    synthetic clip writer; joint positions, velocities and commands are ``data``'s.
    """
    import pyarrow as pa

    from runlab.datasets.records import clips_table, frames_table
    from runlab.datasets.store import ClipStore
    from runlab.datasets.synthetic import synthetic_clip

    frames, rows = [], []
    for i, clip in enumerate(data.clips):
        cols, row = synthetic_clip(
            clip.clip_id, clip.frames, fps=data.fps, seed=i, joint_names=list(data.joint_names)
        )
        cols.update(
            joint_pos=clip.joint_pos.astype(np.float32),
            joint_vel=clip.joint_vel.astype(np.float32),
            command=clip.command.astype(np.float32),
        )
        frames.append(frames_table(clip.clip_id, cols, data.fps))
        rows.append(row)
    store = ClipStore(root)
    return store.commit(
        pa.concat_tables(frames), clips_table(rows), [], metadata or {"stage": "synthetic-gaits"}
    )
