"""Motion classes per frame, per segment and per clip: standing, walking, running, turning in
place, mixed locomotion, or other (not locomotion).

Decided from four things: the smoothed speed, the duty factor (share of the gait cycle a foot is
on the ground: walking > 0.5, running < 0.5 because of flight phases), the gait cycle (median
stride period between touchdowns of the same foot), which sets the window the duty factor is
averaged over, and whether the feet step periodically. A frame is walking or running only inside
a bout of periodic gait: touchdowns that alternate left and right at step intervals within a
cadence band and close to their neighbours', with a step length (speed × step time) a leg can
make. Dance, jumps (both feet landing together), pivots on one foot and standing manipulation
have no such bouts: their frames are "other", and a clip with more than ``max_other_share`` of
them is class "other" (rejected by default, with the share in the reason). Standing is standing
still: slow frames in which the pelvis is crouched below the clip's standing height or the upper
body moves (reaching, dancing arms) are "other" too, and a clip whose "other" frames outweigh its
walking and running is "other" rather than "mixed". Turning in place is locomotion: a slow frame
whose yaw rate is at least ``turn_min_rate`` with the feet mostly down (duty factor at least
``turn_min_duty``: shuffles and short pivot steps, not a spin on one foot) is "turn", whatever
its steps look like; with the arms raised or the pelvis crouched it is "other", as standing is.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.ndimage import uniform_filter1d

STAND, WALK, RUN, OTHER, TURN = 0, 1, 2, 3, 4
NAMES = ("stand", "walk", "run", "other", "turn")
LOCOMOTION = ("walk", "run", "turn")


@dataclass(frozen=True)
class GaitSummary:
    cycle_s: float | None  # median stride period (None: no gait cycle found)
    cadence_spm: float | None  # steps per minute (two steps per stride)
    duty: np.ndarray  # (T,) duty factor over a centred one-cycle window
    labels: np.ndarray  # (T,) STAND / WALK / RUN after merging short segments
    segments: list[dict[str, Any]]
    motion_class: str
    shares: dict[str, float]


def touchdowns(contact: np.ndarray) -> np.ndarray:
    """Frames where a foot's contact goes from 0 to 1."""
    c = np.asarray(contact) > 0.5
    return np.flatnonzero(~c[:-1] & c[1:]) + 1


def gait_cycle(contact: np.ndarray, fps: float, lo_s: float, hi_s: float) -> float | None:
    """Median stride period over both feet, counting only intervals in [lo_s, hi_s]."""
    intervals = [np.diff(touchdowns(contact[:, side])) / fps for side in range(contact.shape[1])]
    flat = np.concatenate(intervals) if intervals else np.zeros(0)
    valid = flat[(flat >= lo_s) & (flat <= hi_s)]
    return float(np.median(valid)) if valid.size else None


def duty_factor(contact: np.ndarray, window: int) -> np.ndarray:
    """Both feet's contact averaged over a centred window (zero phase)."""
    both = np.asarray(contact, dtype=np.float64).mean(axis=1)
    return uniform_filter1d(both, size=max(int(window), 1), mode="nearest")


def periodic_gait(
    contact: np.ndarray, speed: np.ndarray, fps: float, cfg: dict[str, Any]
) -> np.ndarray:
    """(T,) True inside bouts of alternating, regular steps (see the module docstring)."""
    events = sorted(
        (int(f), side) for side in range(contact.shape[1]) for f in touchdowns(contact[:, side])
    )
    lo, hi = cfg["min_step_s"], cfg["max_step_s"]
    out = np.zeros(speed.shape, dtype=bool)
    bout: list[int] = []  # frames of the touchdowns in the current bout

    def close() -> None:
        if len(bout) - 1 >= cfg["min_bout_steps"]:
            out[bout[0] : bout[-1] + 1] = True

    for (f0, s0), (f1, s1) in itertools.pairwise(events):
        dt = (f1 - f0) / fps
        step_ok = s1 != s0 and lo <= dt <= hi
        if step_ok:
            length = float(np.mean(speed[f0 : f1 + 1])) * dt
            step_ok = length <= cfg["max_step_length_m"]
        if step_ok and len(bout) >= 2:
            previous = (bout[-1] - bout[-2]) / fps
            step_ok = abs(dt - previous) <= cfg["step_regularity"] * max(dt, previous)
        if step_ok:
            bout.extend([f0, f1] if not bout else [f1])
        else:
            close()
            bout = [f0, f1] if s1 != s0 and lo <= dt <= hi else []
    close()
    return out


