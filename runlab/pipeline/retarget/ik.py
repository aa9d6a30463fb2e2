"""Whole-clip inverse kinematics of the G1 with mink.

Frame tasks on the mapped bodies, a posture task toward the default pose, a centre-of-mass task
that keeps the CoM over the support polygon of the feet in contact, configuration and velocity
limits, collision avoidance between the legs and between the arms and the torso; each frame
starts from the previous solution and iterates until the step is below a tolerance.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from runlab.config import ConfigError
from runlab.pipeline.retarget.config import RetargetConfig
from runlab.pipeline.retarget.ik_limits import (
    FloorLimit,
    FrameStepLimit,
    StepCollisionAvoidanceLimit,
)
from runlab.pipeline.retarget.ik_qp import FrameTaskStack, LeanSolver
from runlab.pipeline.retarget.support import convex_hull, nearest_inside, shrink
from runlab.pipeline.retarget.targets import IKTargets
from runlab.robot import G1, match_joints, resolve_model_path


class IKDivergedError(RuntimeError):
    """The solver could not follow the targets (a clip-level failure, recorded with the clip)."""


@dataclass(frozen=True)
class IKResult:
    qpos: np.ndarray  # (T, 36) MuJoCo layout
    iterations: np.ndarray  # (T,) solver iterations per frame
    converged: np.ndarray  # (T,) bool
    solve_seconds: float
    iteration_seconds: float  # mean wall time of one solver iteration
    # (T,) bool: the continuity limit held a joint at its largest change from the previous frame
    step_limited: np.ndarray | None = None


def _geom_names(model: mujoco.MjModel, names: list[str]) -> list[str]:
    for name in names:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) < 0:
            raise ValueError(f"collision pair names unknown geom {name!r} of the IK model")
    return names


class ClipIK:
    """One IK problem per worker: tasks and limits are built once and re-targeted per frame."""

    def __init__(self, config: RetargetConfig, g1: G1):
        self.config = config
        self.g1 = g1
        cfg = config.section("ik")
        self.model = mujoco.MjModel.from_xml_path(str(resolve_model_path(cfg["model_entry"])))
        self.configuration = mink.Configuration(self.model)
        # Bodies with no cost still take part in the scale fit and the metrics, but cost no IK time.
        self.active = [
            i for i, b in enumerate(config.bodies) if b.position_cost or b.orientation_cost
        ]
        self.tasks = [
            mink.FrameTask(b.robot, "body", b.position_cost, b.orientation_cost, lm_damping=1.0)
            for b in (config.bodies[i] for i in self.active)
        ]
        self.frames = FrameTaskStack(self.model, self.tasks)  # evaluated together by the solve
        self.base_costs = np.array([config.bodies[i].position_cost for i in self.active])
        self.posture = mink.PostureTask(self.model, cost=posture_costs(cfg, g1, self.model.nv))
        self.posture.set_target(g1.default_qpos(cfg["posture_pose"]))
        coll = cfg["collision"]
        pairs = [(_geom_names(self.model, a), _geom_names(self.model, b)) for a, b in coll["pairs"]]
        vel = {n: v * cfg["velocity_limit_scale"] for n, v in zip(g1.joint_names, g1.velocity_limit,
                                                                 strict=True)}  # fmt: skip
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, vel),
            StepCollisionAvoidanceLimit(
                self.model,
                pairs,
                gain=coll["gain"],
                minimum_distance_from_collisions=coll["minimum_distance"],
                collision_detection_distance=coll["detection_distance"],
            ),
            FloorLimit(
                self.model,
                {
                    g1.key_bodies[f"{side}_ankle"]: g1.sole_points[side]
                    for side in ("left", "right")
                },
            ),
        ]
        self.feet = {
            b.foot: i for i, b in enumerate(config.bodies[j] for j in self.active) if b.foot
        }
        com = cfg.get("com", {"cost": 0.0})
        self.com_cost = float(com.get("cost", 0.0))
        self.com_shrink = float(com.get("support_shrink", 0.5))
        if self.com_cost < 0 or not 0.0 <= self.com_shrink <= 1.0:
            raise ConfigError(
                f"[ik.com] cost must be >= 0 and support_shrink in [0, 1], got {com!r}"
            )
        self.com = mink.ComTask(cost=[self.com_cost, self.com_cost, 0.0])
        for key in ("frame_velocity_scale", "frame_step_max_rad"):
            if not float(cfg[key]) > 0:
                raise ConfigError(f"[ik] {key} must be > 0 (it bounds each joint's change per "
                                  f"frame), got {cfg[key]!r}")  # fmt: skip
        self.arm_cost = float(cfg.get("arm_branch_cost", 0.0))
        if self.arm_cost < 0 or not 0 < float(cfg.get("arm_branch_min_elevation_deg", 70)) < 180:
            raise ConfigError("[ik] arm_branch_cost must be >= 0 (0: off) and "
                              "arm_branch_min_elevation_deg in (0, 180)")  # fmt: skip
        self.arm_tables = {}
        if self.arm_cost > 0:
            from runlab.pipeline.retarget.arm_branch import arm_table

            self.arm_tables = {side: arm_table(g1, side) for side in ("left", "right")}
            cost = np.zeros(self.model.nv)
            base = self.model.nv - len(g1.joint_names)
            for t in self.arm_tables.values():
                cost[[base + t.pitch_joint, base + t.roll_joint]] = self.arm_cost
            self.arm_posture = mink.PostureTask(self.model, cost=cost)
        self.sole = {
            side: (
                mujoco.mj_name2id(
                    self.model, mujoco.mjtObj.mjOBJ_BODY, g1.key_bodies[f"{side}_ankle"]
                ),
                np.asarray(g1.sole_points[side], dtype=np.float64),
            )
            for side in ("left", "right")
        }

    def support_points(self, contact: np.ndarray) -> np.ndarray:
        """World xy of the sole points of the feet in ``contact`` (left, right) now, (K, 2)."""
        data = self.configuration.data
        pts = [
            data.xpos[bid] + points @ data.xmat[bid].reshape(3, 3).T
            for (bid, points), down in zip(self.sole.values(), contact, strict=True)
            if down
        ]
        return np.concatenate(pts)[:, :2] if pts else np.zeros((0, 2))

    def _com_target(self, contact: np.ndarray) -> bool:
        """Aim the CoM task at the nearest point of the shrunk support polygon of both feet;
        False outside double support or when the task is off. Only double support: in single
        support and flight a walking or running CoM is ahead of or behind the stance foot by
        design (up to 27 cm at touchdown in the running fixtures), which a static criterion
        would flatten out of the gait."""
        if self.com_cost == 0.0 or not contact.all():
            return False
        hull = shrink(convex_hull(self.support_points(contact)), self.com_shrink)
        com = self.configuration.data.subtree_com[1].copy()
        com[:2] = nearest_inside(com[:2], hull)
        self.com.set_target(com)
        return True

    def _arm_frame_target(self, plan: tuple[np.ndarray, np.ndarray] | None, t: int) -> bool:
        """Point the arm posture task at frame t's planned shoulders; False when no arm is
        raised then (ordinary arm swing is left to the position tasks and collision limits)."""
        if plan is None or not plan[1][t].any():
            return False
        target = plan[0][t].copy()
        for side, table in enumerate(self.arm_tables.values()):
            if not plan[1][t, side]:  # this arm hangs: hold it where it is
                idx = [7 + table.pitch_joint, 7 + table.roll_joint]
                target[idx] = self.configuration.q[idx]
        self.arm_posture.set_target(target)
        return True

    def _arm_targets(self, targets: IKTargets) -> tuple[np.ndarray, np.ndarray] | None:
        if not self.arm_tables:
            return None
        from runlab.pipeline.retarget.arm_branch import shoulder_targets

        cfg = self.config.section("ik")
        return shoulder_targets(
            self.arm_tables, targets, self.g1.default_qpos(),
            float(cfg.get("arm_branch_move_cost", 0.02)),
            float(cfg.get("arm_branch_min_elevation_deg", 70.0)),
        )  # fmt: skip

    def lean_solver(self, limits: list) -> LeanSolver | None:
        """The solve the frames use: mink's problem with these limits, assembled lean
        (``ik_qp``), when the [ik] solver is DAQP; None for another solver (``mink.solve_ik``)."""
        if self.config.section("ik")["solver"] != "daqp":
            return None
        return LeanSolver(self.model, self.frames, limits, self.config.section("ik")["damping"])

    def _too_close(self) -> bool:
        bound = self.limits[2].compute_qp_inequalities(self.configuration, 1.0).h
        return bool(bound is not None and np.any(bound <= 0.0))

    def _initial_qpos(self, targets: IKTargets) -> np.ndarray:
        q = self.g1.default_qpos(self.config.section("ik")["posture_pose"])
        q[:3] = targets.position[0, 0]
        yaw = np.arctan2(targets.rotation[0, 0, 1, 0], targets.rotation[0, 0, 0, 0])
        q[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        return q

    def solve(self, targets: IKTargets, fps: float) -> IKResult:
        cfg = self.config.section("ik")
        n, k = targets.position.shape[:2]
        quats = Rotation.from_matrix(targets.rotation.reshape(-1, 3, 3)).as_quat(scalar_first=True)
        poses = np.concatenate([quats.reshape(n, k, 4), targets.position], axis=-1)
        dt = 1.0 / fps
        tasks = [*self.tasks, self.posture]
        arm_plan = self._arm_targets(targets)
        # The continuity limit: a joint's change between stored frames, whatever the iterations.
        frame_speed = np.minimum(
            self.g1.velocity_limit * cfg["frame_velocity_scale"], cfg["frame_step_max_rad"] / dt
        )
        step = FrameStepLimit(self.model, frame_speed, dt)
        limits = [*self.limits, step]
        lean = self.lean_solver(limits)
        self.configuration.update(self._initial_qpos(targets))
        qpos = np.empty((n, self.model.nq))
        velocity = np.zeros(self.model.nv)
        iterations = np.zeros(n, dtype=np.int32)
        converged = np.zeros(n, dtype=bool)
        iter_time = 0.0
        boosts = [0.0, 0.0]  # the feet's position-cost factors in force (0: not set yet)
        start = time.perf_counter()
        for t in range(n):
            for task, i in zip(self.tasks, self.active, strict=True):
                # a fresh SE3 over this frame's row of ``poses`` (never written): set_target's
                # defensive copy would be one more per task and frame
                task.transform_target_to_world = mink.SE3(wxyz_xyz=poses[t, i])
            arm_task = self._arm_frame_target(arm_plan, t)
            for s, side in enumerate(("left", "right")):
                boost = 2.0 if targets.contacts[t, s] else 1.0
                if boost != boosts[s]:  # the stance foot's position cost, set when it changes
                    boosts[s] = boost
                    self.tasks[self.feet[side]].set_position_cost(
                        self.base_costs[self.feet[side]] * boost
                    )
            if t > 0 and cfg.get("extrapolate_warm_start", True):
                # Warm start: the previous solution moved on by the previous frame's velocity.
                q_guess = self.configuration.integrate(velocity, dt)
                q_guess[7:] = np.clip(q_guess[7:], self.g1.lower, self.g1.upper)
                self.configuration.update(step.band(q_guess))
                if self._too_close():  # never start a frame inside the collision margin
                    self.configuration.update(qpos[t - 1])
            step.set_previous(qpos[t - 1] if t > 0 else None)
            if t > 0:
                banded = step.band(self.configuration.q)
                if not np.array_equal(banded, self.configuration.data.qpos):
                    self.configuration.update(banded)
            budget = cfg["max_iterations"] * (5 if t == 0 else 1)
            for it in range(budget):
                tic = time.perf_counter()
                extra: list[mink.Task] = [self.com] if self._com_target(targets.contacts[t]) else []
                if arm_task:
                    extra.append(self.arm_posture)
                try:
                    if lean is not None:
                        v = lean.solve(self.configuration, [self.posture, *extra], dt)
                    else:  # another QP solver: mink's own assembly, through qpsolvers
                        v = mink.solve_ik(self.configuration, [*tasks, *extra], dt, cfg["solver"],
                                          damping=cfg["damping"], limits=limits)  # fmt: skip
                except mink.NoSolutionFound as exc:
                    raise IKDivergedError(f"frame {t}: QP infeasible ({exc})") from exc
                self.configuration.integrate_inplace(v, dt)
                iter_time += time.perf_counter() - tic
                iterations[t] = it + 1
                if np.abs(v[6:]).max() * dt < cfg["step_tolerance"]:
                    converged[t] = True
                    break
            qpos[t] = self.configuration.q
            if t > 0:
                velocity = _tangent_velocity(self.model, qpos[t - 1], qpos[t], dt)
        solve = time.perf_counter() - start
        if not np.all(np.isfinite(qpos)):
            raise IKDivergedError("non-finite joint angles")
        moved = np.abs(np.diff(qpos[:, step.qpos_index], axis=0))
        limited = np.concatenate([[False], (moved >= 0.99 * step.max_step).any(axis=1)])
        return IKResult(qpos, iterations, converged, solve, iter_time / max(iterations.sum(), 1),
                        limited)  # fmt: skip


def check_ik_config(config: RetargetConfig, g1: G1 | None = None) -> None:
    """Build the IK once: a bad [ik] setting (a posture pattern, a collision geom, a solver
    option) then fails before the batch with one ConfigError, not once in every clip's worker."""
    from runlab.robot import load_g1

    ClipIK(config, g1 or load_g1())


