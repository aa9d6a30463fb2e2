"""runlab's own SMPL-H / SMPL-X model files, so every stage runs without the licensed models.

The files have the layout and keys of the official ones and load through smplx's normal loader
(``smplx.create(folder, model_type=..., gender=..., ext='npz')``). Their body is a crude surface:
one closed ellipsoid-like shell per body part around runlab's synthetic skeleton
(``assets/body/synthetic_skeleton.toml``), with a flat sole on the floor and the top of the head at
the skeleton's stature. What matters exactly is the skeleton:

- each joint is the mean of a small centrally symmetric shell of vertices centred on it, and
  ``J_regressor`` is that mean, so ``J_regressor @ v_template`` is the toml skeleton;
- a vertex follows the shape displacement of its place on the skeleton (joint displacements
  interpolated along its bone, plus the whole-body scaling of global shape directions), so
  ``J_regressor @ (v_template + shapedirs @ beta) == skeleton.synthetic_rest_joints(beta)``.

Genders are the neutral body with a fixed shape vector baked into ``v_template``
(``gender_betas``): their rest joints are ``synthetic_rest_joints(gender_betas(g) + beta)``.

smplx 0.1.28 quirks the files respect: it reads at most 10 betas from a model with fewer than 300
shape columns and takes SMPL-X expression directions from columns 300.. only when there are 400 or
more (else from 10..20), so by default ``shapedirs`` is zero-padded to 300 (SMPL-H) or 300 + 100
(SMPL-X) columns; its vertex-joint selector reads fixed vertex ids (nose, eyes, ears, finger tips,
toes, heels), so the files have the official vertex counts and those ids are placed at those spots.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull
from smplx.vertex_ids import vertex_ids as SMPLX_VERTEX_IDS

from runlab.config import load_toml
from runlab.pipeline.sources import skeleton
from runlab.pipeline.sources.skeleton import ModelType

SYNTHETIC_VERSION = 1  # bump when the generated geometry changes, so old files are rewritten
GENDERS = ("neutral", "male", "female")
NUM_VERTICES: dict[str, int] = {"smplh": 6890, "smplx": 10475}
SHAPE_SPACE_DIM = 300  # smplx's SMPL.SHAPE_SPACE_DIM
EXPRESSION_SPACE_DIM = 100  # smplx's SMPLX.EXPRESSION_SPACE_DIM
NUM_EXPRESSIONS = 10  # expression directions that actually move the face
NUM_HAND_POSE = 45

# Shape vectors baked into each gender's template, by shape-direction name from the toml.
_GENDER_SHAPES: dict[str, dict[str, float]] = {
    "neutral": {},
    "male": {"stature": 0.6, "shoulder_width": 0.8, "hip_width": -0.3},
    "female": {"stature": -0.6, "shoulder_width": -0.4, "hip_width": 1.0},
}


def model_filename(model_type: ModelType, gender: str) -> str:
    return f"{model_type.upper()}_{gender.upper()}.npz"


def _shape_config() -> list[dict]:
    return load_toml("body/synthetic_skeleton.toml")["shape"]


def gender_betas(gender: str, num_betas: int) -> np.ndarray:
    """The shape vector (num_betas,) baked into a gender's synthetic template."""
    if gender not in _GENDER_SHAPES:
        raise ValueError(f"unknown gender {gender!r} (expected one of {', '.join(GENDERS)})")
    names = [s["name"] for s in _shape_config()]
    betas = np.zeros(num_betas)
    for name, value in _GENDER_SHAPES[gender].items():
        k = names.index(name)
        if k < num_betas:
            betas[k] = value
    return betas


def synthetic_template_joints(
    model_type: ModelType, gender: str, betas: np.ndarray | None = None
) -> np.ndarray:
    """Rest joints (J, 3) of the synthetic ``gender`` model for ``betas`` (default zeros)."""
    extra = np.zeros(0) if betas is None else np.asarray(betas, dtype=np.float64).reshape(-1)
    n = max(extra.size, len(_shape_config()))
    total = gender_betas(gender, n)
    total[: extra.size] += extra
    return skeleton.synthetic_rest_joints(total, model_type)


