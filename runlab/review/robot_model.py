"""The G1 as drawn in Rerun, taken from the compiled MuJoCo model itself.

Every geom's shape comes from the ``MjModel`` arrays (``mesh_vert`` / ``mesh_face`` for meshes,
``geom_size`` for primitives), never from re-reading mesh files, so the picture is exactly the
model the simulator steps. Shapes are expressed in their body's frame (the geom's offset baked
in), so one pose per body places them, whether one robot is drawn or many instances of it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from runlab.review.config import ReviewConfig

_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


class RobotGeometryError(ValueError):
    """The model has no drawable geoms for the requested groups."""


@dataclass(frozen=True)
class GeomShape:
    """One geom in its body's frame. ``size`` is MuJoCo's (radius, half-length, ...)."""

    name: str  # unique, entity-path safe
    body: str
    kind: str  # mesh | sphere | ellipsoid | capsule | cylinder | box
    pos: np.ndarray  # (3,) geom origin in the body frame
    quat: np.ndarray  # (4,) w x y z, geom orientation in the body frame
    size: np.ndarray  # (3,)
    rgba: np.ndarray  # (4,) 0..1
    vertices: np.ndarray | None = None  # (V, 3) float32, body frame
    normals: np.ndarray | None = None  # (V, 3) float32, body frame
    faces: np.ndarray | None = None  # (F, 3) uint32

    @property
    def rotation(self) -> np.ndarray:
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, self.quat)
        return mat.reshape(3, 3)


@dataclass(frozen=True)
class RobotGeometry:
    body_names: tuple[str, ...]  # every body but the world, in model order
    geoms: tuple[GeomShape, ...]

    @property
    def n_vertices(self) -> int:
        return sum(0 if g.vertices is None else len(g.vertices) for g in self.geoms)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (unit length; zero-area fans get +z)."""
    v = vertices.astype(np.float64)
    tri = v[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, faces[:, k], face_n)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    out = np.where(norm > 1e-12, out / np.maximum(norm, 1e-12), [0.0, 0.0, 1.0])
    return out.astype(np.float32)


def _rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = int(model.geom_matid[g])
    return np.array(model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g], dtype=np.float64)


def _mesh_arrays(model: mujoco.MjModel, mesh: int) -> tuple[np.ndarray, np.ndarray]:
    va, vn = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
    fa, fn = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
    return model.mesh_vert[va : va + vn].copy(), model.mesh_face[fa : fa + fn].astype(np.uint32)


def robot_geometry(
    model: mujoco.MjModel,
    groups: tuple[int, ...] = (2, 3),
    skip_duplicate_meshes: bool = True,
    normals: bool = True,
) -> RobotGeometry:
    """The drawable geoms of ``model`` in the given MJCF groups (planes and height fields are not
    part of a robot and are skipped)."""
    bodies = tuple(
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"
        for b in range(1, model.nbody)
    )
    shapes: list[GeomShape] = []
    drawn: set[tuple[int, int]] = set()
    for g in range(model.ngeom):
        kind = _KINDS.get(int(model.geom_type[g]))
        body_id = int(model.geom_bodyid[g])
        if kind is None or body_id == 0 or int(model.geom_group[g]) not in groups:
            continue
        pos = model.geom_pos[g].astype(np.float64)
        quat = model.geom_quat[g].astype(np.float64)
        label = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        shape = GeomShape(
            name="",
            body=bodies[body_id - 1],
            kind=kind,
            pos=pos,
            quat=quat,
            size=model.geom_size[g].astype(np.float64),
            rgba=_rgba(model, g),
        )
        if kind == "mesh":
            mesh = int(model.geom_dataid[g])
            if skip_duplicate_meshes and (body_id, mesh) in drawn:
                continue
            drawn.add((body_id, mesh))
            label = label or mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MESH, mesh)
            local, faces = _mesh_arrays(model, mesh)
            rot = shape.rotation
            verts = (local.astype(np.float64) @ rot.T + pos).astype(np.float32)
            shape = replace(
                shape,
                vertices=verts,
                faces=faces,
                normals=vertex_normals(verts, faces) if normals else None,
            )
        shapes.append(replace(shape, name=f"g{g:03d}_{_safe(label or kind)}"))
    if not shapes:
        raise RobotGeometryError(f"no drawable geoms in groups {list(groups)}")
    return RobotGeometry(bodies, tuple(shapes))


def geometry_from_config(model: mujoco.MjModel, config: ReviewConfig) -> RobotGeometry:
    cfg = config.section("robot")
    return robot_geometry(
        model,
        tuple(int(g) for g in cfg["groups"]),
        bool(cfg["skip_duplicate_meshes"]),
        bool(cfg["vertex_normals"]),
    )


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name)


def body_poses(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position (T, B, 3) and orientation (T, B, 4, w x y z) of every non-world body for
    each configuration in ``qpos`` (T, nq), by MuJoCo's own forward kinematics."""
    qpos = np.asarray(qpos, dtype=np.float64)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise ValueError(f"qpos must be (T, {model.nq}), got {qpos.shape}")
    data = mujoco.MjData(model)
    pos = np.empty((qpos.shape[0], model.nbody - 1, 3))
    quat = np.empty((qpos.shape[0], model.nbody - 1, 4))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[t] = data.xpos[1:]
        quat[t] = data.xquat[1:]
    return pos, quat
