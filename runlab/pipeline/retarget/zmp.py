"""Is a reference dynamically possible? Its zero-moment point against the feet's support.

A kinematic reference says where the centre of mass goes; the floor can only push inside the
support polygon of the feet in contact. With the CoM model (angular momentum about the CoM left
out), the point where the ground reaction must act is

    zmp_xy = com_xy - com_z / (g + com_z'') * com_xy''

and a reference whose ZMP leaves the support asks for a push the floor cannot give: a PD
controller tracking it tips over at once, whatever its gains. Inside the support it is
feasible, though tracked open loop it still falls in a few inverted-pendulum time constants
(about 0.3 s each): keeping it up is feedback, the residual policy's job.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.spatial import ConvexHull, QhullError

GRAVITY = 9.81
CONTACT_HEIGHT = 0.025  # m: a sole point this low counts as carrying load
SMOOTH_FRAMES = 5  # CoM smoothing before differentiating twice (0.1 s at 50 Hz)
MIN_VERTICAL = 0.2 * GRAVITY  # g + z'' below this (near flight): the ZMP is not defined


def zero_moment_point(com: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(T, 2) ZMP from a CoM trajectory (T, 3), and (T,) whether it is defined (not in flight)."""
    smooth = uniform_filter1d(np.asarray(com, dtype=np.float64), SMOOTH_FRAMES, axis=0,
                              mode="nearest")  # fmt: skip
    dt = 1.0 / fps
    acc = np.gradient(np.gradient(smooth, dt, axis=0), dt, axis=0)
    vertical = GRAVITY + acc[:, 2]
    defined = vertical > MIN_VERTICAL
    zmp = (
        smooth[:, :2] - (smooth[:, 2:3] / np.maximum(vertical, MIN_VERTICAL)[:, None]) * acc[:, :2]
    )
    return zmp, defined


def signed_distance(point: np.ndarray, polygon_points: np.ndarray) -> float:
    """Distance of a 2-D point to the convex hull of ``polygon_points``: + inside, - outside."""
    pts = np.asarray(polygon_points, dtype=np.float64)
    try:
        hull = ConvexHull(pts)
    except QhullError:  # fewer than 3 points or all on a line: the distance to the points
        return -float(np.min(np.linalg.norm(pts - point, axis=1)))
    inside = hull.equations[:, :2] @ point + hull.equations[:, 2]  # <= 0 inside, unit normals
    if (inside <= 0).all():
        return float(-inside.max())
    v = pts[hull.vertices]
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return -float(np.min(np.linalg.norm(a + u[:, None] * ab - point, axis=1)))


def support_margins(
    com: np.ndarray, sole_points: np.ndarray, fps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame with a foot on the floor and a defined ZMP: the ZMP's and the static CoM's
    signed distance (m) to the support polygon of the sole points below ``CONTACT_HEIGHT``."""
    zmp, defined = zero_moment_point(com, fps)
    low = sole_points[..., 2] < CONTACT_HEIGHT  # (T, 2, P)
    dyn, static = [], []
    for t in range(len(com)):
        if not defined[t] or not low[t].any():
            continue
        pts = sole_points[t][low[t]][:, :2]
        dyn.append(signed_distance(zmp[t], pts))
        static.append(signed_distance(np.asarray(com[t, :2]), pts))
    return np.array(dyn), np.array(static)


def zmp_metrics(com: np.ndarray, sole_points: np.ndarray, fps: float) -> dict[str, float]:
    """Summary metrics: the share of supported frames whose ZMP is inside the support, and the
    median margin (mm, negative outside)."""
    dyn, _ = support_margins(com, sole_points, fps)
    if dyn.size == 0:
        return {"zmp_inside_pct": 0.0, "zmp_margin_median_mm": 0.0}
    return {
        "zmp_inside_pct": float((dyn >= 0).mean() * 100),
        "zmp_margin_median_mm": float(np.median(dyn) * 1000),
    }


def store_report(store_root: str, version: int | None = None) -> list[dict[str, float | str]]:
    """``zmp_metrics`` of every retargeted clip of a store version (originals only)."""
    from runlab.datasets.store import ClipStore
    from runlab.pipeline.retarget.kinematics import compute_kinematics
    from runlab.robot import load_g1

    store = ClipStore(store_root)
    g1 = load_g1()
    clips = store.clips(version, columns=["clip_id", "status", "fps", "mirror"]).to_pylist()
    rows: list[dict[str, float | str]] = []
    for clip in clips:
        if clip["status"] != "ok" or clip["mirror"]:
            continue
        cols = ["frame", "root_pos", "root_quat", "joint_pos"]
        table = store.frames(version, clip_ids=[clip["clip_id"]], columns=cols).sort_by("frame")
        qpos = np.concatenate(
            [np.stack(table[c].to_numpy(zero_copy_only=False)) for c in cols[1:]], axis=1
        )
        kin = compute_kinematics(qpos, float(clip["fps"]), g1)
        rows.append({"clip_id": clip["clip_id"], **zmp_metrics(kin.com, kin.sole_points, kin.fps)})
    return rows


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="ZMP against the support, per stored clip")
    parser.add_argument("store", help="clip store folder (data/store)")
    parser.add_argument("--version", type=int, default=None)
    args = parser.parse_args(argv)
    rows = store_report(args.store, args.version)
    print(f"{'clip':<40} {'ZMP in support %':>16} {'median margin mm':>17}")
    for r in rows:
        print(
            f"{r['clip_id']!s:<40} {r['zmp_inside_pct']:>16.0f} {r['zmp_margin_median_mm']:>17.0f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