# ----------------------------------------------------------------------------------------------
# Geometry: body parts as shells, each a triangulated unit sphere mapped into place.


@dataclass
class _Part:
    """One closed shell. Local z is its long axis; ``axes`` columns are local x, y, z in world."""

    name: str
    joint: int  # skinning joint
    center: np.ndarray
    axes: np.ndarray
    semi: np.ndarray
    anchor: tuple[int, int]  # shape follows the bone anchor[0] -> anchor[1]
    exponent: float = 1.0  # radial profile (1 - z^2)^(exponent / 2): 1 = ellipsoid, < 1 = capsule
    blend: bool = False  # share weight with anchor[1] near that end
    floor: bool = False  # flatten everything below the floor (soles)
    regressor: bool = False  # a joint shell: centrally symmetric, its mean is the joint
    n: int = 0


def _frame_along(direction: np.ndarray) -> np.ndarray:
    """Axes whose z is ``direction`` and whose x is nearest world up (or forward, if vertical)."""
    z = direction / np.linalg.norm(direction)
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.8 else np.array([0.0, 0.0, 1.0])
    x = ref - ref.dot(z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


_VERTICAL = np.column_stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # long axis = world y
_FORWARD = np.eye(3)  # long axis = world z


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _unit_points(n: int, symmetric: bool) -> np.ndarray:
    """n points on the unit sphere: antipodal pairs (exact zero mean) or Fibonacci plus poles."""
    if symmetric:
        m = n // 2
        i = np.arange(m) + 0.5
        z = 1.0 - i / m  # upper hemisphere only, then mirrored through the centre
        phi = i * np.pi * (3.0 - np.sqrt(5.0))
        r = np.sqrt(1.0 - z * z)
        half = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
        return np.concatenate([half, -half])
    return np.concatenate([_fibonacci(n - 2), [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])


def _sphere_faces(u: np.ndarray) -> np.ndarray:
    """Outward-facing triangles of points on the unit sphere (their convex hull)."""
    hull = ConvexHull(u)
    if len(hull.vertices) != len(u):
        raise RuntimeError("synthetic body: a sphere point fell inside its hull")
    faces = hull.simplices.copy()
    a, b, c = u[faces[:, 0]], u[faces[:, 1]], u[faces[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    faces[inward] = faces[inward][:, ::-1]
    return faces


def _shell(part: _Part, floor_y: float) -> tuple[np.ndarray, np.ndarray]:
    u = _unit_points(part.n, part.regressor)
    faces = _sphere_faces(u)
    local = u.copy()
    if part.exponent != 1.0:
        rho = np.sqrt(np.maximum(1.0 - u[:, 2] ** 2, 0.0))
        scale = np.zeros_like(rho)
        np.power(rho, part.exponent - 1.0, out=scale, where=rho > 1e-12)
        local[:, :2] *= scale[:, None]
    verts = part.center + (local * part.semi) @ part.axes.T
    if part.floor:
        verts[:, 1] = np.maximum(verts[:, 1], floor_y)
    return verts, faces


def _parts(model_type: ModelType, joints: np.ndarray, floor_y: float) -> list[_Part]:
    names = skeleton.joint_names(model_type)
    idx = {name: i for i, name in enumerate(names)}
    J = {name: joints[i] for i, name in enumerate(names)}

    def at(x: float, h: float, z: float) -> np.ndarray:
        return np.array([x, h + floor_y, z])

    def limb(
        name: str, a: str, b: str, radii: tuple[float, float], overlap: float, exp: float = 0.7
    ) -> _Part:
        d = J[b] - J[a]
        semi = np.array([radii[0], radii[1], np.linalg.norm(d) / 2 + overlap])
        center, anchor = (J[a] + J[b]) / 2, (idx[a], idx[b])
        return _Part(name, idx[a], center, _frame_along(d), semi, anchor, exp, blend=True)

    def tip(name: str, a: str, start: np.ndarray, end: np.ndarray, radius: float) -> _Part:
        semi = np.array([radius, radius, np.linalg.norm(end - start) / 2])
        return _Part(
            name, idx[a], (start + end) / 2, _frame_along(end - start), semi, (idx[a], idx[a]), 0.7
        )

    def box(
        name: str,
        a: str,
        b: str,
        center: np.ndarray,
        semi: tuple[float, ...],
        axes: np.ndarray,
        exp: float = 0.7,
        floor: bool = False,
        blend: bool = False,
    ) -> _Part:
        anchor = (idx[a], idx[b])
        return _Part(name, idx[a], center, axes, np.array(semi), anchor, exp, blend, floor)

    parts = [
        box("pelvis", "pelvis", "spine1", at(0, 0.93, -0.01), (0.165, 0.11, 0.105), _VERTICAL),
        box("belly", "spine1", "spine2", at(0, 1.10, 0.0), (0.145, 0.10, 0.09), _VERTICAL),
        box("waist", "spine2", "spine3", at(0, 1.22, 0.0), (0.15, 0.105, 0.07), _VERTICAL),
        box("chest", "spine3", "neck", at(0, 1.34, -0.005), (0.165, 0.105, 0.11), _VERTICAL),
        limb("neck", "neck", "head", (0.055, 0.055), 0.02),
        # Ellipsoid, so its top pole is exactly at the stature.
        box("head", "head", "head", at(0, 1.615, 0.03), (0.078, 0.10, 0.085), _VERTICAL, exp=1.0),
    ]
    if model_type == "smplx":
        parts.append(box("jaw", "jaw", "jaw", at(0, 1.545, 0.075), (0.05, 0.05, 0.03), _VERTICAL))
        for side in ("left", "right"):
            eye = f"{side}_eye_smplhf"
            parts.append(box(eye, eye, eye, J[eye], (0.0125,) * 3, _FORWARD, exp=1.0))
    for side, s in (("left", 1.0), ("right", -1.0)):
        p = f"{side}_"
        parts += [
            limb(p + "collar", p + "collar", p + "shoulder", (0.05, 0.05), 0.02),
            limb(p + "upper_arm", p + "shoulder", p + "elbow", (0.05, 0.052), 0.02),
            limb(p + "forearm", p + "elbow", p + "wrist", (0.038, 0.042), 0.015),
            limb(p + "palm", p + "wrist", p + "middle1", (0.014, 0.043), 0.01, exp=0.6),
            limb(p + "thigh", p + "hip", p + "knee", (0.078, 0.075), 0.03),
            limb(p + "shin", p + "knee", p + "ankle", (0.052, 0.05), 0.015),
            box(
                p + "foot",
                p + "ankle",
                p + "foot",
                at(s * 0.10, 0.045, 0.0),
                (0.045, 0.048, 0.105),
                _FORWARD,
                exp=0.6,
                floor=True,
                blend=True,
            ),
            box(
                p + "toes",
                p + "foot",
                p + "foot",
                at(s * 0.11, 0.022, 0.135),
                (0.042, 0.026, 0.048),
                _FORWARD,
                exp=0.6,
                floor=True,
            ),
        ]
        for finger in ("index", "middle", "pinky", "ring", "thumb"):
            f = p + finger
            r = 0.0095 if finger == "thumb" else 0.0085
            parts.append(limb(f + "1", f + "1", f + "2", (r, r), 0.004))
            parts.append(limb(f + "2", f + "2", f + "3", (r * 0.95, r * 0.95), 0.004))
            d = J[f + "3"] - J[f + "2"]
            end = J[f + "3"] + d / np.linalg.norm(d) * 0.022
            parts.append(tip(f + "3", f + "3", J[f + "3"] - d * 0.1, end, r * 0.9))
    for name in names:  # one regressor shell per joint, hidden inside the body
        if name.endswith(("1", "2", "3")):
            radius, n = 0.005, 16
        elif name in ("left_foot", "right_foot", "left_eye_smplhf", "right_eye_smplhf"):
            radius, n = 0.008, 16
        else:
            radius, n = 0.02, 32
        part = _Part(
            name + "_joint",
            idx[name],
            J[name],
            _FORWARD,
            np.full(3, radius),
            (idx[name], idx[name]),
            regressor=True,
            n=n,
        )
        parts.append(part)
    return parts


def _ellipsoid_area(semi: np.ndarray) -> float:
    a, b, c = semi**1.6075
    return 4 * np.pi * ((a * b + a * c + b * c) / 3) ** (1 / 1.6075)


def _allocate(parts: list[_Part], total: int, minimum: int = 20) -> None:
    fixed = sum(p.n for p in parts if p.regressor)
    surface = [p for p in parts if not p.regressor]
    budget = total - fixed - minimum * len(surface)
    if budget < 0:
        raise RuntimeError(f"synthetic body: {total} vertices are too few for {len(parts)} parts")
    area = np.array([_ellipsoid_area(p.semi) for p in surface])
    share = np.floor(budget * area / area.sum()).astype(int)
    share[np.argsort(-area)[: budget - share.sum()]] += 1
    for p, extra in zip(surface, share, strict=True):
        p.n = minimum + int(extra)


# Where smplx's fixed vertex ids sit: (part, target point in left-side "height above floor" terms).
_LANDMARKS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "nose": ("head", (0.0, 1.595, 0.14)),
    "leye": ("head", (0.032, 1.615, 0.13)),
    "lear": ("head", (0.085, 1.60, 0.03)),
    "LBigToe": ("toes", (0.09, 0.01, 0.185)),
    "LSmallToe": ("toes", (0.145, 0.005, 0.16)),
    "LHeel": ("foot", (0.10, 0.0, -0.115)),
}


@dataclass
class _Geometry:
    vertices: np.ndarray  # (V, 3) neutral template
    faces: np.ndarray  # (F, 3)
    weights: np.ndarray  # (V, J)
    regressor: np.ndarray  # (J, V)
    anchor_a: np.ndarray  # (V,) joint index
    anchor_b: np.ndarray  # (V,)
    anchor_t: np.ndarray  # (V,) position along the bone a -> b
    part_of: np.ndarray  # (V,) part index
    part_names: list[str]


def _landmark_targets(
    model_type: ModelType, parts: list[_Part], floor_y: float
) -> dict[str, tuple[int, np.ndarray]]:
    """smplx vertex-id name -> (part index, target point)."""
    pidx = {p.name: i for i, p in enumerate(parts)}
    out: dict[str, tuple[int, np.ndarray]] = {}
    for name, (part, (x, h, z)) in _LANDMARKS.items():
        if x == 0.0:  # midline
            out[name] = (pidx[part], np.array([0.0, h + floor_y, z]))
            continue
        for side, s in (("left", 1.0), ("right", -1.0)):
            key = name if s > 0 else {"l": "r", "L": "R"}[name[0]] + name[1:]
            pname = part if part == "head" else f"{side}_{part}"
            out[key] = (pidx[pname], np.array([s * x, h + floor_y, z]))
    for side in ("left", "right"):
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            p = parts[pidx[f"{side}_{finger}3"]]
            tip = p.center + p.axes[:, 2] * (p.semi[2] + 0.05)
            out[f"{side[0]}{finger}"] = (pidx[f"{side}_{finger}3"], tip)
    if set(out) != set(SMPLX_VERTEX_IDS[model_type]):
        raise RuntimeError("synthetic body: landmark table does not match smplx's vertex ids")
    return out


@cache
def _geometry(model_type: ModelType) -> _Geometry:
    floor_y = float(load_toml("body/synthetic_skeleton.toml")["floor_y"])
    joints = skeleton.template_joints(model_type)
    parts = _parts(model_type, joints, floor_y)
    _allocate(parts, NUM_VERTICES[model_type])
    n_joints = len(joints)
    verts: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    parts_of: list[np.ndarray] = []
    start = 0
    for k, part in enumerate(parts):
        v, f = _shell(part, floor_y)
        verts.append(v)
        faces.append(f + start)
        parts_of.append(np.full(len(v), k))
        start += len(v)
    vertices = np.concatenate(verts)
    part_of = np.concatenate(parts_of)
    a = np.array([parts[k].anchor[0] for k in part_of])
    b = np.array([parts[k].anchor[1] for k in part_of])
    bone = joints[b] - joints[a]
    length2 = np.einsum("ij,ij->i", bone, bone)
    raw_t = np.einsum("ij,ij->i", vertices - joints[a], bone) / np.where(length2 > 0, length2, 1)
    t = np.clip(raw_t, 0.0, 1.0)
    weights = np.zeros((len(vertices), n_joints))
    own = np.array([parts[k].joint for k in part_of])
    blend = np.array([parts[k].blend for k in part_of]) & (a != b)
    w_child = np.where(blend, 0.5 * np.clip((raw_t - 0.8) / 0.4, 0.0, 1.0), 0.0)
    rows = np.arange(len(vertices))
    weights[rows, own] = 1.0 - w_child
    np.add.at(weights, (rows, b), w_child)
    regressor = np.zeros((n_joints, len(vertices)))
    for k, part in enumerate(parts):
        if part.regressor:
            members = part_of == k
            regressor[part.joint, members] = 1.0 / members.sum()
    if not np.allclose(regressor @ vertices, joints, rtol=0, atol=1e-12):
        raise RuntimeError("synthetic body: joint shells do not average to their joints")
    geom = _Geometry(
        vertices,
        np.concatenate(faces),
        weights,
        regressor,
        a,
        b,
        t,
        part_of,
        [p.name for p in parts],
    )
    _place_vertex_ids(geom, _landmark_targets(model_type, parts, floor_y), model_type)
    return geom


def _place_vertex_ids(
    geom: _Geometry, targets: dict[str, tuple[int, np.ndarray]], model_type: ModelType
) -> None:
    """Renumber vertices so smplx's fixed ids (nose, toes...) are the vertices nearest the spots."""
    n = len(geom.vertices)
    order = np.arange(n)  # order[new] = old
    pos = np.arange(n)  # pos[old] = new
    taken: set[int] = set()
    for name, vid in SMPLX_VERTEX_IDS[model_type].items():
        part, target = targets[name]
        candidates = np.flatnonzero(geom.part_of == part)
        candidates = candidates[~np.isin(candidates, list(taken))]
        old = int(candidates[np.argmin(np.linalg.norm(geom.vertices[candidates] - target, axis=1))])
        taken.add(old)
        here, other = pos[old], order[vid]
        order[here], order[vid] = other, old
        pos[other], pos[old] = here, vid
    geom.vertices = geom.vertices[order]
    geom.weights = geom.weights[order]
    geom.regressor = geom.regressor[:, order]
    geom.anchor_a, geom.anchor_b = geom.anchor_a[order], geom.anchor_b[order]
    geom.anchor_t, geom.part_of = geom.anchor_t[order], geom.part_of[order]
    geom.faces = pos[geom.faces]


# ----------------------------------------------------------------------------------------------
# Shape and expression directions.


def _vertex_shapedirs(model_type: ModelType, geom: _Geometry, num_betas: int) -> np.ndarray:
    """(V, 3, num_betas): joint displacement at the vertex's bone place + global scaling."""
    dirs = skeleton.joint_shape_dirs(model_type, num_betas)  # (J, 3, B)
    joints = skeleton.template_joints(model_type)
    t = geom.anchor_t[:, None, None]
    out = (1 - t) * dirs[geom.anchor_a] + t * dirs[geom.anchor_b]
    place = (1 - geom.anchor_t[:, None]) * joints[geom.anchor_a]
    place += geom.anchor_t[:, None] * joints[geom.anchor_b]
    offset = geom.vertices - place
    for k, shape in enumerate(_shape_config()[:num_betas]):
        if shape["joints"] == "all":  # the whole body scales, not only the bones
            for axis in shape["axes"]:
                out[:, axis, k] += shape["scale"] * offset[:, axis]
    return out


def _expression_dirs(geom: _Geometry, floor_y: float) -> np.ndarray:
    """(V, 3, NUM_EXPRESSIONS): small smooth motions of the face front; joints never move."""
    names = geom.part_names
    face_parts = [names.index(n) for n in ("head", "jaw") if n in names]
    v = geom.vertices
    front = np.isin(geom.part_of, face_parts) & (v[:, 2] > 0.06)
    out = np.zeros((len(v), 3, NUM_EXPRESSIONS))
    x, y = v[front, 0], v[front, 1] - (1.58 + floor_y)
    for k in range(NUM_EXPRESSIONS):
        axis = k % 3
        out[front, axis, k] = 0.003 * np.sin((k + 1) * 20.0 * x + (k % 2) * 20.0 * y)
    return out


def _face_landmarks(geom: _Geometry, floor_y: float) -> dict[str, np.ndarray]:
    """SMPL-X static (51) and dynamic contour (79 x 17) landmarks on the face front."""
    names = geom.part_names
    face_parts = [names.index(n) for n in ("head", "jaw") if n in names]
    tri = geom.vertices[geom.faces]
    centroid = tri.mean(axis=1)
    on_face = np.isin(geom.part_of[geom.faces[:, 0]], face_parts)
    front = np.flatnonzero(on_face & (centroid[:, 2] > 0.08))
    h = 1.58 + floor_y
    pts = [(x, h + 0.055) for x in np.linspace(-0.05, 0.05, 10)]  # brows
    pts += [(0.0, h + y) for y in (0.04, 0.025, 0.01, -0.005)]  # nose bridge
    pts += [(x, h - 0.015) for x in np.linspace(-0.02, 0.02, 5)]  # nostrils
    ang = np.linspace(0, 2 * np.pi, 6, endpoint=False)
    for s in (-1, 1):  # eyes
        pts += [(s * 0.032 + 0.012 * np.cos(a), h + 0.03 + 0.005 * np.sin(a)) for a in ang]
    for n, (rx, ry) in ((12, (0.025, 0.012)), (8, (0.015, 0.005))):  # lips
        pts += [
            (rx * np.cos(a), h - 0.035 + ry * np.sin(a))
            for a in np.linspace(0, 2 * np.pi, n, endpoint=False)
        ]
    static = np.array(
        [front[np.argmin(np.linalg.norm(centroid[front, :2] - p, axis=1))] for p in pts]
    )
    theta = np.linspace(-np.pi / 2, np.pi / 2, 17)
    contour_pts = np.column_stack(
        [0.075 * np.sin(theta), np.full(17, h - 0.04), 0.03 + 0.09 * np.cos(theta)]
    )
    on = np.flatnonzero(on_face)
    contour = np.array(
        [on[np.argmin(np.linalg.norm(centroid[on] - p, axis=1))] for p in contour_pts]
    )
    third = np.full(3, 1.0 / 3.0)
    return {
        "lmk_faces_idx": static.astype(np.int64),
        "lmk_bary_coords": np.tile(third, (len(static), 1)).astype(np.float32),
        "dynamic_lmk_faces_idx": np.tile(contour, (79, 1)).astype(np.int64),
        "dynamic_lmk_bary_coords": np.tile(third, (79, 17, 1)).astype(np.float32),
    }


# ----------------------------------------------------------------------------------------------
# Model dictionaries and files.


def build_synthetic_model(
    model_type: ModelType, gender: str, num_betas: int = 16, pad_shape_space: bool = True
) -> dict[str, np.ndarray]:
    """The arrays of one synthetic model file, keyed like the official SMPL-H / SMPL-X files.

    ``num_betas`` shape directions are defined (those beyond the toml's are zero); with
    ``pad_shape_space`` the shape columns are zero-padded to 300 so smplx uses up to 300 betas.
    Without padding, SMPL-X must have exactly 10 betas (smplx then reads expressions at 10..20).
    """
    if gender not in GENDERS:
        raise ValueError(f"unknown gender {gender!r} (expected one of {', '.join(GENDERS)})")
    if num_betas < 1 or num_betas > SHAPE_SPACE_DIM:
        raise ValueError(f"num_betas must be in 1..{SHAPE_SPACE_DIM}, got {num_betas}")
    if model_type == "smplx" and not pad_shape_space and num_betas != 10:
        raise ValueError(
            "an unpadded SMPL-X file must have 10 betas: smplx reads expressions at 10"
        )
    floor_y = float(load_toml("body/synthetic_skeleton.toml")["floor_y"])
    geom = _geometry(model_type)
    shapedirs = _vertex_shapedirs(model_type, geom, num_betas)
    template = geom.vertices + shapedirs @ gender_betas(gender, num_betas)
    n_shape = SHAPE_SPACE_DIM if pad_shape_space else num_betas
    columns = [shapedirs, np.zeros((len(template), 3, n_shape - num_betas))]
    if model_type == "smplx":
        expr = _expression_dirs(geom, floor_y)
        n_expr = EXPRESSION_SPACE_DIM if pad_shape_space else NUM_EXPRESSIONS
        columns += [expr, np.zeros((len(template), 3, n_expr - NUM_EXPRESSIONS))]
    parents = skeleton.parents(model_type)
    n_joints = len(parents)
    data: dict[str, np.ndarray] = {
        "v_template": template.astype(np.float32),
        "f": geom.faces.astype(np.int32),
        "J_regressor": geom.regressor.astype(np.float32),
        "weights": geom.weights.astype(np.float32),
        "shapedirs": np.concatenate(columns, axis=2).astype(np.float32),
        "posedirs": np.zeros((len(template), 3, (n_joints - 1) * 9), dtype=np.float32),
        "kintree_table": np.stack([parents, np.arange(n_joints)]).astype(np.int32),
        "hands_componentsl": np.eye(NUM_HAND_POSE, dtype=np.float32),
        "hands_componentsr": np.eye(NUM_HAND_POSE, dtype=np.float32),
        "hands_meanl": np.zeros(NUM_HAND_POSE, dtype=np.float32),
        "hands_meanr": np.zeros(NUM_HAND_POSE, dtype=np.float32),
        "runlab_synthetic": np.array(1, dtype=np.int32),
        "runlab_synthetic_version": np.array(SYNTHETIC_VERSION, dtype=np.int32),
        "runlab_num_betas": np.array(num_betas, dtype=np.int32),
    }
    if model_type == "smplx":
        data.update(_face_landmarks(geom, floor_y))
    return data


def _write_npz_atomic(path: Path, data: dict[str, np.ndarray]) -> None:
    """Write through a temporary file so a concurrent reader never sees half a model."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, allow_pickle=False, **data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_synthetic_body_models(
    folder: Path, *, num_betas_smplh: int = 16, num_betas_smplx: int = 16
) -> dict[str, Path]:
    """Write ``folder/smplh/SMPLH_<GENDER>.npz`` and ``folder/smplx/SMPLX_<GENDER>.npz``.

    Returns ``{"smplh/male": path, ...}``. The layout is the one ``smplx.create(folder, ...)``
    expects.
    """
    written: dict[str, Path] = {}
    models: tuple[tuple[ModelType, int], ...] = (
        ("smplh", num_betas_smplh),
        ("smplx", num_betas_smplx),
    )
    for model_type, num_betas in models:
        for gender in GENDERS:
            path = Path(folder) / model_type / model_filename(model_type, gender)
            _write_npz_atomic(path, build_synthetic_model(model_type, gender, num_betas))
            written[f"{model_type}/{gender}"] = path
    return written


def synthetic_models_current(folder: Path) -> bool:
    """Whether ``folder`` holds all six synthetic files of this generator version."""
    for model_type in ("smplh", "smplx"):
        for gender in GENDERS:
            path = Path(folder) / model_type / model_filename(model_type, gender)
            if not path.is_file():
                return False
            try:
                with np.load(path) as npz:
                    if int(npz["runlab_synthetic_version"]) != SYNTHETIC_VERSION:
                        return False
            except (OSError, ValueError, KeyError):
                return False
    return True
