"""Review building blocks without a store: the G1 geometry from the compiled model, primitive
shapes, the rollout and CMG views from arrays, the sweep helpers, config and stage wiring."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from runlab.review import blueprint as bp
from runlab.review.cmg_sweep import (
    CMGSweep,
    MotionLane,
    anchored,
    data_windows,
    grid_commands,
    integrate_root,
    ramp_commands,
)
from runlab.review.cmg_view import record_cmg
from runlab.review.config import load_review_config
from runlab.review.recording import rrd_recording
from runlab.review.robot_log import log_robot, send_body_poses
from runlab.review.robot_model import body_poses, geometry_from_config, robot_geometry
from runlab.review.rollout_view import PolicyRollout, record_rollout
from runlab.review.timeline import Timeline
from runlab.review.verify import rrd_blueprint_count, rrd_contents, verify_rrd
from runlab.robot import load_g1

CONFIG = load_review_config()


@pytest.fixture(scope="module")
def g1():
    return load_g1()


@pytest.fixture(scope="module")
def geometry(g1):
    return geometry_from_config(g1.mj_model, CONFIG)


def _random_qpos(g1, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = np.tile(g1.default_qpos(), (n, 1))
    q[:, :3] += rng.normal(0, 0.3, (n, 3))
    quat = rng.normal(size=(n, 4))
    q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 7:] = rng.uniform(g1.lower, g1.upper, (n, 29))
    return q


def test_geometry_is_the_compiled_model_placed_by_body_poses(g1, geometry):
    model = g1.mj_model
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == 2]
    meshes = [s for s in geometry.geoms if s.kind == "mesh"]
    assert len(meshes) == len(visual) == 35  # collision meshes repeat the visual ones: drawn once
    assert {s.kind for s in geometry.geoms} >= {"mesh", "sphere", "cylinder"}
    assert geometry.n_vertices == sum(int(model.mesh_vertnum[model.geom_dataid[g]]) for g in visual)
    assert geometry.body_names[0] == "pelvis" and len(geometry.body_names) == model.nbody - 1
    # Shapes baked into body frames, moved by the body's pose, land where MuJoCo puts the geom.
    qpos = _random_qpos(g1, 1)
    pos, quat = body_poses(model, qpos)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos[0]
    mujoco.mj_kinematics(model, data)
    for shape in meshes[::7]:
        g = int(shape.name[1:4])
        b = geometry.body_names.index(shape.body)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, quat[0, b])
        world = shape.vertices @ rot.reshape(3, 3).T + pos[0, b]
        mesh = int(model.geom_dataid[g])
        va, vn = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        expect = model.mesh_vert[va : va + vn] @ data.geom_xmat[g].reshape(3, 3).T
        np.testing.assert_allclose(world, expect + data.geom_xpos[g], atol=1e-5)
    assert all(np.allclose(np.linalg.norm(s.normals, axis=1), 1, atol=1e-4) for s in meshes)


def test_every_primitive_kind_is_drawn_and_the_capsule_is_centred(tmp_path):
    xml = """<mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/></asset>
      <worldbody><body name="b"><freejoint/>
        <geom type="sphere" size="0.1"/><geom type="capsule" size="0.05 0.2" pos="1 0 0"/>
        <geom type="box" size="0.1 0.2 0.3"/><geom type="cylinder" size="0.1 0.3"/>
        <geom type="ellipsoid" size="0.1 0.2 0.3"/><geom type="mesh" mesh="tet"/>
        <geom type="sphere" size="0.1" group="4"/>
      </body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    geo = robot_geometry(model, groups=(0,))
    assert [s.kind for s in geo.geoms] == [
        "sphere", "capsule", "box", "cylinder", "ellipsoid", "mesh"
    ]  # fmt: skip
    path = tmp_path / "shapes.rrd"
    with rrd_recording(path, "test", "shapes") as rec:
        log_robot(rec, "world/r", geo)
        tl = Timeline.at_rate(3, 50.0)
        send_body_poses(rec, "world/r", geo, tl, *body_poses(model, np.tile(model.qpos0, (3, 1))))
    verify_rrd(path)
    contents = rrd_contents(path)
    components = set().union(*(c.components for c in contents.values()))
    for archetype in ("Ellipsoids3D", "Capsules3D", "Boxes3D", "Cylinders3D", "Mesh3D"):
        assert f"{archetype}:quaternions" in components or archetype == "Mesh3D"
    assert contents["/world/r/b"].rows == 3 and not contents["/world/r/b"].static
    capsule = next(c for p, c in contents.items() if "capsule" in p)
    assert capsule.static and capsule.rows == 0
    from rerun.chunk import RrdReader

    for chunk in RrdReader(path).stream():
        if "capsule" in chunk.entity_path:
            start = chunk.to_record_batch().column("Capsules3D:translations").to_pylist()[0][0]
            np.testing.assert_allclose(start, [1.0, 0.0, -0.2], atol=1e-6)  # centre 1 0 0, h 0.2


def test_rollout_view_from_arrays(tmp_path, g1, geometry):
    n = 20
    q = np.tile(g1.default_qpos(), (n, 1))
    q[:, 0] = np.linspace(0, 0.5, n)
    ref = q[:, 7:] + 0.05
    roll = PolicyRollout(
        "ep0", 50.0, q, ref, np.tile([1.0, 0, 0], (n, 1)), np.tile([0.9, 0.05, 0], (n, 1)),
        {"tracking": np.linspace(0, 1, n), "energy": -np.ones(n)}, {"policy": "synthetic"},
    )  # fmt: skip
    out = record_rollout(tmp_path / "roll.rrd", roll, geometry, g1, CONFIG)
    verify_rrd(out["path"])
    contents = rrd_contents(out["path"])
    for path in (f"/{bp.ROLLOUT_ROBOT}/pelvis", f"/{bp.ROLLOUT_GHOST}/pelvis"):
        assert contents[path].rows == n
    assert {f"/{bp.VELOCITY}/{a}" for a in ("vx", "vy", "wz")} <= set(contents)
    assert {f"/{bp.REWARDS}/tracking", f"/{bp.REWARDS}/energy", f"/{bp.ROLLOUT_INFO}"} <= set(
        contents
    )


