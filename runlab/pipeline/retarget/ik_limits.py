"""Kinematic limits runlab adds to mink's: composable objects the IK stacks with the others."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint, Limit


class StepCollisionAvoidanceLimit(mink.CollisionAvoidanceLimit):
    """mink's collision avoidance with its bound in step units.

    mink 1.3's QP variable is the step Δq, but this limit's bound is ``gain * (d - d_min) / dt``:
    a velocity. At 50 Hz that lets two geoms close 42 times the gap in one step, so nothing is
    avoided. Evaluating it with dt = 1 gives the intended ``gain * (d - d_min)`` per step.
    """

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt
        return super().compute_qp_inequalities(configuration, 1.0)


class FloorLimit(Limit):
    """Sole points may not go below the floor: ``z_i + J_z,i Δq >= height``, linearised per step.

    One row per sole point (the lowest points of the foot's contact spheres), so a tilted foot
    cannot dig a heel or a toe into the ground while the IK follows the human's foot orientation.
    """

    def __init__(
        self, model: mujoco.MjModel, sole_points: dict[str, np.ndarray], height: float = 0.0
    ):
        self.model = model
        self.height = height
        self.points: list[tuple[int, np.ndarray]] = []
        for body, points in sole_points.items():
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
            if bid < 0:
                raise ValueError(f"FloorLimit: the model has no body {body!r}")
            self.points += [(bid, np.asarray(p, dtype=np.float64)) for p in points]
        self._jacp = np.empty((3, model.nv))

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt
        data = configuration.data
        g = np.empty((len(self.points), self.model.nv))
        h = np.empty(len(self.points))
        for row, (bid, local) in enumerate(self.points):
            world = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ local
            mujoco.mj_jac(self.model, data, self._jacp, None, world, bid)
            g[row] = -self._jacp[2]
            h[row] = world[2] - self.height
        return Constraint(G=g, h=h)


class FrameStepLimit(Limit):
    """Each joint's change from the previous output frame within ``velocity * frame_dt``.

    mink's ``VelocityLimit`` bounds one solver iteration's step, and a frame may take several
    iterations (and a warm start), so on its own it lets a joint move several times its velocity
    limit between two stored frames: the jump of an IK branch flip. This limit bounds the sum:
    ``|q + Δq - q_prev| <= v_max * frame_dt`` per hinge joint, with ``q_prev`` set once per frame
    (``set_previous``; ``None`` before the first frame leaves the step free).
    """

    def __init__(self, model: mujoco.MjModel, max_velocity: np.ndarray, frame_dt: float):
        self.model = model
        self.max_step = np.asarray(max_velocity, dtype=np.float64) * frame_dt
        nv, n = model.nv, len(self.max_step)
        self.dofs = np.arange(nv - n, nv)  # the hinge joints follow the floating base's 6 DOFs
        self.qpos_index = np.arange(model.nq - n, model.nq)
        self.previous: np.ndarray | None = None
        eye = np.zeros((n, nv))
        eye[np.arange(n), self.dofs] = 1.0
        self._g = np.vstack([eye, -eye])

    def set_previous(self, qpos: np.ndarray | None) -> None:
        self.previous = None if qpos is None else np.asarray(qpos)[self.qpos_index].copy()

    def band(self, qpos: np.ndarray) -> np.ndarray:
        """``qpos`` with its joints moved into the allowed band around the previous frame."""
        if self.previous is None:
            return qpos
        out = np.array(qpos, dtype=np.float64)
        lo, hi = self.previous - self.max_step, self.previous + self.max_step
        out[self.qpos_index] = np.clip(out[self.qpos_index], lo, hi)
        return out

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt
        if self.previous is None:
            return Constraint()
        moved = configuration.q[self.qpos_index] - self.previous
        return Constraint(
            G=self._g, h=np.concatenate([self.max_step - moved, self.max_step + moved])
        )
