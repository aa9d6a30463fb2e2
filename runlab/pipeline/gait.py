"""Procedural human locomotion in SMPL-H parameters: phase-based gait, planned footholds, leg IK.

Why this shape: a gait phase integrated from cadence(speed) decides when each foot is on the
ground; every stance pins its foot to a planned foothold and the legs are solved by analytic IK
from the pelvis, so a stance foot cannot slide by construction and the body's speed is exactly the
commanded one. The pelvis rides as high as the legs allow (walking: inverted-pendulum bounce) or on
a ballistic arc (running: flight under gravity). Everything else (cadence, duty factor, arm swing,
pelvis and trunk motion) is human-gait tables from ``assets/fixtures.toml`` interpolated by speed.

Frames: joint rotations are SMPL-local (y up, +z forward, +x the body's left); the world is AMASS's
z up with heading 0 facing +x, so the root orientation is ``Rz(heading + pi/2) @ Rx(pi/2) @ ...``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d, minimum_filter1d
from scipy.spatial.transform import Rotation

from runlab.config import ConfigError

GRAVITY = 9.81
N_JOINTS = 52
PELVIS, L_HIP, R_HIP, L_KNEE, R_KNEE, L_ANKLE, R_ANKLE, L_FOOT, R_FOOT = 0, 1, 2, 4, 5, 7, 8, 10, 11
SPINE = (3, 6, 9)
NECK, HEAD = 12, 15
L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW = 16, 17, 18, 19
LEGS = ((+1, L_HIP, L_KNEE, L_ANKLE, L_FOOT), (-1, R_HIP, R_KNEE, R_ANKLE, R_FOOT))
_BASE = Rotation.from_rotvec([np.pi / 2, 0.0, 0.0]).as_matrix()  # SMPL y-up -> z-up


# --- rotations ------------------------------------------------------------------------------------


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) about a coordinate axis."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros((*angle.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i], m[..., i, j], m[..., j, i], m[..., j, j] = c, -s, s, c
    return m


def _mm(*mats: np.ndarray) -> np.ndarray:
    out = mats[0]
    for m in mats[1:]:
        out = out @ m
    return out


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", m, v)


def body_orientation(yaw: np.ndarray) -> np.ndarray:
    """World orientation of an upright SMPL segment facing ``yaw`` (the T-pose frame, turned)."""
    return _rot(2, yaw + np.pi / 2) @ _BASE


# --- commands and tables --------------------------------------------------------------------------


@dataclass(frozen=True)
class Schedule:
    """Piecewise command profile: ``(t, value)`` keypoints, smoothstep between them."""

    speed: tuple[tuple[float, float], ...]
    lateral: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    yaw_rate: tuple[tuple[float, float], ...] = ((0.0, 0.0),)

    @classmethod
    def from_config(cls, clip: dict) -> Schedule:
        def keys(name: str) -> tuple[tuple[float, float], ...]:
            raw = clip.get(name, [[0.0, 0.0]])
            pts = tuple((float(t), float(v)) for t, v in raw)
            times = [t for t, _ in pts]
            if not pts or times != sorted(times):
                raise ConfigError(f"clip {clip.get('name')!r}: {name} keypoints must be time-sorted")
            return pts

        return cls(keys("speed"), keys("lateral"), keys("yaw_rate"))

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Commands (N, 3): forward speed, lateral speed, yaw rate."""
        return np.stack([_smooth_keys(k, t) for k in (self.speed, self.lateral, self.yaw_rate)], 1)


def _smooth_keys(keys: tuple[tuple[float, float], ...], t: np.ndarray) -> np.ndarray:
    times = np.array([k[0] for k in keys])
    vals = np.array([k[1] for k in keys])
    if times.size == 1:
        return np.full_like(t, vals[0], dtype=np.float64)
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 2)
    span = np.maximum(times[idx + 1] - times[idx], 1e-9)
    x = np.clip((t - times[idx]) / span, 0.0, 1.0)
    return vals[idx] + (vals[idx + 1] - vals[idx]) * x * x * (3.0 - 2.0 * x)