def test_cmg_view_from_arrays_instances_one_shape_set_per_robot_set(tmp_path, g1, geometry):
    rng = np.random.default_rng(0)
    stand = g1.default_qpos()[7:]
    ramp_cmd = ramp_commands(2.5, 1.0, 50.0)
    ramp = MotionLane("ramp", stand + rng.normal(0, 0.02, (len(ramp_cmd), 29)), ramp_cmd)
    grid = [MotionLane(f"vx {v}", np.tile(stand, (15, 1)), np.tile([v, 0, 0], (15, 1)))
            for v in (0.0, 1.0, 2.0)]  # fmt: skip
    root = np.column_stack([np.linspace(0, 0.3, 15), np.zeros(15), np.full(15, 0.76)])
    data = [None, MotionLane("data", np.tile(stand, (15, 1)), np.tile([1.0, 0, 0], (15, 1)),
                             root, np.tile([1.0, 0, 0, 0], (15, 1))), None]  # fmt: skip
    sweep = CMGSweep(50.0, ramp, tuple(grid), tuple(data), {"source": "synthetic arrays"})
    out = record_cmg(tmp_path / "cmg.rrd", sweep, geometry, g1, CONFIG)
    assert out["grid_lanes"] == 3 and out["data_lanes"] == 1
    verify_rrd(out["path"])
    assert rrd_blueprint_count(out["path"]) == 1
    contents = rrd_contents(out["path"])
    assert contents[f"/{bp.RAMP_ROBOT}/pelvis"].rows == len(ramp_cmd)
    from rerun.chunk import RrdReader

    sizes = {}
    for chunk in RrdReader(out["path"]).stream():
        batch = chunk.to_record_batch()
        if "InstancePoses3D:translations" in batch.schema.names:
            lens = {len(r) for r in batch.column("InstancePoses3D:translations").to_pylist()}
            sizes.setdefault(chunk.entity_path.split("/")[3], set()).update(lens)
    assert sizes == {"generated": {3}, "data": {1}}  # K poses per frame, shapes logged once
    shapes = [p for p in contents if p.startswith(f"/{bp.GRID_GENERATED}/pelvis/")]
    assert shapes and all(contents[p].static for p in shapes)
    assert f"/{bp.GRID_LABELS}" in contents and f"/{bp.RAMP_JOINTS}" in contents


def test_sweep_helpers():
    cmd = ramp_commands(2.5, 2.0, 50.0)
    assert cmd[0, 0] == 0 and cmd[-1, 0] == 0 and np.isclose(cmd[:, 0].max(), 2.5, atol=0.03)
    assert grid_commands(CONFIG).shape == (len(CONFIG.section("cmg")["grid_vx"]), 3)
    # Integrating a quarter turn at 1 m/s: heading ends at +90 degrees, path bends left.
    n = 200
    turn = np.tile([1.0, 0.0, np.pi / 2 / (n / 50.0)], (n, 1))
    pos, quat = integrate_root(turn, 50.0, 0.76)
    assert pos[-1, 1] > 0.5 and np.isclose(2 * np.arctan2(quat[-1, 3], quat[-1, 0]), np.pi / 2,
                                            atol=0.02)  # fmt: skip
    # Anchoring removes the start position and heading.
    yaw = 0.7
    q0 = np.tile([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], (3, 1))
    p0 = np.array([[5.0, 2.0, 0.8], [5.0 + np.cos(yaw), 2.0 + np.sin(yaw), 0.8], [5, 2, 0.8]])
    p, q = anchored(p0, q0)
    np.testing.assert_allclose(p[1], [1.0, 0.0, 0.8], atol=1e-9)
    np.testing.assert_allclose(q[0], [1, 0, 0, 0], atol=1e-9)
    # Data windows: the window whose mean command is nearest, only within tolerance.
    clip = {"command": np.column_stack([np.linspace(0, 2, 100), np.zeros((100, 2))]),
            "root_pos": np.zeros((100, 3)), "root_quat": np.tile([1.0, 0, 0, 0], (100, 1)),
            "joint_pos": np.zeros((100, 29))}  # fmt: skip
    picks = data_windows(["c"], [clip], np.array([[1.0, 0, 0], [3.0, 0, 0]]), 20, [0.1, 0.1, 0.1])
    assert picks[1] is None
    assert abs(picks[0].command[:, 0].mean() - 1.0) < 0.1 and picks[0].n_frames == 20


def test_config_and_stage_wiring():
    from runlab.config import ConfigError
    from runlab.stage_registry import get_stage

    assert load_review_config(["clips.count=7"]).section("clips")["count"] == 7
    with pytest.raises(ConfigError, match="no key"):
        load_review_config(["clips.cont=7"])
    stage = get_stage("review")
    flags = {o.flag for o in stage.options}
    assert {"--json", "--store-version", "--clip", "--spawn", "--serve", "--out"} <= flags
    import importlib.util

    from runlab.paths import REPO_ROOT

    spec = importlib.util.spec_from_file_location("workflow", REPO_ROOT / "workflow.py")
    workflow = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(workflow)
    args = workflow._parser().parse_args(["review", "--clip", "a", "--clip", "b", "--spawn"])
    assert args.clip == ["a", "b"] and args.spawn and not args.serve
