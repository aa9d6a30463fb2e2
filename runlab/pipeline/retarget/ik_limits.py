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