def posture_costs(ik: dict, g1: G1, nv: int) -> np.ndarray:
    """Per-DOF posture cost: ``posture_cost`` everywhere, ``posture_joint_costs`` where a joint
    pattern names a joint. Joints the targets barely determine (the wrists, under a light hand
    orientation task) otherwise drift in the null space and jump when a collision limit engages."""
    cost = np.full(nv, float(ik["posture_cost"]))
    base = nv - len(g1.joint_names)  # the floating base's tangent DOFs come first
    per_joint = ik.get("posture_joint_costs", {})
    if not isinstance(per_joint, dict):
        raise ConfigError(f"[ik] posture_joint_costs must be a table of joint pattern -> cost, "
                          f"got {per_joint!r}")  # fmt: skip
    for pattern, value in per_joint.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise ConfigError(f"[ik.posture_joint_costs] {pattern!r}: cost must be a number >= 0, "
                              f"got {value!r}")  # fmt: skip
        try:
            joints = match_joints(g1.joint_names, [pattern])
        except ConfigError as exc:
            raise ConfigError(f"[ik.posture_joint_costs] {exc}") from None
        cost[base + joints] = float(value)
    return cost


def _tangent_velocity(model: mujoco.MjModel, q0: np.ndarray, q1: np.ndarray, dt: float):
    v = np.empty(model.nv)
    mujoco.mj_differentiatePos(model, v, dt, q0, q1)
    return v