class GaitTables:
    """Walk and run parameter tables interpolated by speed and blended by the run fraction."""

    def __init__(self, gait: dict):
        self._modes = []
        for mode in ("walk", "run"):
            table = gait[mode]
            speed = np.asarray(table["speed"], dtype=np.float64)
            cols = {k: np.asarray(v, dtype=np.float64) for k, v in table.items() if k != "speed"}
            for k, v in cols.items():
                if v.shape != speed.shape:
                    raise ConfigError(f"gait.{mode}.{k}: {v.size} values for {speed.size} speeds")
            self._modes.append((speed, cols))

    def __call__(self, name: str, speed: np.ndarray, run: np.ndarray) -> np.ndarray:
        (sw, walk), (sr, run_t) = self._modes
        return (1.0 - run) * np.interp(speed, sw, walk[name]) + run * np.interp(
            speed, sr, run_t[name]
        )


@dataclass(frozen=True)
class Style:
    """Per-clip individuality: multiplicative jitter on a few gait features."""

    cadence: float = 1.0
    arm_swing: float = 1.0
    step_width: float = 1.0
    swing_height: float = 1.0
    trunk_lean: float = 0.0  # radians added
    toe_out: float = 0.0  # radians added
    sway_phase: float = 0.0

    @classmethod
    def draw(cls, rng: np.random.Generator, spread: dict) -> Style:
        def jit(key: str) -> float:
            return float(rng.uniform(-1.0, 1.0) * spread.get(key, 0.0))

        return cls(
            cadence=1.0 + jit("cadence"),
            arm_swing=1.0 + jit("arm_swing"),
            step_width=1.0 + jit("step_width"),
            swing_height=1.0 + jit("swing_height"),
            trunk_lean=np.deg2rad(jit("trunk_lean")),
            toe_out=np.deg2rad(jit("toe_out")),
            sway_phase=float(rng.uniform(0.0, 2.0 * np.pi)),
        )


# --- timeline: phase, contacts, gait mode ---------------------------------------------------------


@dataclass
class Timeline:
    t: np.ndarray  # (N,) seconds, includes pre/post roll
    command: np.ndarray  # (N, 3) vx, vy, wz (heading frame)
    speed: np.ndarray  # planar commanded speed
    phase: np.ndarray  # left-leg stride phase, cumulative
    run: np.ndarray  # run fraction 0..1
    duty: np.ndarray
    stride_rate: np.ndarray  # strides per second
    stepping: np.ndarray  # bool
    activity: np.ndarray  # smoothed stepping 0..1

    def leg_phase(self, side: int) -> np.ndarray:
        return np.mod(self.phase + (0.0 if side > 0 else 0.5), 1.0)

    def stance(self, side: int) -> np.ndarray:
        return self.leg_phase(side) < self.duty


def _timeline(t: np.ndarray, cmd: np.ndarray, tables: GaitTables, cfg: dict, style: Style):
    """Integrate the gait phase; stepping starts on a command and stops in double support."""
    dt = float(t[1] - t[0])
    speed = np.hypot(cmd[:, 0], cmd[:, 1])
    moving = (speed > cfg["timeline"]["move_speed"]) | (
        np.abs(cmd[:, 2]) > cfg["timeline"]["move_speed"]
    )
    tr = cfg["transition"]
    n = t.size
    phase, run, duty, rate = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    stepping = np.zeros(n, dtype=bool)
    is_run = bool(speed[0] >= tr["walk_to_run"])
    r = float(is_run)
    on = bool(moving[0])
    d0 = float(tables("duty", speed[:1], np.array([r]))[0])
    ph = 0.0 if on else _next_freeze(-1.0, d0)
    for i in range(n):
        if is_run and speed[i] < tr["run_to_walk"]:
            is_run = False
        elif not is_run and speed[i] > tr["walk_to_run"]:
            is_run = True
        r = float(np.clip(r + np.sign(float(is_run) - r) * dt / tr["blend"], 0.0, 1.0))
        s, rr = speed[i : i + 1], np.array([r])
        d = float(tables("duty", s, rr)[0])
        f = float(tables("cadence", s, rr)[0]) * style.cadence / 120.0
        on = on or bool(moving[i])
        if on:
            nxt = ph + f * dt
            if not moving[i] and d > 0.52:
                freeze = _next_freeze(ph, d)
                if freeze <= nxt:
                    nxt, on = freeze, False
            ph = nxt
        phase[i], run[i], duty[i], rate[i], stepping[i] = ph, r, d, f, on
    half = max(1, int(round(0.5 * cfg["timeline"]["activity_window"] / dt)))
    activity = convolve1d(stepping.astype(float), _window(half), mode="nearest")
    return Timeline(t, cmd, speed, phase, run, duty, rate, stepping, activity)


