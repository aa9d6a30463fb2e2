"""Per-subject scale fit: human bone lengths to the G1's, in a matched pose.

The human's rest skeleton (posed as the config's matched pose) and the G1 (in its matched pose)
are compared body by body; one scale per segment group (thigh, shank, torso, ...) is solved by
bounded linear least squares so the scaled human chain lands on the robot's key bodies. What the
scales cannot explain is kept as a per-bone offset, so the matched pose maps onto the robot exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import lsq_linear

from runlab.pipeline.retarget.config import RetargetConfig
from runlab.pipeline.sources.human_amass import posed_rest
from runlab.pipeline.sources.human_skeleton import HumanSkeletonMotion
from runlab.robot import G1


@dataclass(frozen=True)
class ScaleFit:
    groups: tuple[str, ...]
    scales: np.ndarray  # (G,) per group, the root group's scale included
    residual_mm: dict[str, float]  # per mapped human joint, after the fit
    human_matched_pos: np.ndarray  # (K, 3) mapped human joints, pelvis at the origin
    human_matched_rot: np.ndarray  # (K, 3, 3)
    robot_matched_pos: np.ndarray  # (K, 3) mapped robot bodies, pelvis at the origin
    robot_matched_rot: np.ndarray  # (K, 3, 3)
    bone_offsets: np.ndarray  # (K, 3) robot bone minus scaled human bone, matched-pose frame

    def scale(self, group: str) -> float:
        return float(self.scales[self.groups.index(group)])

    @property
    def rms_residual_mm(self) -> float:
        return float(np.sqrt(np.mean(np.square(list(self.residual_mm.values())))))

    def as_dict(self) -> dict:
        return {
            "scales": {
                g: round(float(s), 4) for g, s in zip(self.groups, self.scales, strict=True)
            },
            "residual_mm": {k: round(v, 1) for k, v in self.residual_mm.items()},
            "rms_residual_mm": round(self.rms_residual_mm, 1),
        }


def robot_matched_frames(g1: G1, config: RetargetConfig) -> tuple[np.ndarray, np.ndarray]:
    """World positions/orientations of the mapped robot bodies in the matched pose (pelvis at 0)."""
    model = g1.mj_model
    data = mujoco.MjData(model)
    q = np.zeros(29)
    for name, value in config.raw["matched_pose"]["robot"].items():
        i = g1.joint_index(name)
        q[i] = value
        j = int(g1.mirror_perm[i])
        q[j] = g1.mirror_sign[j] * value
    data.qpos[:] = np.concatenate([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], q])
    mujoco.mj_kinematics(model, data)
    ids = [g1.body_id(b.robot) for b in config.bodies]
    return data.xpos[ids].copy(), data.xmat[ids].reshape(-1, 3, 3).copy()


def fit_scale(human: HumanSkeletonMotion, g1: G1, config: RetargetConfig) -> ScaleFit:
    bodies = config.bodies
    names = [b.human for b in bodies]
    pos_all, rot_all = posed_rest(human, config.raw["matched_pose"]["human"])
    idx = [human.index(n) for n in names]
    hp = pos_all[idx] - pos_all[idx[0]]
    hr = rot_all[idx]
    rp, rr = robot_matched_frames(g1, config)
    rp = rp - rp[0]
    groups = tuple(dict.fromkeys(b.scale_group for b in bodies if b.chain_parent))
    parent = [names.index(b.chain_parent) if b.chain_parent else -1 for b in bodies]

    # Position of body k = sum over the bones on its chain of scale[group] * human bone.
    a = np.zeros((len(bodies), 3, len(groups)))
    for k, b in enumerate(bodies):
        if parent[k] >= 0:
            a[k] = a[parent[k]]
            a[k, :, groups.index(b.scale_group)] += hp[k] - hp[parent[k]]
    rows, rhs = a[1:].reshape(-1, len(groups)), rp[1:].reshape(-1)
    cfg = config.raw["scale_fit"]
    mean_scale = float(np.linalg.norm(rhs)) / max(float(np.linalg.norm(rows.sum(axis=1))), 1e-9)
    ridge = np.sqrt(cfg["ridge"]) * np.eye(len(groups))
    sol = lsq_linear(
        np.vstack([rows, ridge]),
        np.concatenate([rhs, np.sqrt(cfg["ridge"]) * np.full(len(groups), mean_scale)]),
        bounds=(cfg["min_scale"], cfg["max_scale"]),
    )
    scales = sol.x
    fitted = a @ scales
    residual = {n: float(np.linalg.norm(fitted[k] - rp[k]) * 1000) for k, n in enumerate(names)}
    # Per-bone offsets: what remains of each robot bone after scaling the human one.
    offsets = np.zeros_like(hp)
    for k, b in enumerate(bodies):
        if parent[k] >= 0:
            bone = scales[groups.index(b.scale_group)] * (hp[k] - hp[parent[k]])
            offsets[k] = (rp[k] - rp[parent[k]]) - bone
    # The root (translation) scale follows the legs, the segments that carry the body.
    leg = [scales[groups.index(g)] for g in ("thigh", "shank") if g in groups]
    root_scale = float(np.mean(leg)) if leg else float(mean_scale)
    return ScaleFit(
        groups=("root", *groups),
        scales=np.concatenate([[root_scale], scales]),
        residual_mm=residual,
        human_matched_pos=hp,
        human_matched_rot=hr,
        robot_matched_pos=rp,
        robot_matched_rot=rr,
        bone_offsets=offsets,
    )
