"""One policy evaluation episode at the control rate, as arrays: what the MCAP log holds.

The shapes are checked when the log is made, so a wrong array fails where it was produced, not in
the viewer or in a reader months later.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MetaValue = str | int | float | bool

# field -> shape with "T" for the steps, "J" for the joints and None for any width
_SHAPES: dict[str, tuple] = {
    "time": ("T",),
    "qpos": ("T", "J+7"),
    "qvel": ("T", "J+6"),
    "joint_torque": ("T", "J"),
    "q_ref": ("T", "J"),
    "qd_ref": ("T", "J"),
    "command": ("T", 3),
    "velocity": ("T", 3),
    "actor_obs": ("T", None),
    "critic_obs": ("T", None),
    "action": ("T", "J"),
    "joint_target": ("T", "J"),
    "reward": ("T",),
}


@dataclass(frozen=True, eq=False, kw_only=True)
class EpisodeLog:
    """One evaluation episode. ``qpos``/``qvel`` are MuJoCo's layout (root position, root quat
    w x y z, joints); velocities and commands are (vx, vy, ωz) in the heading frame."""

    name: str
    fps: float
    joint_names: tuple[str, ...]
    time: np.ndarray  # (T,) seconds
    qpos: np.ndarray  # (T, 7 + J)
    qvel: np.ndarray  # (T, 6 + J)
    joint_torque: np.ndarray  # (T, J)
    q_ref: np.ndarray  # (T, J) motion-prior reference
    qd_ref: np.ndarray  # (T, J)
    command: np.ndarray  # (T, 3)
    velocity: np.ndarray  # (T, 3) measured
    actor_obs: np.ndarray  # (T, Da)
    critic_obs: np.ndarray  # (T, Dc)
    action: np.ndarray  # (T, J) policy output
    joint_target: np.ndarray  # (T, J) PD targets
    reward: np.ndarray  # (T,)
    reward_terms: dict[str, np.ndarray]  # term -> (T,)
    done: np.ndarray  # (T,) bool: True on the last step of a fall or a time-out
    fell: bool
    meta: dict[str, MetaValue] = field(default_factory=dict)

    def __post_init__(self) -> None:
        def fail(problem: str) -> None:
            raise ValueError(f"episode {self.name!r}: {problem}")

        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"episode name must be a non-empty string, not {self.name!r}")
        if not np.isfinite(self.fps) or self.fps <= 0:
            fail(f"fps must be positive, not {self.fps}")
        put("fps", float(self.fps))
        names = tuple(self.joint_names)
        if len(set(names)) != len(names) or not all(isinstance(n, str) for n in names):
            fail("joint_names must be distinct strings")
        put("joint_names", names)
        n_joints = len(names)
        if np.ndim(self.time) != 1:
            fail(f"time has shape {np.shape(self.time)}, expected (T,)")
        n_steps = len(self.time)
        for key, spec in _SHAPES.items():
            arr = np.asarray(getattr(self, key), dtype=np.float64)
            want = tuple(n_steps if d == "T" else _width(d, n_joints) for d in spec)
            if arr.ndim != len(want) or any(
                w is not None and s != w for s, w in zip(arr.shape, want, strict=True)
            ):
                fail(f"{key} has shape {arr.shape}, expected {_show(spec, n_steps, n_joints)}")
            put(key, arr)
        terms = {}
        for term, values in self.reward_terms.items():
            arr = np.asarray(values, dtype=np.float64)
            if arr.shape != (n_steps,):
                fail(f"reward term {term!r} has shape {arr.shape}, expected ({n_steps},)")
            terms[str(term)] = arr
        put("reward_terms", terms)
        done = np.asarray(self.done)
        if done.dtype != np.bool_ or done.shape != (n_steps,):
            fail(f"done must be a ({n_steps},) bool array, not {done.shape} {done.dtype}")
        put("done", done)
        if not isinstance(self.fell, bool | np.bool_):
            fail(f"fell must be a bool, not {type(self.fell).__name__}")
        put("fell", bool(self.fell))
        put("meta", {str(k): _meta_value(self.name, k, v) for k, v in self.meta.items()})

    @property
    def n_steps(self) -> int:
        return int(self.time.shape[0])


def _width(dim: object, n_joints: int) -> int | None:
    if dim == "J":
        return n_joints
    if isinstance(dim, str):  # "J+7"
        return n_joints + int(dim.split("+")[1])
    return dim  # type: ignore[return-value]


def _show(spec: tuple, n_steps: int, n_joints: int) -> str:
    dims = [
        str(n_steps) if d == "T" else ("any" if d is None else str(_width(d, n_joints)))
        for d in spec
    ]
    return "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"


def _meta_value(episode: str, key: object, value: object) -> MetaValue:
    if isinstance(value, np.generic):
        value = value.item()
    if not isinstance(value, str | int | float | bool):
        raise ValueError(
            f"episode {episode!r}: meta {key!r} is a {type(value).__name__}; "
            "use str, int, float or bool"
        )
    return value