def _window(half: int) -> np.ndarray:
    """Normalised Hann weights with support of exactly ``2 * half + 1`` samples."""
    w = np.hanning(2 * half + 3)[1:-1]
    return w / w.sum()


def _next_freeze(ph: float, duty: float) -> float:
    """Next phase after ``ph`` in the middle of a double support (a standing posture)."""
    c = (duty - 0.5) / 2.0
    k = np.floor((ph - c) / 0.5) + 1.0
    return float(c + 0.5 * k)


# --- root path and orientation --------------------------------------------------------------------


@dataclass
class Body:
    rest: np.ndarray  # (52, 3) rest joints, SMPL frame
    toe_height: float

    def offset(self, child: int, parent: int) -> np.ndarray:
        return self.rest[child] - self.rest[parent]

    def sole(self, joint: int) -> float:
        """Height of a foot joint above the ground when the foot is flat."""
        foot = L_FOOT if joint in (L_ANKLE, L_FOOT) else R_FOOT
        return self.toe_height + float(self.rest[joint, 1] - self.rest[foot, 1])


def _integrate(t: np.ndarray, x: np.ndarray, at: int) -> np.ndarray:
    out = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])
    return out - out[at]


def _base_path(tl: Timeline, at: int) -> tuple[np.ndarray, np.ndarray]:
    """Heading and planar pelvis path integrated from the commands (zero at clip start)."""
    yaw = _integrate(tl.t, tl.command[:, 2], at)
    c, s = np.cos(yaw), np.sin(yaw)
    vx, vy = tl.command[:, 0], tl.command[:, 1]
    path = np.stack([_integrate(tl.t, c * vx - s * vy, at), _integrate(tl.t, s * vx + c * vy, at)], 1)
    return yaw, path


def _planar(yaw: np.ndarray, fwd: np.ndarray, lat: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * fwd - s * lat, s * fwd + c * lat], -1)


# --- feet -----------------------------------------------------------------------------------------


@dataclass
class FootPlan:
    toe: np.ndarray  # (N, 3) world toe-ball joint target
    yaw: np.ndarray  # (N,) foot yaw
    leg_yaw: np.ndarray  # (N,) knee-plane yaw (foot yaw without toe-out)
    pitch: np.ndarray  # (N,) heel-up pitch
    stance: np.ndarray  # (N,) bool


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _minjerk(u: np.ndarray) -> np.ndarray:
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _arc(u: np.ndarray, skew: np.ndarray) -> np.ndarray:
    """Toe-height arc with peak 1: leaves and lands with a finite vertical speed."""
    g = u * (1.0 - u) * (1.0 - skew * u)
    c = np.maximum(skew, 1e-6)
    peak_u = np.where(
        skew > 1e-6, (2 * (1 + c) - np.sqrt(4 * (1 + c) ** 2 - 12 * c)) / (6 * c), 0.5
    )
    peak = peak_u * (1 - peak_u) * (1 - skew * peak_u)
    return g / peak


