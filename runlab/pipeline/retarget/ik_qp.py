"""mink's IK quadratic program, assembled lean and solved by DAQP directly.

``mink.solve_ik`` asks every task for its residual one by one, stacks every limit's rows into one
inequality block (inactive collision rows included, with an infinite bound) and hands the problem
to qpsolvers, which copies it again for DAQP. Building the problem that way costs more than
solving it. Here the same problem is assembled with less work:

* the frame tasks on bodies, most of the objective, are evaluated together by
  :class:`FrameTaskStack` with mink's own compiled SE(3) operations;
* limits whose rows bound single DOFs (configuration, velocity, the frame-step band) become
  DAQP's variable bounds, their intersection, computed from the limits' parameters: the same
  feasible set with a third of the rows;
  only coupled rows (collision avoidance, the floor) stay general, and rows that bound nothing
  (an infinite ``h``) are left out;
* DAQP is called directly.

The problem is mink's: the same tasks, costs, gains, Levenberg-Marquardt terms, damping and
limits; ``tests/test_ik_qp.py`` holds the step to ``mink.solve_ik``'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from ctypes import c_int

import daqp
import mink
import mujoco
import numpy as np
from mink.lie import _lie_ops_c as se3

NO_BOUND = 1e30  # DAQP's infinity


class FrameTaskStack:
    """Several ``mink.FrameTask`` s on bodies, evaluated together.

    Their stacked weighted residual ``(W, e, mu)`` is what the tasks give one by one; targets,
    costs and gains are read from the task objects at every call, so ``set_target`` and
    ``set_position_cost`` work as usual.
    """

    def __init__(self, model: mujoco.MjModel, tasks: Sequence[mink.FrameTask]):
        for task in tasks:
            if task.frame_type != "body":
                raise ValueError(
                    f"FrameTaskStack takes body frames; {task.frame_name!r} is a "
                    f"{task.frame_type}: pass it to the solve as an ordinary task"
                )
        self.model = model
        self.tasks = list(tasks)
        self.bodies = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, t.frame_name) for t in tasks
        ]
        k = len(tasks)
        self._jac = np.empty((k, 6, model.nv))
        self._map = np.empty((k, 6, 6))  # jlog(T_tb) per task
        self._error = np.empty((k, 6))
        self._data: mujoco.MjData | None = None

    def _bind(self, data: mujoco.MjData) -> None:
        """Views of the body poses of ``data`` (an MjData attribute access builds a new array)."""
        self._data = data
        self._xpos, self._xquat, self._xmat = data.xpos, data.xquat, data.xmat

    def residual(self, configuration: mink.Configuration) -> tuple[np.ndarray, np.ndarray, float]:
        data, model, bodies, tasks = configuration.data, self.model, self.bodies, self.tasks
        if data is not self._data:
            self._bind(data)
        k = len(tasks)
        frames = np.concatenate([self._xquat[bodies], self._xpos[bodies]], axis=1)
        jac, error, jlog = self._jac, self._error, self._map
        for i, task in enumerate(tasks):
            pose = task.transform_target_to_world
            if pose is None:
                raise mink.TargetNotSet(type(task).__name__)
            target, frame = pose.wxyz_xyz, frames[i]
            mujoco.mj_jacBody(model, data, jac[i, :3], jac[i, 3:], bodies[i])
            error[i] = se3.se3_rminus(target, frame)
            jlog[i] = se3.se3_jlog(se3.se3_inverse_multiply(target, frame))
        costs = np.array([task.cost for task in tasks])
        gains = np.array([task.gain for task in tasks])
        damping = np.array([task.lm_damping for task in tasks])
        # The body-frame Jacobian: both halves of the world-aligned one rotated by R_wb^T.
        rot_t = self._xmat[bodies].reshape(k, 1, 3, 3).transpose(0, 1, 3, 2)
        body_jac = np.matmul(rot_t, jac.reshape(k, 2, 3, -1)).reshape(k, 6, -1)
        weighted_error = costs * (-gains[:, None] * error)
        weighted_jacobian = -costs[:, :, None] * np.matmul(jlog, body_jac)
        mu = float(damping @ np.einsum("ka,ka->k", weighted_error, weighted_error))
        return weighted_jacobian.reshape(-1, model.nv), weighted_error.reshape(-1), mu


def qp_objective(
    configuration: mink.Configuration,
    frames: FrameTaskStack | None,
    tasks: Sequence[mink.Task],
    damping: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, c) as ``mink.solve_ik`` assembles them: the sum of WᵀW over residual tasks, their LM
    terms and ``damping`` on the diagonal, plus the dense objectives of tasks without one."""
    nv = configuration.model.nv
    parts = [frames.residual(configuration)] if frames is not None else []
    dense_h, dense_c = None, None
    for task in tasks:
        residual = task.compute_qp_residual(configuration)
        if residual is None:
            objective = task.compute_qp_objective(configuration)
            dense_h = objective.H if dense_h is None else dense_h + objective.H
            dense_c = objective.c if dense_c is None else dense_c + objective.c
        else:
            parts.append(residual)
    if parts:
        w = np.vstack([p[0] for p in parts])
        h = w.T @ w
        c = -(np.concatenate([p[1] for p in parts]) @ w)
    else:
        h, c = np.zeros((nv, nv)), np.zeros(nv)
    h.flat[:: nv + 1] += damping + sum(p[2] for p in parts)
    if dense_h is not None:
        h += dense_h
        c += dense_c
    return h, c


