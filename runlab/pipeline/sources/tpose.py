"""A canonical T-pose for any human skeleton, built from its bone lengths alone.

The scale fit compares the human and the robot in a matched pose. SMPL's rest pose is already a
T-pose; a BVH skeleton's zero pose may not be (LAFAN1's bones all lie along local +x). This turns
any rest skeleton into the same T-pose (facing +x, z up, legs down, arms out sideways) by rotating
each mapped bone onto its canonical direction, keeping every bone length.
"""

from __future__ import annotations

import numpy as np

# Canonical direction of the bone from a joint to its (mapped) child, world frame facing +x.
_DOWN, _UP, _FWD = (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (1.0, 0.0, -0.4)
BONE_DIRECTIONS: dict[tuple[str, str], tuple[float, float, float]] = {
    ("left_hip", "left_knee"): _DOWN,
    ("right_hip", "right_knee"): _DOWN,
    ("left_knee", "left_ankle"): _DOWN,
    ("right_knee", "right_ankle"): _DOWN,
    ("left_ankle", "left_foot"): _FWD,
    ("right_ankle", "right_foot"): _FWD,
    ("spine1", "spine2"): _UP,
    ("spine2", "spine3"): _UP,
    ("spine3", "neck"): _UP,
    ("neck", "head"): _UP,
    ("left_collar", "left_shoulder"): (0.0, 1.0, 0.0),
    ("left_shoulder", "left_elbow"): (0.0, 1.0, 0.0),
    ("left_elbow", "left_wrist"): (0.0, 1.0, 0.0),
    ("right_collar", "right_shoulder"): (0.0, -1.0, 0.0),
    ("right_shoulder", "right_elbow"): (0.0, -1.0, 0.0),
    ("right_elbow", "right_wrist"): (0.0, -1.0, 0.0),
}


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` onto direction ``b``."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-9:  # opposite: turn half way about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _frame(lateral: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rotation taking the skeleton's (lateral, up) pair onto (+y, +z)."""
    y = lateral / np.linalg.norm(lateral)
    z = up - (up @ y) * y
    z /= np.linalg.norm(z)
    src = np.column_stack([np.cross(y, z), y, z])
    return src.T  # maps src axes onto the world axes


def canonical_tpose(
    names: tuple[str, ...], parents: np.ndarray, rest_pos: np.ndarray, rest_rot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """T-pose positions (J, 3) and joint orientations (J, 3, 3), pelvis at the origin."""
    index = {n: i for i, n in enumerate(names)}
    children: dict[int, list[int]] = {i: [] for i in range(len(names))}
    for j, p in enumerate(parents):
        if p >= 0:
            children[int(p)].append(j)

    def mapped_child(j: int, target: str) -> int | None:
        """The descendant of j named ``target`` and the child of j on the way to it."""
        if target not in index:
            return None
        k = index[target]
        while parents[k] >= 0 and parents[k] != j:
            k = int(parents[k])
        return k if parents[k] == j else None

    turn = np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy()  # world rotation of each joint
    pos = rest_pos - rest_pos[0]
    out = np.empty_like(pos)
    root = 0
    # The pelvis frame from its own child bones (hips, first spine joint), whatever the rest pose.
    up_ref = next((index[n] for n in ("spine1", "spine2", "spine3", "neck") if n in index), None)
    if "left_hip" in index and "right_hip" in index and up_ref is not None:
        lateral = pos[index["left_hip"]] - pos[index["right_hip"]]
        turn[root] = _frame(lateral, pos[up_ref] - 0.5 * (pos[index["left_hip"]] +
                                                          pos[index["right_hip"]]))  # fmt: skip
    out[root] = 0.0
    order = np.argsort([_depth(parents, j) for j in range(len(names))], kind="stable")
    for j in order:
        if j == root:
            continue
        p = int(parents[j])
        turn[j] = turn[p]
        out[j] = out[p] + turn[p] @ (pos[j] - pos[p])
        name = names[j]
        if name == "spine3" and {"left_collar", "right_collar", "neck"} <= index.keys():
            # A branch point: the neck fixes the up axis, the collars the twist about it.
            lateral = turn[j] @ (pos[index["left_collar"]] - pos[index["right_collar"]])
            shoulders = ("left_shoulder", "right_shoulder")
            if np.linalg.norm(lateral) < 1e-9 and set(shoulders) <= index.keys():
                # collars that start at one point (Biovision rigs): the shoulders' line
                lateral = turn[j] @ (pos[index[shoulders[0]]] - pos[index[shoulders[1]]])
            up = turn[j] @ (pos[index["neck"]] - pos[j])
            turn[j] = _frame(lateral, up) @ turn[j]
            continue
        for (a, b), direction in BONE_DIRECTIONS.items():
            if a != name:
                continue
            child = mapped_child(j, b)
            if child is None:
                continue
            current = turn[j] @ (pos[index[b]] - pos[j])
            turn[j] = _align(current, np.array(direction)) @ turn[j]
            break
    return out, np.einsum("jab,jbc->jac", turn, rest_rot)


def _depth(parents: np.ndarray, j: int) -> int:
    d = 0
    while parents[j] >= 0:
        j = int(parents[j])
        d += 1
    return d
