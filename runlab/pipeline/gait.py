"""Procedural human locomotion in SMPL-H parameters: phase-based gait, planned footholds, leg IK.

Why this shape: a gait phase integrated from cadence(speed) decides when each foot is on the
ground; every stance pins its foot to a planned foothold and the legs are solved by analytic IK
from the pelvis, so a stance foot cannot slide by construction and the body moves at exactly the
commanded velocity. The pelvis rides as high as the stance legs allow (walking: the
inverted-pendulum bounce) or on a ballistic arc (running: flight under gravity). Everything else
(cadence, duty factor, arm swing, pelvis and trunk motion) comes from human-gait tables in
``assets/fixtures.toml``, interpolated by speed and blended between walking and running.

Frames: joint rotations are SMPL-local (y up, +z forward, +x the body's left); the world is AMASS's
z up with heading 0 facing +x, so the root orientation is ``Rz(heading + pi/2) @ Rx(pi/2) @ ...``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import convolve1d, minimum_filter1d
from scipy.spatial.transform import Rotation

from runlab.config import ConfigError

GRAVITY = 9.81
N_JOINTS = 52
PELVIS, L_ANKLE, R_ANKLE, L_FOOT, R_FOOT = 0, 7, 8, 10, 11
SPINE = (3, 6, 9)
NECK, HEAD = 12, 15
L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW = 16, 17, 18, 19


@dataclass(frozen=True)
class Leg:
    side: int  # +1 left, -1 right
    hip: int
    knee: int
    ankle: int
    foot: int


LEGS = (Leg(+1, 1, 4, L_ANKLE, L_FOOT), Leg(-1, 2, 5, R_ANKLE, R_FOOT))
_BASE = Rotation.from_rotvec([np.pi / 2, 0.0, 0.0]).as_matrix()  # SMPL y-up -> z-up


# --- small maths ----------------------------------------------------------------------------------


def _rot(axis: int, angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a coordinate axis."""
    angle = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros((*angle.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i], m[..., i, j], m[..., j, i], m[..., j, j] = c, -s, s, c
    return m


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", m, v)


def _planar(yaw: np.ndarray | float, fwd: np.ndarray | float, lat: np.ndarray | float):
    """Heading-frame (forward, left) offsets to world xy."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack(np.broadcast_arrays(c * fwd - s * lat, s * fwd + c * lat), -1)


def _window(half: int) -> np.ndarray:
    """Normalised Hann weights with a support of exactly ``2 * half + 1`` samples."""
    w = np.hanning(2 * half + 3)[1:-1]
    return w / w.sum()


def _lower_envelope(x: np.ndarray, half: int) -> np.ndarray:
    """A smooth curve that never exceeds ``x``: erosion, then an average of the same support."""
    if half < 1:
        return x.copy()
    eroded = minimum_filter1d(x, 2 * half + 1, mode="nearest")
    return convolve1d(eroded, _window(half), mode="nearest")


def _progress(u: np.ndarray, arrival: float) -> np.ndarray:
    """Swing-foot progress 0 -> 1: starts at rest, arrives with slope ``arrival`` (cubic
    Hermite). Quicker off the ground than a min-jerk profile, so the foot does not lag behind
    the body, and it lands still moving forward a little, so it does not wait ahead of it."""
    return u * u * (3.0 - 2.0 * u) + arrival * u * u * (u - 1.0)


def _arc(u: np.ndarray, skew: float) -> np.ndarray:
    """Toe-height arc with peak 1 that leaves and lands with a finite vertical speed."""
    if skew > 1e-6:
        c = skew
        peak_u = (2 * (1 + c) - np.sqrt(4 * (1 + c) ** 2 - 12 * c)) / (6 * c)
    else:
        peak_u = 0.5
    peak = peak_u * (1 - peak_u) * (1 - skew * peak_u)
    return u * (1.0 - u) * (1.0 - skew * u) / peak


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges where ``mask`` is true."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def body_orientation(yaw: np.ndarray) -> np.ndarray:
    """World orientation of an upright SMPL segment facing ``yaw`` (the T-pose frame, turned)."""
    return _rot(2, yaw + np.pi / 2) @ _BASE


def foot_orientation(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """World orientation of a foot; positive pitch lifts the heel."""
    return body_orientation(yaw) @ _rot(0, pitch)


# --- commands, tables, style ----------------------------------------------------------------------

Keys = tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Schedule:
    """Piecewise command profile: ``(t, value)`` keypoints, smoothstep between them."""

    speed: Keys
    lateral: Keys = ((0.0, 0.0),)
    yaw_rate: Keys = ((0.0, 0.0),)

    @classmethod
    def from_config(cls, clip: dict) -> Schedule:
        def keys(name: str) -> Keys:
            pts = tuple((float(t), float(v)) for t, v in clip.get(name, [[0.0, 0.0]]))
            times = [t for t, _ in pts]
            if not pts or times != sorted(times):
                raise ConfigError(f"clip {clip.get('name')!r}: {name} needs time-sorted keys")
            return pts

        return cls(keys("speed"), keys("lateral"), keys("yaw_rate"))

    def sample(self, t: np.ndarray) -> np.ndarray:
        """Commands (N, 3): forward speed, lateral speed, yaw rate (heading frame)."""
        return np.stack([_smooth_keys(k, t) for k in (self.speed, self.lateral, self.yaw_rate)], 1)


def _smooth_keys(keys: Keys, t: np.ndarray) -> np.ndarray:
    times = np.array([k[0] for k in keys])
    vals = np.array([k[1] for k in keys])
    if times.size == 1:
        return np.full(t.shape, vals[0])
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
        w = np.interp(speed, sw, walk[name])
        return w + run * (np.interp(speed, sr, run_t[name]) - w)


@dataclass(frozen=True)
class Style:
    """Per-clip individuality: small jitter on a few gait features."""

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
            trunk_lean=float(np.deg2rad(jit("trunk_lean"))),
            toe_out=float(np.deg2rad(jit("toe_out"))),
            sway_phase=float(rng.uniform(0.0, 2.0 * np.pi)),
        )


@dataclass(frozen=True)
class Body:
    """Rest skeleton (SMPL frame) plus where the soles are."""

    rest: np.ndarray  # (52, 3)
    toe_height: float  # toe-ball joint above the sole, foot flat

    def offset(self, child: int, parent: int) -> np.ndarray:
        return self.rest[child] - self.rest[parent]

    def sole(self, joint: int) -> float:
        """Height of a foot joint (ankle or toe ball) above the ground when the foot is flat."""
        foot = L_FOOT if joint in (L_ANKLE, L_FOOT) else R_FOOT
        return self.toe_height + float(self.rest[joint, 1] - self.rest[foot, 1])


# --- timeline: phase, contacts, gait mode ---------------------------------------------------------


# Features that belong to forward progression (a side-stepper does not swing the arms).
SAGITTAL = frozenset(
    {"arm_swing", "elbow_swing", "pelvis_rotation", "thorax_rotation", "speed_fluctuation",
     "toe_off_pitch", "trunk_lean"}
)  # fmt: skip


@dataclass
class Timeline:
    t: np.ndarray  # (N,) seconds, with pre- and post-roll
    command: np.ndarray  # (N, 3) vx, vy, wz in the heading frame
    speed: np.ndarray  # gait speed: hypot(vx, lateral_gain * vy), sets cadence and duty
    phase: np.ndarray  # left-leg stride phase, cumulative (touchdown at integers)
    run: np.ndarray  # run fraction 0..1
    duty: np.ndarray
    stride_rate: np.ndarray  # strides per second
    activity: np.ndarray  # stepping, smoothed to 0..1

    def leg_phase(self, side: int) -> np.ndarray:
        return np.mod(self.phase + (0.0 if side > 0 else 0.5), 1.0)

    def stance(self, side: int) -> np.ndarray:
        return self.leg_phase(side) < self.duty


def _next_freeze(ph: float, duty: float) -> float:
    """The next phase after ``ph`` in the middle of a double support: a standing posture."""
    c = (duty - 0.5) / 2.0
    return float(c + 0.5 * (np.floor((ph - c) / 0.5) + 1.0))


def build_timeline(t: np.ndarray, cmd: np.ndarray, tables: GaitTables, cfg: dict, style: Style):
    """Integrate the gait phase. Stepping starts with a command and stops in double support;
    the gait switches between walking and running with hysteresis and a short blend."""
    dt = float(t[1] - t[0])
    speed = np.hypot(cmd[:, 0], cfg["timeline"]["lateral_gain"] * cmd[:, 1])
    thr, tr = cfg["timeline"]["move_speed"], cfg["transition"]
    moving = (speed > thr) | (np.abs(cmd[:, 2]) > thr)
    n = t.size
    phase, run, duty, rate = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
    stepping = np.zeros(n)
    is_run = bool(speed[0] >= tr["walk_to_run"])
    r, on = float(is_run), bool(moving[0])
    ph = 0.0 if on else _next_freeze(-1.0, float(tables("duty", speed[:1], np.array([r]))[0]))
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
        phase[i], run[i], duty[i], rate[i], stepping[i] = ph, r, d, f, float(on)
    half = max(1, round(0.5 * cfg["timeline"]["activity_window"] / dt))
    activity = convolve1d(stepping, _window(half), mode="nearest")
    return Timeline(t, cmd, speed, phase, run, duty, rate, activity)


# --- generation context ---------------------------------------------------------------------------


def _integrate(t: np.ndarray, x: np.ndarray, at: int) -> np.ndarray:
    out = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])
    return out - out[at]


@dataclass
class _Ctx:
    """Everything one clip's generation shares; ``table`` caches per-frame gait parameters."""

    tl: Timeline
    tables: GaitTables
    body: Body
    cfg: dict
    style: Style
    fps: float
    origin: int  # index of t = 0
    yaw: np.ndarray = field(init=False)  # heading, integrated yaw rate
    path: np.ndarray = field(init=False)  # (N, 2) planar pelvis path without ripple
    _cache: dict = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        t, cmd = self.tl.t, self.tl.command
        self.yaw = _integrate(t, cmd[:, 2], self.origin)
        vel = _planar(self.yaw, cmd[:, 0], cmd[:, 1])
        self.path = np.stack([_integrate(t, vel[:, k], self.origin) for k in (0, 1)], 1)

    def table(self, name: str) -> np.ndarray:
        """A gait parameter per frame; sagittal features follow the forward speed only."""
        if name not in self._cache:
            tl = self.tl
            speed = np.abs(tl.command[:, 0]) if name in SAGITTAL else tl.speed
            self._cache[name] = self.tables(name, speed, tl.run)
        return self._cache[name]

    def deg(self, name: str) -> np.ndarray:
        return np.deg2rad(self.table(name))


# --- feet -----------------------------------------------------------------------------------------


@dataclass
class FootPlan:
    toe: np.ndarray  # (N, 3) world toe-ball joint
    yaw: np.ndarray  # (N,) foot yaw
    leg_yaw: np.ndarray  # (N,) knee-plane yaw (foot yaw without toe-out)
    pitch: np.ndarray  # (N,) heel-up pitch
    stance: np.ndarray  # (N,) bool

    def rotation(self) -> np.ndarray:
        return foot_orientation(self.yaw, self.pitch)


@dataclass(frozen=True)
class _Hold:
    start: int
    stop: int
    toe_xy: np.ndarray
    yaw: float
    leg_yaw: float


def _plan_foot(ctx: _Ctx, leg: Leg) -> FootPlan:
    """Footholds placed from the pelvis path at each stance's anchor time; swing arcs between."""
    tl, n, fc = ctx.tl, ctx.tl.t.size, ctx.cfg["foot"]
    stance = tl.stance(leg.side)
    toe_out = np.deg2rad(fc["toe_out"]) + ctx.style.toe_out
    to_toe = ctx.body.offset(leg.foot, leg.ankle)  # SMPL: z forward, x left
    plan = FootPlan(np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros(n), stance)
    heel_off = ctx.table("heel_off")
    rise = np.clip((tl.leg_phase(leg.side) / tl.duty - heel_off) / (1.0 - heel_off), 0.0, 1.0)
    stance_pitch = ctx.deg("toe_off_pitch") * tl.activity * rise**2
    holds = []
    for i0, i1 in _runs(stance):
        ta = tl.t[i0] + ctx.table("anchor")[i0] * (tl.t[i1 - 1] - tl.t[i0])
        ka = int(np.clip(np.searchsorted(tl.t, ta), 0, n - 1))
        step_time = 0.5 / max(tl.stride_rate[ka], 1e-3)
        lat = 0.5 * ctx.table("step_width")[ka] * ctx.style.step_width
        lat += fc["lateral_spread"] * abs(tl.command[ka, 1]) * step_time
        psi = float(np.interp(ta, tl.t, ctx.yaw))
        anchor = np.array([np.interp(ta, tl.t, ctx.path[:, k]) for k in (0, 1)])
        fyaw = psi + leg.side * toe_out
        toe_xy = anchor + _planar(psi, 0.0, leg.side * lat) + _planar(fyaw, to_toe[2], to_toe[0])
        plan.toe[i0:i1, :2], plan.toe[i0:i1, 2] = toe_xy, ctx.body.toe_height
        plan.yaw[i0:i1], plan.leg_yaw[i0:i1] = fyaw, psi
        plan.pitch[i0:i1] = stance_pitch[i0:i1]
        holds.append(_Hold(i0, i1, toe_xy, fyaw, psi))
    if not holds:
        raise ValueError("gait: a foot never touches the ground")
    _hold_edges(ctx, plan, holds[0], holds[-1])
    for a, b in itertools.pairwise(holds):
        _swing(ctx, leg, plan, a, b)
    return plan


def _hold_edges(ctx: _Ctx, plan: FootPlan, first: _Hold, last: _Hold) -> None:
    """Before the first and after the last planned stance (inside the rolls) the foot waits."""
    for sl, hold in ((slice(0, first.start), first), (slice(last.stop, None), last)):
        plan.toe[sl, :2], plan.toe[sl, 2] = hold.toe_xy, ctx.body.toe_height
        plan.yaw[sl], plan.leg_yaw[sl] = hold.yaw, hold.leg_yaw


def _swing(ctx: _Ctx, leg: Leg, plan: FootPlan, a: _Hold, b: _Hold) -> None:
    """Toe from one foothold to the next: a smooth forward progress in the plane, an arc in
    height, and the foot pitch unrolling from toe-off through a little toe-up to flat."""
    k = np.arange(a.stop, b.start)
    if k.size == 0:
        return
    fc = ctx.cfg["foot"]
    span = b.start - (a.stop - 1)
    u = (k - (a.stop - 1)) / span
    mid = int(k[k.size // 2])
    height = max(
        ctx.table("swing_height")[mid] * ctx.style.swing_height, float(fc["min_clearance"])
    )
    s = _progress(u, float(ctx.table("swing_arrival")[mid]))
    plan.toe[k, :2] = a.toe_xy + (b.toe_xy - a.toe_xy) * s[:, None]
    plan.toe[k, 2] = ctx.body.toe_height + height * _arc(u, float(ctx.table("swing_skew")[mid]))
    plan.yaw[k] = a.yaw + (b.yaw - a.yaw) * s
    plan.leg_yaw[k] = a.leg_yaw + (b.leg_yaw - a.leg_yaw) * s
    h00 = (1 - u) ** 2 * (1 + 2 * u)
    toe_up = np.deg2rad(fc["dorsiflexion"]) * 6.75 * u * u * (1 - u) * ctx.tl.activity[k]
    plan.pitch[k] = plan.pitch[a.stop - 1] * h00 - toe_up
    # Keep the heel above the ground while the toe is low and the foot toe-up.
    to_ankle = ctx.body.offset(leg.ankle, leg.foot)
    ankle_z = plan.toe[k, 2] + _apply(foot_orientation(plan.yaw[k], plan.pitch[k]), to_ankle)[:, 2]
    plan.toe[k, 2] += np.maximum(0.0, ctx.body.sole(leg.ankle) - ankle_z)


# --- pelvis ---------------------------------------------------------------------------------------


@dataclass
class _Root:
    rot: np.ndarray  # (N, 3, 3) world orientation of the pelvis
    yaw_osc: np.ndarray
    roll: np.ndarray
    tilt: np.ndarray


def _root(ctx: _Ctx) -> _Root:
    """Pelvis orientation: heading, rotation with the legs, obliquity, tilt, lean into turns."""
    tl, a = ctx.tl, ctx.tl.activity
    pl, mid = tl.leg_phase(+1), 0.5 * tl.duty
    yaw_osc = -a * ctx.deg("pelvis_rotation") * np.cos(2 * np.pi * pl)  # left hip forward at TD
    roll = a * ctx.deg("pelvis_obliquity") * np.cos(2 * np.pi * (pl - mid))  # swing side drops
    lean = -ctx.cfg["body"]["turn_lean"] * np.arctan(tl.command[:, 0] * tl.command[:, 2] / GRAVITY)
    tilt = ctx.deg("pelvis_tilt") + a * ctx.deg("tilt_osc") * np.cos(4 * np.pi * (pl - mid))
    rot = _rot(2, ctx.yaw + yaw_osc + np.pi / 2) @ _BASE @ _rot(2, roll + lean) @ _rot(0, tilt)
    return _Root(rot, yaw_osc, roll, tilt)


def _pelvis_ripple(ctx: _Ctx) -> np.ndarray:
    """Within-step forward-speed ripple and side-to-side sway towards the stance foot."""
    tl, a = ctx.tl, ctx.tl.activity
    pl = tl.leg_phase(+1)
    omega = 4 * np.pi * np.maximum(tl.stride_rate, 1e-3)
    fwd = a * ctx.table("speed_fluctuation") * tl.speed / omega * np.sin(4 * np.pi * pl)
    lat = a * ctx.table("lateral_sway") * np.cos(2 * np.pi * (pl - 0.5 * tl.duty))
    return _planar(ctx.yaw, fwd, lat)


def _run_bounce(ctx: _Ctx) -> np.ndarray:
    """Pelvis height of a runner relative to touchdown: sinking stance, ballistic flight."""
    tl = ctx.tl
    d = ctx.tables("duty", tl.speed, np.ones_like(tl.speed))
    t_step = 0.5 / np.maximum(tl.stride_rate, 1e-3)
    t_st, t_fl = 2 * d * t_step, np.maximum(1 - 2 * d, 0.0) * t_step
    v_up = 0.5 * GRAVITY * t_fl  # take-off speed that lands after t_fl
    tau = np.mod(2.0 * tl.phase, 1.0) * t_step  # time since the last touchdown
    x = np.clip(tau / np.maximum(t_st, 1e-6), 0.0, 1.0)
    extra = ctx.tables("bounce_extra", tl.speed, np.ones_like(tl.speed))
    z_stance = -(v_up * t_st / np.pi) * np.sin(np.pi * x) - extra * np.sin(np.pi * x) ** 2
    tf = tau - t_st
    return np.where(tau < t_st, z_stance, v_up * tf - 0.5 * GRAVITY * tf * tf)


def _knee_geometry(body: Body, leg: Leg):
    """Leg length is ``sqrt(const + 2 amp cos(knee - beta))`` for knee flexion ``knee``."""
    t, s = body.offset(leg.knee, leg.hip), body.offset(leg.ankle, leg.knee)
    a = t[1] * s[1] + t[2] * s[2]
    b = t[2] * s[1] - t[1] * s[2]
    return (
        t,
        s,
        float(np.hypot(a, b)),
        float(np.arctan2(b, a)),
        float(t @ t + s @ s + 2 * t[0] * s[0]),
    )


def leg_length(body: Body, leg: Leg, knee: np.ndarray | float) -> np.ndarray:
    """Hip-to-ankle distance at a knee flexion (radians)."""
    _, _, amp, beta, const = _knee_geometry(body, leg)
    return np.sqrt(const + 2 * amp * np.cos(np.maximum(knee, beta) - beta))


def _pelvis_height(ctx: _Ctx, hips: list[np.ndarray], ankles: list[np.ndarray],
                   feet: list[FootPlan]) -> np.ndarray:  # fmt: skip
    """Highest pelvis the stance legs reach with the knees flexed at least ``knee_min``.

    ``hips`` are the world hips with the pelvis at height 0. Swing legs do not constrain the pelvis:
    their ankles are pulled in instead (``_reach_in``).
    """
    tl, fc, fps = ctx.tl, ctx.cfg["foot"], ctx.fps
    cap = np.full(tl.t.size, np.inf)
    for leg, hip, ankle, foot in zip(LEGS, hips, ankles, feet, strict=True):
        reach = leg_length(ctx.body, leg, ctx.deg("knee_min"))
        horiz2 = np.sum((ankle[:, :2] - hip[:, :2]) ** 2, axis=1)
        top = ankle[:, 2] + np.sqrt(np.maximum(reach**2 - horiz2, 0.0)) - hip[:, 2]
        cap = np.where(foot.stance, np.minimum(cap, top), cap)
    walk = _lower_envelope(cap, round(fc["envelope"] * fps))
    bounce = _run_bounce(ctx)
    base = _lower_envelope(cap - bounce, round(fc["run_envelope"] * fps))
    z = walk + tl.run * (base + bounce - walk)
    bc = ctx.cfg["body"]
    wave = 1 - np.cos(2 * np.pi * bc["sway_rate"] * tl.t + ctx.style.sway_phase)
    return np.minimum(z - bc["sway"] * (1 - tl.activity) * wave / 2, cap)


# --- legs -----------------------------------------------------------------------------------------


def _reach_in(ctx: _Ctx, leg: Leg, hip_w: np.ndarray, ankle_w: np.ndarray, swing: np.ndarray):
    """Swing ankle targets beyond the leg's reach, pulled towards the hip (smooth saturation)."""
    fc = ctx.cfg["foot"]
    soft = float(fc["reach_soft"])
    knee0 = float(leg_length(ctx.body, leg, np.deg2rad(fc["swing_knee_min"]))) - soft
    rel = ankle_w - hip_w
    dist = np.linalg.norm(rel, axis=1)
    sat = np.where(dist > knee0, knee0 + soft * np.tanh((dist - knee0) / soft), dist)
    return hip_w + rel * np.where(swing, sat / np.maximum(dist, 1e-9), 1.0)[:, None]


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    e1 = primary / np.linalg.norm(primary, axis=-1, keepdims=True)
    e2 = secondary - np.sum(secondary * e1, axis=-1, keepdims=True) * e1
    e2 /= np.linalg.norm(e2, axis=-1, keepdims=True)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def leg_ik(body: Body, leg: Leg, root: np.ndarray, hip_w: np.ndarray, ankle_w: np.ndarray,
           foot_w: np.ndarray, knee_yaw: np.ndarray) -> tuple[np.ndarray, ...]:  # fmt: skip
    """Hip, knee and ankle local rotations that put the ankle at ``ankle_w`` with the foot at
    ``foot_w``; the knee bends in the vertical plane of ``knee_yaw``. Analytic, so exact."""
    t, s, amp, beta, const = _knee_geometry(body, leg)
    rt = np.swapaxes(root, -1, -2)
    d = _apply(rt, ankle_w - hip_w)
    cos_k = np.clip((np.sum(d * d, axis=1) - const) / (2 * amp), -1.0, 1.0)
    r_knee = _rot(0, beta + np.arccos(cos_k))
    v = t + _apply(r_knee, s)
    knee_axis = np.stack([-np.sin(knee_yaw), np.cos(knee_yaw), np.zeros_like(knee_yaw)], 1)
    rest = _frame(v, np.broadcast_to([1.0, 0.0, 0.0], v.shape))
    r_hip = _frame(d, _apply(rt, knee_axis)) @ np.swapaxes(rest, -1, -2)
    r_ankle = np.swapaxes(root @ r_hip @ r_knee, -1, -2) @ foot_w
    return r_hip, r_knee, r_ankle


# --- upper body -----------------------------------------------------------------------------------


def _upper_body(ctx: _Ctx, root: _Root) -> dict[int, np.ndarray]:
    """Spine counter-rotation and lean, a level head, arms swinging opposite to the legs."""
    tl, a, bc = ctx.tl, ctx.tl.activity, ctx.cfg["body"]
    pl = tl.leg_phase(+1)
    thorax = a * ctx.deg("thorax_rotation") * np.cos(2 * np.pi * pl)  # right shoulder forward
    lean = ctx.deg("trunk_lean") + ctx.style.trunk_lean
    spine_yaw, spine_lean, spine_roll = thorax - root.yaw_osc, lean - root.tilt, -0.8 * root.roll
    out = {}
    for j, w in zip(SPINE, (0.3, 0.35, 0.35), strict=True):
        out[j] = _rot(1, w * spine_yaw) @ _rot(0, w * spine_lean) @ _rot(2, w * spine_roll)
    head_pitch = np.deg2rad(bc["head_pitch"]) - lean
    for j in (NECK, HEAD):
        out[j] = _rot(1, -0.5 * thorax) @ _rot(0, 0.5 * head_pitch)
    swing = ctx.deg("arm_swing") * ctx.style.arm_swing * a
    offset, down = ctx.deg("arm_offset"), np.deg2rad(bc["arm_down"])
    elbow, elbow_swing = ctx.deg("elbow_flex"), ctx.deg("elbow_swing") * a
    for side, sh, el in ((+1, L_SHOULDER, L_ELBOW), (-1, R_SHOULDER, R_ELBOW)):
        fwd = -np.cos(2 * np.pi * tl.leg_phase(side))  # -1: arm back as the same-side leg lands
        out[sh] = _rot(0, -(offset + swing * fwd)) @ _rot(2, np.full_like(fwd, -side * down))
        out[el] = _rot(1, -side * (elbow + elbow_swing * 0.5 * (fwd + 1)))
    return out


def _hands(n: int, cfg: dict) -> dict[int, np.ndarray]:
    """Relaxed fingers: a constant curl towards the palm."""
    curl, thumb = np.deg2rad(cfg["body"]["finger_curl"]), np.deg2rad(cfg["body"]["thumb_curl"])
    out = {}
    for side, first in ((+1, 22), (-1, 37)):
        for finger in range(5):
            m = _rot(2, np.full(n, -side * (thumb if finger == 4 else curl)))
            for seg in range(3):
                out[first + 3 * finger + seg] = m
    return out


# --- synthesis ------------------------------------------------------------------------------------


@dataclass
class Gait:
    """A synthesised clip: AMASS-style axis-angles and translation plus the generator's plan."""

    fps: float
    rotations: np.ndarray  # (N, 52, 3); [:, 0] is the root orientation
    trans: np.ndarray  # (N, 3), AMASS convention: pelvis = rest pelvis + trans
    command: np.ndarray  # (N, 3) commanded vx, vy, wz
    contact: np.ndarray  # (N, 2) planned stance, left/right
    run: np.ndarray  # (N,) run fraction
    ankle_target: np.ndarray  # (N, 2, 3) world ankle targets, for self-checks


def synthesize(rest: np.ndarray, schedule: Schedule, fps: float, duration: float, cfg: dict,
               style: Style | None = None) -> Gait:  # fmt: skip
    """``duration`` seconds of locomotion at ``fps`` for a body with SMPL-H rest joints ``rest``."""
    if rest.shape != (N_JOINTS, 3):
        raise ValueError(f"expected SMPL-H rest joints (52, 3), got {rest.shape}")
    if fps <= 0 or duration <= 0:
        raise ValueError(f"fps and duration must be positive, got {fps} and {duration}")
    style = style or Style()
    tables = GaitTables(cfg["gait"])
    n_pre, n_post = (
        round(cfg["timeline"]["pre_roll"] * fps),
        round(cfg["timeline"]["post_roll"] * fps),
    )
    n_clip = round(duration * fps) + 1
    t = (np.arange(n_pre + n_clip + n_post) - n_pre) / fps
    tl = build_timeline(t, schedule.sample(np.clip(t, 0.0, duration)), tables, cfg, style)
    ctx = _Ctx(tl, tables, Body(rest, float(cfg["foot"]["toe_height"])), cfg, style, fps, n_pre)
    root = _root(ctx)
    feet = [_plan_foot(ctx, leg) for leg in LEGS]
    foot_rot = [f.rotation() for f in feet]
    ankles = [
        f.toe + _apply(r, ctx.body.offset(leg.ankle, leg.foot))
        for f, r, leg in zip(feet, foot_rot, LEGS, strict=True)
    ]
    hips = [_apply(root.rot, ctx.body.offset(leg.hip, PELVIS)) for leg in LEGS]
    pelvis = np.zeros((t.size, 3))
    pelvis[:, :2] = ctx.path + _pelvis_ripple(ctx)
    at_zero = [h + np.pad(pelvis[:, :2], ((0, 0), (0, 1))) for h in hips]  # pelvis at z = 0
    pelvis[:, 2] = _pelvis_height(ctx, at_zero, ankles, feet)
    local = {PELVIS: root.rot}
    for k, (leg, foot, f_rot, hip) in enumerate(zip(LEGS, feet, foot_rot, hips, strict=True)):
        hip_w = pelvis + hip
        ankles[k] = _reach_in(ctx, leg, hip_w, ankles[k], ~foot.stance)
        hip_r, knee_r, ankle_r = leg_ik(
            ctx.body, leg, root.rot, hip_w, ankles[k], f_rot, foot.leg_yaw
        )
        local.update({leg.hip: hip_r, leg.knee: knee_r, leg.ankle: ankle_r})
    local.update(_upper_body(ctx, root))
    local.update(_hands(t.size, cfg))
    rot = np.zeros((t.size, N_JOINTS, 3))
    for j, m in local.items():
        rot[:, j] = Rotation.from_matrix(m).as_rotvec()
    crop = slice(n_pre, n_pre + n_clip)
    return Gait(
        fps=float(fps),
        rotations=rot[crop],
        trans=(pelvis - rest[PELVIS])[crop],
        command=tl.command[crop],
        contact=np.stack([f.stance for f in feet], 1)[crop],
        run=tl.run[crop],
        ankle_target=np.stack(ankles, 1)[crop],
    )