def _plan_foot(side, tl, tables, yaw, path, body, cfg, style) -> FootPlan:
    """Footholds from the pelvis path at each stance's anchor time; swing arcs between them."""
    fc, n = cfg["foot"], tl.t.size
    foot, ankle = (L_FOOT, L_ANKLE) if side > 0 else (R_FOOT, R_ANKLE)
    stance = tl.stance(side)
    q = tl.leg_phase(side) / tl.duty  # stance progress
    v, r = tl.speed, tl.run
    toe_out = np.deg2rad(fc["toe_out"]) + style.toe_out
    to_toe = body.offset(foot, ankle)  # SMPL: z forward, x left, y up
    toe = np.zeros((n, 3))
    fyaw, lyaw, pitch = np.zeros(n), np.zeros(n), np.zeros(n)
    heel_off = tables("heel_off", v, r)
    pitch_to = np.deg2rad(tables("toe_off_pitch", v, r)) * tl.activity
    x = np.clip((q - heel_off) / np.maximum(1.0 - heel_off, 1e-3), 0.0, 1.0)
    stance_pitch = pitch_to * x * x
    runs = _runs(stance)
    holds = []
    for i0, i1 in runs:
        alpha = float(tables("anchor", v[i0 : i0 + 1], r[i0 : i0 + 1])[0])
        ta = tl.t[i0] + alpha * (tl.t[i1 - 1] - tl.t[i0])
        ka = int(np.clip(np.searchsorted(tl.t, ta), 0, n - 1))
        step_t = 0.5 / max(tl.stride_rate[ka], 1e-3)
        width = tables("step_width", v[ka : ka + 1], r[ka : ka + 1])[0] * style.step_width
        lat = 0.5 * width + fc["lateral_spread"] * abs(tl.command[ka, 1]) * step_t
        psi = float(np.interp(ta, tl.t, yaw))
        anchor = np.array([np.interp(ta, tl.t, path[:, 0]), np.interp(ta, tl.t, path[:, 1])])
        ankle_xy = anchor + _planar(np.array(psi), np.array(0.0), np.array(side * lat))
        fy = psi + side * toe_out
        toe_xy = ankle_xy + _planar(np.array(fy), np.array(to_toe[2]), np.array(to_toe[0]))
        toe[i0:i1, :2] = toe_xy
        toe[i0:i1, 2] = body.toe_height
        fyaw[i0:i1], lyaw[i0:i1] = fy, psi
        pitch[i0:i1] = stance_pitch[i0:i1]
        holds.append((i0, i1, toe_xy, fy, psi))
    _fill_swings(holds, toe, fyaw, lyaw, pitch, tl, tables, body, cfg, style, side)
    return FootPlan(toe, fyaw, lyaw, pitch, stance)


