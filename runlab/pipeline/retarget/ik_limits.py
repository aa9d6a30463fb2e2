"""Kinematic limits runlab adds to mink's: composable objects the IK stacks with the others."""

from __future__ import annotations

from typing import Any

import mink
import mujoco
import numpy as np
from mink.limits.limit import Constraint, Limit


class StepCollisionAvoidanceLimit(mink.CollisionAvoidanceLimit):
    """mink's collision avoidance with its bound in step units, and only its active rows.

    mink 1.3's QP variable is the step Δq, but this limit's bound is ``gain * (d - d_min) / dt``:
    a velocity. At 50 Hz that lets two geoms close 42 times the gap in one step, so nothing is
    avoided. Here the bound is the intended ``gain * (d - d_min)`` per step. mink also returns a
    row for every pair, those out of range with an infinite bound; here only the pairs within
    the detection distance give rows (the same feasible set, fewer rows to build and solve).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._memo_qpos: np.ndarray | None = None
        self._memo: Constraint | None = None
        self._bodies = self.model.geom_bodyid

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        """The rows at this configuration; asked twice at one configuration (the warm start's
        margin check, then the first solve of the frame), they are computed once."""
        del dt
        qpos = configuration.data.qpos
        if (
            self._memo is not None
            and self._memo_qpos is not None
            and np.array_equal(qpos, self._memo_qpos)
        ):
            return self._memo
        self._memo = self._rows(configuration.data)
        self._memo_qpos = qpos.copy()
        return self._memo

    def _rows(self, data: mujoco.MjData) -> Constraint:
        model, nv = self.model, self.model.nv
        distmax = self.collision_detection_distance
        fromto = self._fromto
        candidates: np.ndarray | range = range(self.max_num_contacts)
        if self.broadphase and self.max_num_contacts >= self.broadphase_min_pairs:
            candidates = self._broadphase_survivors(data)
        dists: list[float] = []
        points: list[np.ndarray] = []
        bodies: list[tuple[int, int]] = []
        for idx in candidates:
            g1, g2 = self.geom_id_pairs[idx]
            dist = mujoco.mj_geomDistance(model, data, g1, g2, distmax, fromto)
            if abs(dist - distmax) >= 1e-12:
                dists.append(dist)
                points.append(fromto.copy())
                bodies.append((self._bodies[g1], self._bodies[g2]))
        if not dists:
            return Constraint(G=np.zeros((0, nv)), h=np.zeros(0))
        # The rows together: per pair only the two point Jacobians are MuJoCo calls (crossed legs
        # or arms at the torso give 50-70 rows, where per-row NumPy work cost 15 µs a row).
        ft = np.array(points)  # (K, 6): the witness point on geom 1, then on geom 2
        jac = np.empty((len(dists), 2, 3, nv))
        for row, (b1, b2) in enumerate(bodies):
            mujoco.mj_jac(model, data, jac[row, 0], None, ft[row, :3], b1)
            mujoco.mj_jac(model, data, jac[row, 1], None, ft[row, 3:], b2)
        normal = ft[:, 3:] - ft[:, :3]
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where(length >= 1e-15, normal / np.maximum(length, 1e-300), [1.0, 0.0, 0.0])
        d = np.asarray(dists)
        sign = np.where(d >= 0, -1.0, 1.0)
        g = sign[:, None] * np.einsum("ki,kin->kn", normal, jac[:, 1] - jac[:, 0])
        d_min = self.minimum_distance_from_collisions
        h = np.where(d > d_min, self.gain * (d - d_min), 0.0) + self.bound_relaxation
        return Constraint(G=g, h=h)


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
        bodies, local = [], []
        for body, points in sole_points.items():
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
            if bid < 0:
                raise ValueError(f"FloorLimit: the model has no body {body!r}")
            pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
            bodies += [bid] * len(pts)
            local.append(pts)
        self.bodies = np.array(bodies)
        self._feet = sorted(set(bodies), key=bodies.index)
        self._local = np.concatenate(local)  # (P, 3) each point in its body's frame
        self._foot_of = np.array([self._feet.index(b) for b in bodies])
        self._jacp = np.empty((len(self._feet), 3, model.nv))
        self._jacr = np.empty((len(self._feet), 3, model.nv))

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        """One body Jacobian per foot: a point's vertical velocity is the body's plus
        ``(w x r)_z = w_x r_y - w_y r_x`` for its offset ``r`` from the body origin."""
        del dt
        data = configuration.data
        rot = data.xmat[self.bodies].reshape(-1, 3, 3)
        offset = np.einsum("pij,pj->pi", rot, self._local)  # world-aligned offsets
        for f, bid in enumerate(self._feet):
            mujoco.mj_jacBody(self.model, data, self._jacp[f], self._jacr[f], bid)
        jp, jr = self._jacp[self._foot_of], self._jacr[self._foot_of]
        jz = jp[:, 2] + offset[:, 1:2] * jr[:, 0] - offset[:, 0:1] * jr[:, 1]
        height = data.xpos[self.bodies, 2] + offset[:, 2] - self.height
        return Constraint(G=-jz, h=height)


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

    def bounds(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The same band as per-DOF step bounds ``(dofs, lower, upper)``; None before a frame."""
        if self.previous is None:
            return None
        moved = configuration.data.qpos[self.qpos_index] - self.previous
        return self.dofs, -(self.max_step + moved), self.max_step - moved

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> Constraint:
        del dt
        if self.previous is None:
            return Constraint()
        moved = configuration.q[self.qpos_index] - self.previous
        return Constraint(
            G=self._g, h=np.concatenate([self.max_step - moved, self.max_step + moved])
        )