_JOINTS_WITH_A_BOX = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)


def is_box_limit(limit: mink.Limit) -> bool:
    """Whether ``limit``'s rows bound single DOFs, so that it can be a variable bound: mink's
    velocity limit, its configuration limit on hinge and slide joints (a ball joint's row is
    coupled), or a limit with a ``bounds(configuration)`` method."""
    if hasattr(limit, "bounds") or isinstance(limit, mink.VelocityLimit):
        return True
    if not isinstance(limit, mink.ConfigurationLimit):
        return False
    if len(getattr(limit, "_ball_qposadr", [-1])) != 0:
        return False
    joints = limit.model.dof_jntid[np.asarray(limit.indices, dtype=int)]
    return bool(np.isin(limit.model.jnt_type[joints], _JOINTS_WITH_A_BOX).all())


class _LimitBounds:
    """One box limit as ``(dofs, lower, upper)`` bounds on the step, from its parameters: mink's
    rows are ``P dq <= h_max`` and ``-P dq <= h_min`` with P a selection of DOFs."""

    def __init__(self, model: mujoco.MjModel, limit: mink.Limit):
        self.limit = limit
        self.dofs = np.asarray(getattr(limit, "indices", []), dtype=int)
        if isinstance(limit, mink.ConfigurationLimit):
            self.qpos = model.jnt_qposadr[model.dof_jntid[self.dofs]]
            self.lo_q = limit.lower[self.qpos]
            self.hi_q = limit.upper[self.qpos]

    def __call__(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        limit = self.limit
        if hasattr(limit, "bounds"):
            return limit.bounds(configuration)
        if isinstance(limit, mink.ConfigurationLimit):  # hinge and slide: q_max - q, q - q_min
            q = configuration.data.qpos[self.qpos]
            return self.dofs, -limit.gain * (q - self.lo_q), limit.gain * (self.hi_q - q)
        assert isinstance(limit, mink.VelocityLimit)
        step = dt * limit.limit
        return self.dofs, -step, step


class LeanSolver:
    """``mink.solve_ik(configuration, [*frames.tasks, *tasks], dt, "daqp", damping=damping,
    limits=limits)``, up to DAQP's tolerance, with less assembly.

    Box limits (``is_box_limit``) become variable bounds; the others stay rows.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        frames: FrameTaskStack | None,
        limits: Sequence[mink.Limit],
        damping: float,
    ):
        self.model = model
        self.frames = frames
        self.box_limits = [_LimitBounds(model, lim) for lim in limits if is_box_limit(lim)]
        self.row_limits = [lim for lim in limits if not is_box_limit(lim)]
        self.damping = float(damping)

    def bounds(self, configuration: mink.Configuration, dt: float):
        """The intersection of the box limits: per DOF, the lowest and highest step."""
        nv = self.model.nv
        lower = np.full(nv, -NO_BOUND)
        upper = np.full(nv, NO_BOUND)
        for limit in self.box_limits:
            box = limit(configuration, dt)
            if box is None:
                continue
            dofs, lo, hi = box
            upper[dofs] = np.minimum(upper[dofs], hi)
            lower[dofs] = np.maximum(lower[dofs], lo)
        return lower, upper

    def solve(
        self, configuration: mink.Configuration, tasks: Sequence[mink.Task], dt: float
    ) -> np.ndarray:
        """The tangent velocity of one IK step (raises ``mink.NoSolutionFound`` if infeasible)."""
        hessian, linear = qp_objective(configuration, self.frames, tasks, self.damping)
        lower, upper = self.bounds(configuration, dt)
        gs, hs = [], []
        for limit in self.row_limits:
            c = limit.compute_qp_inequalities(configuration, dt)
            if c.G is None or c.h is None:  # inactive
                continue
            keep = np.isfinite(c.h)
            gs.append(c.G[keep])
            hs.append(c.h[keep])
        g = np.vstack(gs) if gs else np.zeros((0, self.model.nv))
        h = np.concatenate(hs) if hs else np.zeros(0)
        bupper = np.concatenate([upper, h])
        blower = np.concatenate([lower, np.full(len(h), -NO_BOUND)])
        sense = np.zeros(len(bupper), dtype=c_int)
        x, _, exitflag, _ = daqp.solve(hessian, linear, g, bupper, blower, sense)
        if exitflag <= 0:
            raise mink.NoSolutionFound("daqp")
        return x / dt
