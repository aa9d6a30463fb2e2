"""The lean IK solve against mink's own: the same problem, the same step.

``runlab.pipeline.retarget.ik_qp`` rebuilds what ``mink.solve_ik`` builds with less work; these
tests hold every piece to an independent computation: the stacked frame residuals to mink's
tasks one by one, the variable bounds to the limits' own (G, h) rows, the floor rows to MuJoCo's
point Jacobian, the collision rows to mink's limit, and the step to ``mink.solve_ik``'s at
configurations where the collision, floor and frame-step limits are active.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import pytest

from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.retarget.ik import ClipIK
from runlab.pipeline.retarget.ik_limits import FloorLimit, FrameStepLimit
from runlab.pipeline.retarget.ik_qp import LeanSolver, is_box_limit
from runlab.pipeline.retarget.support import convex_hull, nearest_inside, shrink
from runlab.robot import load_g1


@pytest.fixture(scope="module")
def ik():
    return ClipIK(load_retarget_config(), load_g1())


def _configurations(ik: ClipIK, n: int, noise: float, seed: int = 0) -> list[np.ndarray]:
    g1, rng = ik.g1, np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = g1.default_qpos()
        q[2] = rng.uniform(0.70, 0.80)  # around standing height: soles near the floor
        q[7:] = np.clip(q[7:] + rng.normal(0.0, noise, q.size - 7), g1.lower, g1.upper)
        out.append(q)
    return out


def _perturbed_targets(ik: ClipIK, rng: np.random.Generator) -> None:
    for task in ik.tasks:
        task.set_target_from_configuration(ik.configuration)
        task.set_target(task.transform_target_to_world @ mink.SE3.exp(rng.normal(0, 0.15, 6)))


def test_stacked_frame_tasks_give_the_tasks_own_residuals(ik):
    rng = np.random.default_rng(1)
    for q in _configurations(ik, 20, 0.3):
        ik.configuration.update(q)
        _perturbed_targets(ik, rng)
        ik.tasks[0].set_position_cost(rng.uniform(0.5, 3.0))  # costs are read at every call
        w, e, mu = ik.frames.residual(ik.configuration)
        parts = [t.compute_qp_residual(ik.configuration) for t in ik.tasks]
        np.testing.assert_allclose(w, np.vstack([p[0] for p in parts]), atol=1e-12)
        np.testing.assert_allclose(e, np.concatenate([p[1] for p in parts]), atol=1e-12)
        assert mu == pytest.approx(sum(p[2] for p in parts), rel=1e-12)


def test_variable_bounds_are_the_box_limits_rows(ik):
    """Each box limit's (dofs, lower, upper) against its own (G, h): rows +-1 on one DOF."""
    step = FrameStepLimit(ik.model, np.full(len(ik.g1.joint_names), 3.0), 0.02)
    config_limit, velocity_limit = ik.limits[0], ik.limits[1]
    for q in _configurations(ik, 5, 0.3):
        ik.configuration.update(q)
        step.set_previous(q + np.r_[np.zeros(7), np.full(q.size - 7, 0.01)])
        for limit in (config_limit, velocity_limit, step):
            assert is_box_limit(limit)
            lean = LeanSolver(ik.model, None, [limit], 0.0)
            lower, upper = lean.bounds(ik.configuration, 0.02)
            c = limit.compute_qp_inequalities(ik.configuration, 0.02)
            col = np.abs(c.G).argmax(axis=1)
            sign = c.G[np.arange(len(c.G)), col]
            assert set(np.abs(sign)) == {1.0} and np.count_nonzero(c.G) == len(c.G)
            np.testing.assert_allclose(upper[col[sign > 0]], c.h[sign > 0], atol=1e-15)
            np.testing.assert_allclose(lower[col[sign < 0]], -c.h[sign < 0], atol=1e-15)
            free = np.setdiff1d(np.arange(ik.model.nv), col)
            assert (upper[free] >= 1e29).all() and (lower[free] <= -1e29).all()
    assert not is_box_limit(ik.limits[2]) and not is_box_limit(ik.limits[3])