def _fill_swings(holds, toe, fyaw, lyaw, pitch, tl, tables, body, cfg, style, side) -> None:
    fc, n = cfg["foot"], tl.t.size
    if not holds:
        raise ValueError("gait: a foot never touches the ground")
    first, last = holds[0], holds[-1]
    toe[: first[0], :2], toe[: first[0], 2] = first[2], body.toe_height
    fyaw[: first[0]], lyaw[: first[0]] = first[3], first[4]
    toe[last[1] :, :2], toe[last[1] :, 2] = last[2], body.toe_height
    fyaw[last[1] :], lyaw[last[1] :] = last[3], last[4]
    ankle = L_ANKLE if side > 0 else R_ANKLE
    foot = L_FOOT if side > 0 else R_FOOT
    to_ankle = body.offset(ankle, foot)
    dorsi = np.deg2rad(fc["dorsiflexion"])
    for (a0, a1, p0, y0, l0), (b0, _, p1, y1, l1) in zip(holds[:-1], holds[1:], strict=True):
        k = np.arange(a1, b0)
        if k.size == 0:
            continue
        u = (k - (a1 - 1)) / (b0 - (a1 - 1))
        mid = k[k.size // 2 : k.size // 2 + 1]
        v, r = tl.speed[mid], tl.run[mid]
        height = max(tables("swing_height", v, r)[0] * style.swing_height, fc["min_clearance"])
        s = _minjerk(u)
        toe[k, :2] = p0 + (p1 - p0) * s[:, None]
        toe[k, 2] = body.toe_height + height * _arc(u, tables("swing_skew", v, r)[0])
        fyaw[k] = y0 + (y1 - y0) * s
        lyaw[k] = l0 + (l1 - l0) * s
        th0 = pitch[a1 - 1]
        slope = (pitch[a1 - 1] - pitch[max(a1 - 2, a0)]) * (b0 - (a1 - 1))
        h00, h10 = (1 - u) ** 2 * (1 + 2 * u), u * (1 - u) ** 2
        pitch[k] = th0 * h00 + slope * h10 - dorsi * 6.75 * u * u * (1 - u) * tl.activity[k]
        # Keep the heel above the ground when the toe is low and the foot is toe-up.
        ankle_z = toe[k, 2] + _apply(_foot_rot(fyaw[k], pitch[k]), to_ankle)[:, 2]
        toe[k, 2] += np.maximum(0.0, body.sole(ankle) - ankle_z)


def _foot_rot(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    return body_orientation(yaw) @ _rot(0, pitch)


# --- pelvis and legs ------------------------------------------------------------------------------


def _root_rotation(tl: Timeline, tables: GaitTables, yaw: np.ndarray, cfg: dict) -> dict:
    v, r, a = tl.speed, tl.run, tl.activity
    pl = tl.leg_phase(+1)
    deg = np.deg2rad
    osc_yaw = -a * deg(tables("pelvis_rotation", v, r)) * np.cos(2 * np.pi * pl)
    mid = 0.5 * tl.duty
    roll = a * deg(tables("pelvis_obliquity", v, r)) * np.cos(2 * np.pi * (pl - mid))
    lean = -cfg["body"]["turn_lean"] * np.arctan(tl.command[:, 0] * tl.command[:, 2] / GRAVITY)
    tilt = deg(tables("pelvis_tilt", v, r)) + a * deg(tables("tilt_osc", v, r)) * np.cos(
        4 * np.pi * (pl - mid)
    )
    rot = _rot(2, yaw + osc_yaw + np.pi / 2) @ _BASE @ _rot(2, roll + lean) @ _rot(0, tilt)
    return {"R": rot, "yaw_osc": osc_yaw, "roll": roll, "tilt": tilt}


def _knee_geometry(body: Body, hip: int, knee: int, ankle: int):
    t = body.offset(knee, hip)
    s = body.offset(ankle, knee)
    a = t[1] * s[1] + t[2] * s[2]
    b = t[2] * s[1] - t[1] * s[2]
    const = t @ t + s @ s + 2 * t[0] * s[0]
    return t, s, np.hypot(a, b), np.arctan2(b, a), const


def _leg_length(body: Body, leg, knee_angle: np.ndarray) -> np.ndarray:
    _, hip, knee, ankle, _ = leg
    _, _, amp, beta, const = _knee_geometry(body, hip, knee, ankle)
    return np.sqrt(const + 2 * amp * np.cos(np.maximum(knee_angle, beta) - beta))


def _lower_envelope(x: np.ndarray, half: int) -> np.ndarray:
    """A smooth curve that never exceeds ``x``: erosion then a window of the same support."""
    if half < 1:
        return x.copy()
    return convolve1d(minimum_filter1d(x, 2 * half + 1, mode="nearest"), _window(half), mode="nearest")


def _run_bounce(tl: Timeline, tables: GaitTables) -> np.ndarray:
    """Pelvis height offset of a runner: sinking stance, ballistic flight (zero at touchdown)."""
    v = tl.speed
    ones = np.ones_like(v)
    d = tables("duty", v, ones)
    t_step = 0.5 / np.maximum(tables("cadence", v, ones) / 120.0, 1e-3)
    s = np.mod(2.0 * tl.phase, 1.0)
    t_st, t_fl = 2 * d * t_step, np.maximum(1 - 2 * d, 0.0) * t_step
    v_up = 0.5 * GRAVITY * t_fl
    amp = v_up * t_st / np.pi
    extra = tables("bounce_extra", v, ones)
    tau = s * t_step
    in_stance = tau < t_st
    x = np.clip(tau / np.maximum(t_st, 1e-6), 0.0, 1.0)
    z_st = -amp * np.sin(np.pi * x) - extra * np.sin(np.pi * x) ** 2
    tf = tau - t_st
    z_fl = v_up * tf - 0.5 * GRAVITY * tf * tf
    return np.where(in_stance, z_st, z_fl)


def _pelvis_height(tl, tables, hips_xy, hip_dz, ankles, stance, body, cfg, style, fps) -> np.ndarray:
    """Highest pelvis the stance legs reach with the knees flexed at least ``knee_min``.

    Swing legs do not constrain the pelvis: their ankles are pulled in instead (``_reach_in``).
    """
    knee_min = np.deg2rad(tables("knee_min", tl.speed, tl.run))
    cap = np.full(tl.t.size, np.inf)
    for k, leg in enumerate(LEGS):
        reach = _leg_length(body, leg, knee_min)
        horiz2 = np.sum((ankles[k][:, :2] - hips_xy[k]) ** 2, axis=1)
        vert = np.sqrt(np.maximum(reach**2 - horiz2, 0.0))
        cap = np.where(stance[k], np.minimum(cap, ankles[k][:, 2] + vert - hip_dz[k]), cap)
    walk = _lower_envelope(cap, int(round(cfg["foot"]["envelope"] * fps)))
    bounce = _run_bounce(tl, tables)
    base = _lower_envelope(cap - bounce, int(round(cfg["foot"]["run_envelope"] * fps)))
    z = (1 - tl.run) * walk + tl.run * (base + bounce)
    bc = cfg["body"]
    wave = 1 - np.cos(2 * np.pi * bc["sway_rate"] * tl.t + style.sway_phase)
    sway = bc["sway"] * (1 - tl.activity) * wave / 2
    return np.minimum(z - sway, cap)


def _reach_in(body: Body, leg, hip_w: np.ndarray, ankle_w: np.ndarray, swing: np.ndarray,
              knee_min: float, soft: float) -> np.ndarray:  # fmt: skip
    """Swing ankle targets beyond the leg's reach, pulled towards the hip (smooth saturation)."""
    limit = float(_leg_length(body, leg, np.array(knee_min)))
    rel = ankle_w - hip_w
    dist = np.linalg.norm(rel, axis=1)
    knee0 = limit - soft
    sat = np.where(dist > knee0, knee0 + soft * np.tanh((dist - knee0) / soft), dist)
    scale = np.where(swing, sat / np.maximum(dist, 1e-9), 1.0)
    return hip_w + rel * scale[:, None]


def _leg_ik(body: Body, leg, root: np.ndarray, hip_w: np.ndarray, ankle_w: np.ndarray,
            foot_w: np.ndarray, knee_yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Hip, knee and ankle local rotations putting the ankle at ``ankle_w`` with ``foot_w``."""
    _, hip, knee, ankle, _ = leg
    t, s, amp, beta, const = _knee_geometry(body, hip, knee, ankle)
    rt = np.swapaxes(root, -1, -2)
    d = _apply(rt, ankle_w - hip_w)
    dist2 = np.sum(d * d, axis=1)
    cosv = np.clip((dist2 - const) / (2 * amp), -1.0, 1.0)
    kappa = beta + np.arccos(cosv)
    r_knee = _rot(0, kappa)
    v = t + _apply(r_knee, s)
    axis_w = np.stack([-np.sin(knee_yaw), np.cos(knee_yaw), np.zeros_like(knee_yaw)], 1)
    e = _frame(v, np.broadcast_to([1.0, 0.0, 0.0], v.shape))
    f = _frame(d, _apply(rt, axis_w))
    r_hip = f @ np.swapaxes(e, -1, -2)
    r_ankle = np.swapaxes(root @ r_hip @ r_knee, -1, -2) @ foot_w
    return r_hip, r_knee, r_ankle


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    e1 = primary / np.linalg.norm(primary, axis=-1, keepdims=True)
    e2 = secondary - np.sum(secondary * e1, axis=-1, keepdims=True) * e1
    e2 /= np.linalg.norm(e2, axis=-1, keepdims=True)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


# --- upper body -----------------------------------------------------------------------------------


def _upper_body(tl: Timeline, tables: GaitTables, root: dict, cfg: dict, style: Style) -> dict:
    """Local rotations of spine, neck, head and arms: counter-rotation and arm swing."""
    v, r, a = tl.speed, tl.run, tl.activity
    deg, bc = np.deg2rad, cfg["body"]
    pl, pr = tl.leg_phase(+1), tl.leg_phase(-1)
    thorax = a * deg(tables("thorax_rotation", v, r)) * np.cos(2 * np.pi * pl)
    lean = deg(tables("trunk_lean", v, r)) + style.trunk_lean
    spine_yaw, spine_lean = thorax - root["yaw_osc"], lean - root["tilt"]
    spine_roll = -0.8 * root["roll"]
    out = {}
    for j, w in zip(SPINE, (0.3, 0.35, 0.35), strict=True):
        out[j] = _rot(1, w * spine_yaw) @ _rot(0, w * spine_lean) @ _rot(2, w * spine_roll)
    head_pitch = deg(bc["head_pitch"]) - lean
    for j in (NECK, HEAD):
        out[j] = _rot(1, -0.5 * thorax) @ _rot(0, 0.5 * head_pitch)
    swing = deg(tables("arm_swing", v, r)) * style.arm_swing * a
    offset, down = deg(tables("arm_offset", v, r)), deg(bc["arm_down"])
    elbow, elbow_sw = deg(tables("elbow_flex", v, r)), deg(tables("elbow_swing", v, r)) * a
    for side, ph, sh, el in ((+1, pl, L_SHOULDER, L_ELBOW), (-1, pr, R_SHOULDER, R_ELBOW)):
        fwd = -np.cos(2 * np.pi * ph)  # -1: arm back when the same-side leg is forward
        out[sh] = _rot(0, -(offset + swing * fwd)) @ _rot(2, np.full_like(v, -side * down))
        out[el] = _rot(1, -side * (elbow + elbow_sw * 0.5 * (fwd + 1)))
    return out


def _hands(n: int, cfg: dict) -> dict:
    """Relaxed fingers: curl about each finger's palm-facing axis."""
    curl, thumb = np.deg2rad(cfg["body"]["finger_curl"]), np.deg2rad(cfg["body"]["thumb_curl"])
    out = {}
    for side, first in ((+1, 22), (-1, 37)):
        for finger in range(5):
            angle = thumb if finger == 4 else curl
            for seg in range(3):
                out[first + 3 * finger + seg] = _rot(2, np.full(n, -side * angle))
    return out


# --- synthesis ------------------------------------------------------------------------------------


@dataclass
class Gait:
    """A synthesised clip: AMASS-style root/joint axis-angles plus the generator's own plan."""

    fps: float
    rotations: np.ndarray  # (N, 52, 3) axis-angle; [:, 0] is the root orientation
    trans: np.ndarray  # (N, 3)
    command: np.ndarray  # (N, 3) commanded vx, vy, wz
    contact: np.ndarray  # (N, 2) planned stance, left/right
    run: np.ndarray  # (N,) run fraction
    ankle_target: np.ndarray  # (N, 2, 3) world ankle targets (for self-checks)


def synthesize(rest: np.ndarray, schedule: Schedule, fps: float, duration: float, cfg: dict,
               style: Style) -> Gait:  # fmt: skip
    """Generate ``duration`` seconds of locomotion at ``fps`` for a body with rest joints ``rest``."""
    if rest.shape != (N_JOINTS, 3):
        raise ValueError(f"expected SMPL-H rest joints (52, 3), got {rest.shape}")
    if fps <= 0 or duration <= 0:
        raise ValueError(f"fps and duration must be positive, got {fps}, {duration}")
    tables = GaitTables(cfg["gait"])
    body = Body(rest, float(cfg["foot"]["toe_height"]))
    n_pre = int(round(cfg["timeline"]["pre_roll"] * fps))
    n_clip = int(round(duration * fps)) + 1
    n_post = int(round(cfg["timeline"]["post_roll"] * fps))
    t = (np.arange(n_pre + n_clip + n_post) - n_pre) / fps
    cmd = schedule.sample(np.clip(t, 0.0, duration))
    tl = _timeline(t, cmd, tables, cfg, style)
    yaw, path = _base_path(tl, n_pre)
    root = _root_rotation(tl, tables, yaw, cfg)
    pelvis = np.zeros((t.size, 3))
    pelvis[:, :2] = path + _pelvis_ripple(tl, tables, yaw, style)
    feet = [_plan_foot(leg[0], tl, tables, yaw, path, body, cfg, style) for leg in LEGS]
    foot_rot = [_foot_rot(f.yaw, f.pitch) for f in feet]
    ankles = [
        f.toe + _apply(fr, body.offset(leg[3], leg[4]))
        for f, fr, leg in zip(feet, foot_rot, LEGS, strict=True)
    ]
    hip_off = [_apply(root["R"], body.offset(leg[1], PELVIS)) for leg in LEGS]
    hips_xy = [pelvis[:, :2] + h[:, :2] for h in hip_off]
    stance = [f.stance for f in feet]
    hip_dz = [h[:, 2] for h in hip_off]
    pelvis[:, 2] = _pelvis_height(
        tl, tables, hips_xy, hip_dz, ankles, stance, body, cfg, style, fps
    )
    local = {PELVIS: root["R"]}
    swing_knee, soft = np.deg2rad(cfg["foot"]["swing_knee_min"]), cfg["foot"]["reach_soft"]
    for k, (leg, f, fr, h) in enumerate(zip(LEGS, feet, foot_rot, hip_off, strict=True)):
        hip_w = pelvis + h
        ankles[k] = _reach_in(body, leg, hip_w, ankles[k], ~f.stance, swing_knee, soft)
        r_hip, r_knee, r_ankle = _leg_ik(body, leg, root["R"], hip_w, ankles[k], fr, f.leg_yaw)
        local[leg[1]], local[leg[2]], local[leg[3]] = r_hip, r_knee, r_ankle
    local.update(_upper_body(tl, tables, root, cfg, style))
    local.update(_hands(t.size, cfg))
    rot = np.zeros((t.size, N_JOINTS, 3))
    for j, m in local.items():
        rot[:, j] = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec()
    crop = slice(n_pre, n_pre + n_clip)
    return Gait(
        fps=float(fps),
        rotations=rot[crop],
        trans=(pelvis - rest[PELVIS])[crop],
        command=cmd[crop],
        contact=np.stack([f.stance for f in feet], 1)[crop],
        run=tl.run[crop],
        ankle_target=np.stack(ankles, 1)[crop],
    )


def _pelvis_ripple(tl: Timeline, tables: GaitTables, yaw: np.ndarray, style: Style) -> np.ndarray:
    """Within-step forward speed ripple and side-to-side sway towards the stance foot."""
    v, r, a = tl.speed, tl.run, tl.activity
    pl = tl.leg_phase(+1)
    step_w = 4 * np.pi * np.maximum(tl.stride_rate, 1e-3)
    fwd = a * tables("speed_fluctuation", v, r) * v / step_w * np.sin(4 * np.pi * pl)
    lat = a * tables("lateral_sway", v, r) * np.cos(2 * np.pi * (pl - 0.5 * tl.duty))
    return _planar(yaw, fwd, lat)