UPPER_BODY = ("waist", "shoulder", "elbow", "wrist")
ARM_RAISE = ("shoulder_pitch", "shoulder_roll")


@dataclass(frozen=True)
class Posture:
    """What tells standing still from other slow motion: pelvis height, upper-body joints and
    how far the arms are raised from the robot's default pose."""

    root_height: np.ndarray  # (T,)
    upper_joints: np.ndarray  # (T, J) waist and arm joint angles
    arm_raise: np.ndarray  # (T,) largest shoulder pitch/roll departure from the default pose, rad

    @classmethod
    def of(cls, root_pos: np.ndarray, joint_pos: np.ndarray, g1) -> Posture:
        names = g1.joint_names
        q = np.asarray(joint_pos)
        upper = [i for i, n in enumerate(names) if any(k in n for k in UPPER_BODY)]
        arms = [i for i, n in enumerate(names) if any(k in n for k in ARM_RAISE)]
        rest = g1.default_qpos()[7:][arms]
        raise_ = np.abs(q[:, arms] - rest).max(axis=1)
        return cls(np.asarray(root_pos)[:, 2], q[:, upper], raise_)


def busy_standing(
    stand: np.ndarray, posture: Posture, fps: float, cfg: dict[str, Any]
) -> np.ndarray:
    """(T,) True on ``stand`` frames (standing or turning in place) that are busy: the pelvis
    more than ``max_stand_drop_m`` below the clip's standing height (the 80th percentile over
    its standing frames), the waist and arms moving faster than ``max_stand_upper_speed`` (RMS
    over the joints, averaged over ``upper_speed_window_s``), or an arm raised more than
    ``max_stand_arm_raise_rad`` from the default pose (reaching, arms overhead)."""
    if not stand.any():
        return np.zeros_like(stand)
    tall = float(np.percentile(posture.root_height[stand], 80))
    crouched = posture.root_height < tall - cfg["max_stand_drop_m"]
    joints = posture.upper_joints
    vel = np.gradient(joints, 1.0 / fps, axis=0) if len(stand) > 1 else np.zeros_like(joints)
    window = max(1, round(cfg["upper_speed_window_s"] * fps))
    rms = np.sqrt(uniform_filter1d(np.mean(vel**2, axis=1), window, mode="nearest"))
    raised = posture.arm_raise > cfg["max_stand_arm_raise_rad"]
    return stand & (crouched | (rms > cfg["max_stand_upper_speed"]) | raised)


def turning_in_place(
    speed: np.ndarray, duty: np.ndarray, yaw_rate: np.ndarray, cfg: dict[str, Any]
) -> np.ndarray:
    """(T,) True where the clip turns on the spot: slow, turning at ``turn_min_rate`` or more,
    with the feet down at least ``turn_min_duty`` of the cycle."""
    return (
        (speed < cfg["stand_max_speed"])
        & (np.abs(yaw_rate) >= cfg["turn_min_rate"])
        & (duty >= cfg["turn_min_duty"])
    )