def test_floor_rows_match_mujocos_point_jacobian(ik):
    floor = next(lim for lim in ik.limits if isinstance(lim, FloorLimit))
    data, model = ik.configuration.data, ik.model
    jacp = np.empty((3, model.nv))
    for q in _configurations(ik, 10, 0.4, seed=2):
        ik.configuration.update(q)
        c = floor.compute_qp_inequalities(ik.configuration, 0.02)
        for row, (bid, local) in enumerate(zip(floor.bodies, floor._local, strict=True)):
            point = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ local
            mujoco.mj_jac(model, data, jacp, None, point, bid)
            np.testing.assert_allclose(c.G[row], -jacp[2], atol=1e-12)
            assert c.h[row] == pytest.approx(point[2], abs=1e-12)


def test_collision_rows_are_minks_active_rows(ik):
    limit = ik.limits[2]
    seen = 0
    for q in _configurations(ik, 60, 0.5, seed=3):
        ik.configuration.update(q)
        ours = limit.compute_qp_inequalities(ik.configuration, 0.02)
        theirs = mink.CollisionAvoidanceLimit.compute_qp_inequalities(limit, ik.configuration, 1.0)
        active = np.isfinite(theirs.h)
        np.testing.assert_allclose(ours.G, theirs.G[active], atol=1e-12)
        np.testing.assert_allclose(ours.h, theirs.h[active], atol=1e-12)
        seen += int(active.sum())
    assert seen > 0  # some configurations bring limbs within the detection distance


def test_lean_step_equals_mink_solve_ik_with_every_limit(ik):
    """The step at configurations where collision, floor and frame-step rows are active, with
    the CoM task and the frame-step band, against ``mink.solve_ik`` on the same objects."""
    cfg = ik.config.section("ik")
    rng = np.random.default_rng(4)
    step = FrameStepLimit(ik.model, np.full(len(ik.g1.joint_names), 2.0), 0.02)
    limits = [*ik.limits, step]
    lean = ik.lean_solver(limits)
    assert lean is not None
    extra = [ik.posture, ik.com]
    worst, active_rows = 0.0, 0
    for q in _configurations(ik, 40, 0.4, seed=5):
        ik.configuration.update(q)
        _perturbed_targets(ik, rng)
        ik.com.set_target(ik.configuration.data.subtree_com[1] + rng.normal(0, 0.03, 3))
        step.set_previous(q)
        ours = lean.solve(ik.configuration, extra, 0.02)
        theirs = mink.solve_ik(ik.configuration, [*ik.tasks, *extra], 0.02, "daqp",
                               damping=cfg["damping"], limits=limits)  # fmt: skip
        worst = max(worst, float(np.abs(ours - theirs).max() * 0.02))
        g = np.vstack([lim.compute_qp_inequalities(ik.configuration, 0.02).G for lim in limits])
        h = np.concatenate([lim.compute_qp_inequalities(ik.configuration, 0.02).h
                            for lim in limits])  # fmt: skip
        active_rows += int(np.sum(np.abs(g @ (theirs * 0.02) - h) < 1e-9))
    assert worst < 1e-9
    assert active_rows > 0  # the comparison covered binding constraints, not a free problem


def test_another_solver_keeps_minks_path():
    config = load_retarget_config(overrides=["ik.solver=osqp"])
    assert ClipIK(config, load_g1()).lean_solver([]) is None


def test_support_hull_and_nearest_point_against_brute_force():
    rng = np.random.default_rng(6)
    for _ in range(300):
        pts = rng.normal(0, 0.1, (int(rng.integers(3, 12)), 2))
        hull = convex_hull(pts)
        # every point on the inner side of every CCW edge
        for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True):
            cross = (b[0] - a[0]) * (pts[:, 1] - a[1]) - (b[1] - a[1]) * (pts[:, 0] - a[0])
            assert (cross >= -1e-12).all()
        small = shrink(hull, 0.5)
        p = rng.normal(0, 0.15, 2)
        q = nearest_inside(p, small)
        edges = np.linspace(0, 1, 2001)[:, None, None]
        dense = (small + edges * (np.roll(small, -1, axis=0) - small)).reshape(-1, 2)
        inside = all(
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0
            for a, b in zip(small, np.roll(small, -1, axis=0), strict=True)
        )
        if inside:
            np.testing.assert_array_equal(q, p)
        else:
            assert np.linalg.norm(p - q) <= np.linalg.norm(dense - p, axis=1).min() + 1e-12
            assert np.linalg.norm(dense - q, axis=1).min() < 1e-3
