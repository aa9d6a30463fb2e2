"""Logging a :class:`RobotGeometry`: shapes once (static), poses per frame in columns.

Entity layout under a root path ``R``: ``R/<body>/<shape>`` holds one geom's shape, static.
One robot moves by a ``Transform3D`` per frame on each ``R/<body>``; many robots sharing one set
of shapes (a command grid) move by ``InstancePoses3D`` per frame on each ``R/<body>/<shape>``,
which Rerun draws once per pose, so shapes are never repeated per robot.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from runlab.review.robot_model import GeomShape, RobotGeometry
from runlab.review.timeline import Timeline

RGBA = tuple[int, int, int, int]


def xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo's w x y z quaternions in Rerun's x y z w order."""
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _rgba8(shape: GeomShape, override: RGBA | None) -> np.ndarray:
    if override is not None:
        return np.asarray(override, dtype=np.uint8)
    return np.clip(np.round(shape.rgba * 255), 0, 255).astype(np.uint8)


def shape_archetype(shape: GeomShape, rgba: RGBA | None = None) -> rr.AsComponents:
    """The Rerun archetype of one geom, placed in its body's frame."""
    color = _rgba8(shape, rgba)
    quat = [xyzw(shape.quat)]
    if shape.kind == "mesh":
        if shape.vertices is None:
            raise ValueError(f"mesh geom {shape.name!r} has no vertices")
        return rr.Mesh3D(
            vertex_positions=shape.vertices,
            triangle_indices=shape.faces,
            vertex_normals=shape.normals,
            albedo_factor=color,
        )
    r, h = float(shape.size[0]), float(shape.size[1])
    if shape.kind in ("sphere", "ellipsoid"):
        half = [r, r, r] if shape.kind == "sphere" else shape.size
        return rr.Ellipsoids3D(
            half_sizes=[half],
            centers=[shape.pos],
            quaternions=quat,
            colors=[color],
            fill_mode="solid",
        )
    if shape.kind == "capsule":
        # Rerun's capsule starts at its translation and runs along +z; MuJoCo's is centred.
        start = shape.pos - shape.rotation @ np.array([0.0, 0.0, h])
        return rr.Capsules3D(
            lengths=[2 * h], radii=[r], translations=[start], quaternions=quat, colors=[color]
        )
    if shape.kind == "cylinder":
        return rr.Cylinders3D(
            lengths=[2 * h],
            radii=[r],
            centers=[shape.pos],
            quaternions=quat,
            colors=[color],
            fill_mode="solid",
        )
    if shape.kind == "box":
        return rr.Boxes3D(
            half_sizes=[shape.size],
            centers=[shape.pos],
            quaternions=quat,
            colors=[color],
            fill_mode="solid",
        )
    raise ValueError(f"geom {shape.name}: cannot draw a {shape.kind!r}")


def shape_paths(root: str, geometry: RobotGeometry) -> list[str]:
    return [f"{root}/{s.body}/{s.name}" for s in geometry.geoms]


def log_robot(
    rec: rr.RecordingStream, root: str, geometry: RobotGeometry, rgba: RGBA | None = None
) -> None:
    """Every shape once, as static data (``rgba`` recolours the whole robot)."""
    for shape, path in zip(geometry.geoms, shape_paths(root, geometry), strict=True):
        rec.log(path, shape_archetype(shape, rgba), static=True)


def _check(geometry: RobotGeometry, timeline: Timeline, pos: np.ndarray, quat: np.ndarray) -> None:
    n_bodies = len(geometry.body_names)
    if pos.shape[0] != len(timeline) or pos.shape[-2:] != (n_bodies, 3):
        raise ValueError(
            f"body positions {pos.shape} do not match {len(timeline)} frames x {n_bodies} bodies"
        )
    if quat.shape[:-1] != pos.shape[:-1] or quat.shape[-1] != 4:
        raise ValueError(f"body quaternions {quat.shape} do not match positions {pos.shape}")


def send_body_poses(
    rec: rr.RecordingStream,
    root: str,
    geometry: RobotGeometry,
    timeline: Timeline,
    pos: np.ndarray,
    quat_wxyz: np.ndarray,
) -> None:
    """One robot: a ``Transform3D`` column per body, (T, B, 3) positions and (T, B, 4) w x y z."""
    _check(geometry, timeline, pos, quat_wxyz)
    index = timeline.columns()
    for b, body in enumerate(geometry.body_names):
        rec.send_columns(
            f"{root}/{body}",
            indexes=index,
            columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=xyzw(quat_wxyz[:, b])),
        )


def send_instance_poses(
    rec: rr.RecordingStream,
    root: str,
    geometry: RobotGeometry,
    timeline: Timeline,
    pos: np.ndarray,
    quat_wxyz: np.ndarray,
) -> None:
    """K robots sharing one set of shapes: (T, K, B, 3) positions and (T, K, B, 4) w x y z; each
    shape entity gets its body's K poses per frame."""
    _check(geometry, timeline, pos, quat_wxyz)
    n, k = pos.shape[:2]
    body_index = {name: i for i, name in enumerate(geometry.body_names)}
    index = timeline.columns()
    for shape, path in zip(geometry.geoms, shape_paths(root, geometry), strict=True):
        b = body_index[shape.body]
        columns = rr.InstancePoses3D.columns(
            translations=pos[:, :, b].reshape(n * k, 3),
            quaternions=xyzw(quat_wxyz[:, :, b]).reshape(n * k, 4),
        ).partition([k] * n)
        rec.send_columns(path, indexes=index, columns=columns)
