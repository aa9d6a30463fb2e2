"""Which way the G1's shoulder should reach: a path over shoulder (pitch, roll) for the whole clip.

The G1's shoulder roll stops at about 129 degrees, so an arm the human raises sideways overhead
can only be followed through the other branch: flexed forward and up (pitch near -pi) with a
small roll. Local IK never finds it: at the arm's horizontal position the elbow does not depend
on pitch (a gimbal point), so the solver keeps rolling into the limit and parks there, the elbow
10 cm off. This module plans the branch for the whole clip before the IK runs: over a grid of
(pitch, roll) within the joint limits it picks, per frame, the pair whose upper-arm direction in
the torso frame is closest to the human's, with a cost on moving between neighbouring grid
cells (a shortest path, so the arm changes branch where the gimbal lets it, not by a jump).
The IK then gets the path as a posture target on the shoulder pitch and roll joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from runlab.pipeline.retarget.targets import IKTargets
from runlab.robot import G1, qpos_to_pinocchio


@dataclass(frozen=True)
class ArmTable:
    """Upper-arm directions (torso frame) over a (pitch, roll) grid of one arm."""

    pitch_joint: int  # joint indices (0..28)
    roll_joint: int
    pitch: np.ndarray  # (P,)
    roll: np.ndarray  # (R,)
    direction: np.ndarray  # (P, R, 3) unit vectors, shoulder -> elbow, in the torso frame


def arm_table(g1: G1, side: str, pitch_cells: int = 48, roll_cells: int = 36) -> ArmTable:
    """Forward kinematics of the shoulder over the grid, every other joint at the default pose."""
    model = g1.pin_model
    data = model.createData()
    torso = model.getFrameId("torso_link")
    shoulder = model.getFrameId(f"{side}_shoulder_roll_link")
    elbow = model.getFrameId(f"{side}_elbow_link")
    jp = g1.joint_index(f"{side}_shoulder_pitch_joint")
    jr = g1.joint_index(f"{side}_shoulder_roll_joint")
    pitch = np.linspace(g1.lower[jp], g1.upper[jp], pitch_cells)
    roll = np.linspace(g1.lower[jr], g1.upper[jr], roll_cells)
    base = g1.default_qpos()
    out = np.empty((pitch_cells, roll_cells, 3))
    for i, p in enumerate(pitch):
        for j, r in enumerate(roll):
            q = base.copy()
            q[7 + jp], q[7 + jr] = p, r
            pin.framesForwardKinematics(model, data, qpos_to_pinocchio(q[None])[0])
            d = data.oMf[elbow].translation - data.oMf[shoulder].translation
            out[i, j] = data.oMf[torso].rotation.T @ d
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return ArmTable(jp, jr, pitch, roll, out)


def plan_branch(
    table: ArmTable, human_dirs: np.ndarray, move_cost: float = 0.02, window: int = 2
) -> np.ndarray:
    """(T, 2) shoulder (pitch, roll) per frame: the grid path minimising the angle cost
    ``1 - cos`` between the table's and the human's upper-arm directions (T, 3, torso frame)
    plus ``move_cost`` per grid cell moved, at most ``window`` cells per frame on each axis."""
    h = human_dirs / np.maximum(np.linalg.norm(human_dirs, axis=-1, keepdims=True), 1e-9)
    cost = 1.0 - np.einsum("prk,tk->tpr", table.direction, h)  # (T, P, R)
    values = np.empty_like(cost)  # best path cost ending in each cell at each frame
    values[0] = cost[0]
    for t in range(1, len(cost)):
        values[t] = _reach(values[t - 1], move_cost, window) + cost[t]
    # Back from the best final cell: each frame's predecessor is the neighbour within the
    # window that minimises its path cost plus the move.
    last = np.unravel_index(int(np.argmin(values[-1])), values.shape[1:])
    i, j = int(last[0]), int(last[1])
    path = np.empty((len(cost), 2), dtype=np.int64)
    path[-1] = (i, j)
    n_p, n_r = values.shape[1:]
    for t in range(len(cost) - 1, 0, -1):
        i0, i1 = max(0, i - window), min(n_p, i + window + 1)
        j0, j1 = max(0, j - window), min(n_r, j + window + 1)
        di = np.abs(np.arange(i0, i1) - i)[:, None]
        dj = np.abs(np.arange(j0, j1) - j)[None, :]
        local = values[t - 1, i0:i1, j0:j1] + move_cost * (di + dj)
        a, b = np.unravel_index(int(np.argmin(local)), local.shape)
        i, j = i0 + int(a), j0 + int(b)
        path[t - 1] = (i, j)
    return np.column_stack([table.pitch[path[:, 0]], table.roll[path[:, 1]]])


def _reach(value: np.ndarray, move_cost: float, window: int) -> np.ndarray:
    """min over moves (a, b), |a|, |b| <= window, of value[i - a, j - b] + move_cost (|a| + |b|):
    the cost is a sum over the two axes, so it is two one-axis passes."""
    out = value
    for axis in (0, 1):
        best = out.copy()
        n = out.shape[axis]
        for a in range(1, window + 1):
            step = move_cost * a
            lo = [slice(None)] * 2
            hi = [slice(None)] * 2
            lo[axis], hi[axis] = slice(0, n - a), slice(a, n)
            np.minimum(best[tuple(hi)], out[tuple(lo)] + step, out=best[tuple(hi)])
            np.minimum(best[tuple(lo)], out[tuple(hi)] + step, out=best[tuple(lo)])
        out = best
    return out


def shoulder_targets(
    tables: dict[str, ArmTable],
    targets: IKTargets,
    default_qpos: np.ndarray,
    move_cost: float,
    min_elevation_deg: float,
) -> tuple[np.ndarray, np.ndarray] | None:
    """(T, nq) posture targets holding each arm's planned (pitch, roll), and (T, arms) whether
    the human's upper arm is raised more than ``min_elevation_deg`` from hanging (the frames the
    target acts on); None when the clip has no torso, shoulder or elbow targets."""
    names = targets.body_names
    need = ["torso_link"] + [
        f"{s}_{b}" for s in tables for b in ("shoulder_roll_link", "elbow_link")
    ]
    if any(n not in names for n in need):
        return None
    torso = targets.rotation[:, names.index("torso_link")]
    n = targets.position.shape[0]
    out = np.tile(default_qpos, (n, 1))
    raised = np.zeros((n, len(tables)), dtype=bool)
    min_cos = np.cos(np.deg2rad(min_elevation_deg))
    for k, (side, table) in enumerate(tables.items()):
        arm = (targets.position[:, names.index(f"{side}_elbow_link")]
               - targets.position[:, names.index(f"{side}_shoulder_roll_link")])  # fmt: skip
        local = np.einsum("tji,tj->ti", torso, arm)  # into the torso frame
        local /= np.maximum(np.linalg.norm(local, axis=1, keepdims=True), 1e-9)
        hanging = table.direction[np.argmin(np.abs(table.pitch)), np.argmin(np.abs(table.roll))]
        raised[:, k] = local @ hanging < min_cos
        if raised[:, k].any():  # an arm that is never raised needs no plan
            path = plan_branch(table, local, move_cost)
            out[:, 7 + table.pitch_joint] = path[:, 0]
            out[:, 7 + table.roll_joint] = path[:, 1]
    return (out, raised) if raised.any() else None