def frame_labels(
    speed: np.ndarray,
    duty: np.ndarray,
    cfg: dict[str, Any],
    gait: np.ndarray | None = None,
    busy: np.ndarray | None = None,
    turn: np.ndarray | None = None,
) -> np.ndarray:
    """STAND when slow with both feet mostly down, TURN where ``turn`` (see
    :func:`turning_in_place`); else WALK or RUN (by duty factor) inside periodic gait, OTHER
    outside it (``gait`` None: every frame counts as gait); ``busy`` frames (see
    :func:`busy_standing`) are OTHER."""
    labels = np.full(speed.shape, WALK, dtype=np.int8)
    labels[duty < cfg["run_max_duty"]] = RUN
    if gait is not None:
        labels[~gait] = OTHER
    stand = (speed < cfg["stand_max_speed"]) & (duty >= cfg["stand_min_duty"])
    labels[stand] = STAND
    if turn is not None:
        labels[turn] = TURN
    if busy is not None:
        labels[busy] = OTHER
    return labels


def runs(labels: np.ndarray) -> list[list[int]]:
    """[label, start, stop) runs of equal labels."""
    if labels.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [labels.size]])
    return [[int(labels[s]), int(s), int(e)] for s, e in zip(starts, stops, strict=True)]


def merge_short(labels: np.ndarray, min_frames: int) -> np.ndarray:
    """Relabel runs shorter than ``min_frames`` as their longer neighbour, shortest first."""
    segs = runs(labels)
    while len(segs) > 1:
        lengths = [e - s for _, s, e in segs]
        i = int(np.argmin(lengths))
        if lengths[i] >= min_frames:
            break
        left = segs[i - 1] if i > 0 else None
        right = segs[i + 1] if i + 1 < len(segs) else None
        into = (
            left
            if right is None or (left is not None and left[2] - left[1] >= right[2] - right[1])
            else right
        )
        assert into is not None  # two runs or more: each has a neighbour
        segs[i][0] = into[0]
        merged: list[list[int]] = []
        for seg in segs:
            if merged and merged[-1][0] == seg[0]:
                merged[-1][2] = seg[2]
            else:
                merged.append(seg)
        segs = merged
    out = np.empty_like(labels)
    for label, s, e in segs:
        out[s:e] = label
    return out


def classify(
    speed: np.ndarray,
    contact: np.ndarray,
    fps: float,
    cfg: dict[str, Any],
    posture: Posture | None = None,
    yaw_rate: np.ndarray | None = None,
) -> GaitSummary:
    """Classes of one clip from its smoothed speed (T,) and foot contact (T, 2); with ``posture``,
    crouching and upper-body motion while standing are "other"; with the smoothed ``yaw_rate``
    (T,), turning on the spot is "turn"."""
    cycle = gait_cycle(contact, fps, cfg["min_cycle_s"], cfg["max_cycle_s"])
    window = round((cycle or cfg["default_cycle_s"]) * fps)
    duty = duty_factor(contact, window)
    gait = periodic_gait(contact, speed, fps, cfg)
    turn = None if yaw_rate is None else turning_in_place(speed, duty, yaw_rate, cfg)
    busy = None
    if posture is not None:
        stand = (speed < cfg["stand_max_speed"]) & (duty >= cfg["stand_min_duty"])
        if turn is not None:
            stand = stand | turn
        busy = busy_standing(stand, posture, fps, cfg)
    labels = frame_labels(speed, duty, cfg, gait, busy, turn)
    labels = merge_short(labels, round(cfg["min_segment_s"] * fps))
    segments = [
        {
            "start": s,
            "stop": e,
            "motion_class": NAMES[label],
            "speed_mean": float(speed[s:e].mean()),
            "duty_factor": float(duty[s:e].mean()),
        }
        for label, s, e in runs(labels)
    ]
    n = max(labels.size, 1)
    shares = {NAMES[k]: float((labels == k).sum() / n) for k in range(len(NAMES))}
    top = max(shares, key=lambda k: shares[k])
    if shares["other"] > cfg["max_other_share"]:
        motion_class = "other"
    elif shares[top] >= cfg["dominant_share"]:
        motion_class = top
    elif shares["other"] > sum(shares[k] for k in LOCOMOTION):
        motion_class = "other"  # standing with jumps, crouches or arm work: not locomotion
    else:
        motion_class = "mixed"
    cadence = 120.0 / cycle if cycle else None
    return GaitSummary(cycle, cadence, duty, labels, segments, motion_class, shares)
