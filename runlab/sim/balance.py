"""A contact-switched balance feedback added to the prior's joint targets (not in the RuN paper).

The CMG is open-loop: tracked with zero residual, its stepping topples the G1 within 1–2 s at
slow commands. The correction that keeps a biped up depends on the phase: a stance leg corrects
tilt with its ankle and hip (ankle and hip strategies), a swing leg changes where the foot lands
(foot placement). ``balance_feedback`` is that law in its simplest form: joint offsets linear in
a few base-state features, with one gain table for legs in contact, one for swing legs and one
for the waist. The gains are data (``assets/sim/balance.toml``), searched on a prior with
``python -m runlab.sim.balance_search``.

A residual policy on top of it (the ``run_balance`` variant) starts from a prior that stays up
about twice as long at slow commands (docs/experiments/2026-12-22-balance-feedback.md has what
it does and does not buy). Deployment needs foot contact, which the simulator reports; a robot
without foot sensors would estimate it.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from runlab.config import ConfigError
from runlab.joints import JOINT_ORDER
from runlab.sim import frames
from runlab.sim.state import PhysicsState

# Base-state features, all O(0.1–1) near upright: tilt (rad), tilt rates (rad/s), velocity error
# in the heading frame (m/s); a gain on ``abs_pitch`` lifts a swing foot more the more the base
# tilts. ``roll_mirrored`` is roll with the right leg's sign flipped, so a gain on it moves the
# two legs in opposite directions.
FEATURES = (
    "pitch",
    "abs_pitch",
    "pitch_rate",
    "roll",
    "roll_mirrored",
    "roll_rate",
    "vx_error",
    "vy_error",
)
LEG_ROLES = ("hip_pitch", "hip_roll", "knee", "ankle_pitch", "ankle_roll")
TORSO_ROLES = ("waist_pitch", "waist_roll")
TABLES = ("stance", "swing", "torso")


def _joint(name: str) -> int:
    return JOINT_ORDER.index(name)


def _role_joints(table: str, role: str) -> list[tuple[int, int]]:
    """(joint index, side) pairs a role maps to: side 0 left, 1 right, -1 the waist."""
    if table == "torso":
        return [(_joint(f"{role}_joint"), -1)]
    return [(_joint(f"{side}_{role}_joint"), i) for i, side in enumerate(("left", "right"))]


@dataclass(frozen=True)
class BalanceGains:
    """Gain matrices (B, 3, 29, F): B gain sets (1 for a configuration, many for a search), one
    matrix per table (stance, swing, torso), joints × features; and the offset limit (rad)."""

    matrix: torch.Tensor
    max_offset_rad: float

    @property
    def batch(self) -> int:
        return self.matrix.shape[0]

    @staticmethod
    def from_dict(cfg: dict[str, Any] | None) -> BalanceGains:
        """From ``{max_offset_rad, stance: {role: {feature: gain}}, swing: ..., torso: ...}``."""
        cfg = dict(cfg or {})
        cfg.pop("search", None)  # the search's own settings (runlab/sim/balance_search.py)
        limit = cfg.pop("max_offset_rad", 0.5)
        if type(limit) not in (int, float) or limit <= 0:
            raise ConfigError(f"balance max_offset_rad must be a positive number, not {limit!r}")
        unknown = set(cfg) - set(TABLES)
        if unknown:
            raise ConfigError(f"unknown balance tables {sorted(unknown)}; known: {list(TABLES)}")
        matrix = torch.zeros((1, len(TABLES), len(JOINT_ORDER), len(FEATURES)))
        for t, table in enumerate(TABLES):
            roles = TORSO_ROLES if table == "torso" else LEG_ROLES
            rows = cfg.get(table) or {}
            for role, gains in rows.items():
                if role not in roles:
                    raise ConfigError(
                        f"balance.{table}: unknown joint role {role!r}; known: {list(roles)}"
                    )
                for feature, gain in dict(gains).items():
                    if feature not in FEATURES:
                        raise ConfigError(
                            f"balance.{table}.{role}: unknown feature {feature!r}; "
                            f"known: {list(FEATURES)}"
                        )
                    if type(gain) not in (int, float):
                        raise ConfigError(
                            f"balance.{table}.{role}.{feature} must be a number, not {gain!r}"
                        )
                    f = FEATURES.index(feature)
                    for j, _ in _role_joints(table, role):
                        matrix[0, t, j, f] = float(gain)
        return BalanceGains(matrix, float(limit))

    @staticmethod
    def from_vector(vector: torch.Tensor, max_offset_rad: float) -> BalanceGains:
        """(B, P) free gains, in the order of ``parameters()``, as gain sets."""
        v = torch.as_tensor(vector, dtype=torch.float32)
        params = parameters()
        if v.ndim != 2 or v.shape[1] != len(params):
            raise ValueError(
                f"balance gain vectors must be (B, {len(params)}), got {tuple(v.shape)}"
            )
        matrix = torch.zeros((v.shape[0], len(TABLES), len(JOINT_ORDER), len(FEATURES)))
        for p, (table, role, feature) in enumerate(params):
            t, f = TABLES.index(table), FEATURES.index(feature)
            for j, _ in _role_joints(table, role):
                matrix[:, t, j, f] = v[:, p]
        return BalanceGains(matrix, float(max_offset_rad))

    def to_vector(self) -> torch.Tensor:
        """(B, P): the inverse of ``from_vector`` (the left leg's value for leg roles)."""
        out = torch.zeros((self.batch, len(parameters())))
        for p, (table, role, feature) in enumerate(parameters()):
            j, _ = _role_joints(table, role)[0]
            out[:, p] = self.matrix[:, TABLES.index(table), j, FEATURES.index(feature)]
        return out

    def to_dict(self, index: int = 0) -> dict[str, Any]:
        """Gain set ``index`` as the TOML layout (zero gains left out)."""
        out: dict[str, Any] = {"max_offset_rad": self.max_offset_rad}
        vec = self.to_vector()[index]
        for p, (table, role, feature) in enumerate(parameters()):
            value = float(vec[p])
            if value != 0.0:
                out.setdefault(table, {}).setdefault(role, {})[feature] = round(value, 5)
        return out

    @property
    def is_zero(self) -> bool:
        return not bool(self.matrix.any())


def _leg_side() -> torch.Tensor:
    """(29,) the leg each joint belongs to: 0 left, 1 right, -1 neither."""
    side = torch.full((len(JOINT_ORDER),), -1, dtype=torch.long)
    for role in LEG_ROLES:
        for j, s in _role_joints("stance", role):
            side[j] = s
    return side


_LEG_SIDE = _leg_side()


def load_gains(path: Path) -> BalanceGains:
    """Gains from a TOML file in the layout of ``assets/sim/balance.toml``."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such balance gains file")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not TOML ({exc})") from exc
    try:
        return BalanceGains.from_dict(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def parameters() -> list[tuple[str, str, str]]:
    """Every free gain (table, role, feature), the two legs sharing one value per role."""
    out = []
    for table in TABLES:
        roles = TORSO_ROLES if table == "torso" else LEG_ROLES
        out += [(table, role, feature) for role in roles for feature in FEATURES]
    return out


def balance_features(
    gravity_b: torch.Tensor,
    omega_b: torch.Tensor,
    v_heading: torch.Tensor,
    command: torch.Tensor,
) -> torch.Tensor:
    """(N, 2, F): the features per leg (left, right): base tilt from the gravity direction in the
    base frame (pitch > 0 nose down), tilt rates, velocity error against the command."""
    g = gravity_b
    pitch = torch.atan2(g[:, 0], -g[:, 2])
    roll = torch.atan2(-g[:, 1], -g[:, 2])
    base = torch.stack(
        [
            pitch,
            pitch.abs(),
            omega_b[:, 1],
            roll,
            roll,
            omega_b[:, 0],
            v_heading[:, 0] - command[:, 0],
            v_heading[:, 1] - command[:, 1],
        ],
        dim=-1,
    )
    legs = base[:, None, :].repeat(1, 2, 1)
    legs[:, 1, FEATURES.index("roll_mirrored")] *= -1.0
    return legs


def balance_feedback(
    gains: BalanceGains, features: torch.Tensor, foot_contact: torch.Tensor
) -> torch.Tensor:
    """(N, 29) joint-target offsets (rad): stance gains on legs in contact, swing gains on legs
    in the air, torso gains on the waist, each offset clipped to ``max_offset_rad``. With one gain
    set it applies to every environment; with B = N sets, set i to environment i."""
    n = features.shape[0]
    m = gains.matrix.to(features.device, features.dtype)
    if m.shape[0] not in (1, n):
        raise ValueError(f"{m.shape[0]} balance gain sets for {n} environments")
    m = m.expand(n, *m.shape[1:])
    contact = foot_contact.to(features.dtype)  # (N, 2)
    legs = _LEG_SIDE >= 0
    leg_side = _LEG_SIDE.clamp(min=0).to(features.device)
    # per joint: its leg's features (the waist reads the left copy: roll_mirrored unused there)
    per_joint = features[:, leg_side, :]  # (N, 29, F)
    stance = contact[:, leg_side] * legs.to(features.device, features.dtype)  # (N, 29)
    swing = (1.0 - contact[:, leg_side]) * legs.to(features.device, features.dtype)
    waist = (~legs).to(features.device, features.dtype).expand(n, -1)
    out = (
        stance * (m[:, 0] * per_joint).sum(-1)
        + swing * (m[:, 1] * per_joint).sum(-1)
        + waist * (m[:, 2] * per_joint).sum(-1)
    )
    return out.clamp(-gains.max_offset_rad, gains.max_offset_rad)


def state_feedback(
    gains: BalanceGains,
    qpos: torch.Tensor,
    qvel: torch.Tensor,
    foot_contact: torch.Tensor,
    command: torch.Tensor,
) -> torch.Tensor:
    """``balance_feedback`` from MuJoCo-layout base state (qpos (N, 36), qvel (N, 35))."""
    quat = qpos[:, 3:7]
    v_heading = frames.to_heading(qvel[:, :3], frames.yaw(quat))
    feats = balance_features(frames.projected_gravity(quat), qvel[:, 3:6], v_heading, command)
    return balance_feedback(gains, feats, foot_contact)


def feedback_residual(
    gains: BalanceGains, command: np.ndarray
) -> Callable[[PhysicsState, int], np.ndarray]:
    """A ``track_references`` residual: the balance feedback of each robot's state."""
    cmd = torch.as_tensor(command, dtype=torch.float32)

    def residual(state: PhysicsState, t: int) -> np.ndarray:
        out = state_feedback(gains, state.qpos, state.qvel, state.foot_contact, cmd)
        return out.double().numpy()

    return residual
