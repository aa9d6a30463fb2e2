"""The support polygon of the feet in contact, and keeping a point (the centre of mass) over it.

A G1 reference whose centre of mass sits at the edge of the soles cannot be held by a PD
controller: any lean tips it over that edge. Retargeting keeps the CoM inside a shrunk copy of
the polygon during stance; ``com_over_support`` is the check used by the tests and metrics.
"""

from __future__ import annotations

import numpy as np


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull vertices of planar ``points`` (K, 2) (Andrew's monotone chain).

    On Python floats: the IK asks for the hull of ten sole points at every solver iteration in
    double support, where per-element NumPy arithmetic would cost more than the solve's QP."""
    p: list[tuple[float, float]] = sorted(
        {(x, y) for x, y in np.asarray(points, dtype=np.float64).reshape(-1, 2).tolist()}
    )
    if len(p) <= 2:
        return np.array(p, dtype=np.float64).reshape(-1, 2)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, float]] = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


def shrink(hull: np.ndarray, factor: float) -> np.ndarray:
    """The hull scaled by ``factor`` about its vertex centroid (1: unchanged, 0: a point)."""
    c = hull.mean(axis=0)
    return c + (hull - c) * float(factor)


def signed_distance(point: np.ndarray, hull: np.ndarray) -> float:
    """Distance of ``point`` (2,) inside a CCW convex polygon (positive) or outside (negative)."""
    point = np.asarray(point, dtype=np.float64)[:2]
    if len(hull) == 1:
        return -float(np.linalg.norm(point - hull[0]))
    if len(hull) == 2:
        return -_segment_distance(point, hull[0], hull[1])
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outward for CCW
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    outside = ((point - hull) * normals).sum(axis=1)
    if (outside <= 0).all():
        return float(-outside.max())
    return -min(
        _segment_distance(point, hull[i], hull[(i + 1) % len(hull)]) for i in range(len(hull))
    )


def nearest_inside(point: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """``point`` (2,) itself when inside the polygon, else the nearest point of its boundary
    (on Python floats, as ``convex_hull``: it runs at every IK iteration in double support)."""
    px, py = (float(v) for v in np.asarray(point, dtype=np.float64)[:2])
    verts = np.asarray(hull, dtype=np.float64).reshape(-1, 2).tolist()
    n = len(verts)
    edges = [(verts[i], verts[(i + 1) % n]) for i in range(n)]
    if n >= 3 and all((b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0
                      for a, b in edges):  # fmt: skip
        return np.array([px, py])
    if n == 1:
        return np.array(verts[0], dtype=np.float64)
    best, best_d = (verts[0][0], verts[0][1]), np.inf
    for a, b in edges:
        ex, ey = b[0] - a[0], b[1] - a[1]
        denom = ex * ex + ey * ey
        t = 0.0 if denom == 0 else min(max(((px - a[0]) * ex + (py - a[1]) * ey) / denom, 0.0), 1.0)
        qx, qy = a[0] + t * ex, a[1] + t * ey
        d = (px - qx) ** 2 + (py - qy) ** 2
        if d < best_d:
            best, best_d = (qx, qy), d
    return np.array(best, dtype=np.float64)


def com_over_support(com_xy: np.ndarray, sole_points_xy: np.ndarray) -> float:
    """Signed distance (m) of the CoM from the edge of the support polygon of ``sole_points_xy``
    (K, 2): positive inside."""
    return signed_distance(com_xy, convex_hull(sole_points_xy))


def _project(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return a + t * ab


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(p - _project(p, a, b)))
