"""SMPL-family joint trees and the rest skeleton of runlab's synthetic body model.

The joint order and parents are those of SMPL-H (52 joints) and SMPL-X (55 joints); the rest
positions come from ``assets/body/synthetic_skeleton.toml`` so the synthetic body model, the
fixture generator and the tests all see one skeleton.
"""

from __future__ import annotations

from functools import cache
from typing import Literal

import numpy as np

from runlab.config import load_toml

ModelType = Literal["smplh", "smplx"]

BODY_JOINTS: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
)  # fmt: skip
BODY_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
)  # fmt: skip
_FINGERS = ("index", "middle", "pinky", "ring", "thumb")


def _hand(side: str) -> tuple[str, ...]:
    return tuple(f"{side}_{f}{i}" for f in _FINGERS for i in (1, 2, 3))


def _hand_parents(first: int, wrist: int) -> tuple[int, ...]:
    parents: list[int] = []
    for finger in range(5):
        base = first + 3 * finger
        parents += [wrist, base, base + 1]
    return tuple(parents)


SMPLH_JOINTS = BODY_JOINTS + _hand("left") + _hand("right")
SMPLH_PARENTS = BODY_PARENTS + _hand_parents(22, 20) + _hand_parents(37, 21)
SMPLX_JOINTS = (
    *BODY_JOINTS,
    "jaw",
    "left_eye_smplhf",
    "right_eye_smplhf",
    *_hand("left"),
    *_hand("right"),
)
SMPLX_PARENTS = (*BODY_PARENTS, 15, 15, 15, *_hand_parents(25, 20), *_hand_parents(40, 21))


def joint_names(model_type: ModelType) -> tuple[str, ...]:
    if model_type == "smplh":
        return SMPLH_JOINTS
    if model_type == "smplx":
        return SMPLX_JOINTS
    raise ValueError(f"unknown body model type {model_type!r} (expected 'smplh' or 'smplx')")


def parents(model_type: ModelType) -> np.ndarray:
    table = SMPLH_PARENTS if model_type == "smplh" else SMPLX_PARENTS
    joint_names(model_type)  # validates model_type
    return np.asarray(table, dtype=np.int64)


@cache
def _skeleton_config() -> dict:
    return load_toml("body/synthetic_skeleton.toml")


def _mirror_name(name: str) -> str | None:
    if name.startswith("left_"):
        return "right_" + name[len("left_") :]
    return None


def template_joints(model_type: ModelType) -> np.ndarray:
    """Rest joint positions (J, 3) of the synthetic model at beta = 0, SMPL frame."""
    cfg = _skeleton_config()
    table: dict[str, list[float]] = {}
    for name, (x, h, z) in cfg["joints"].items():
        table[name] = [x, h + cfg["floor_y"], z]
        mirrored = _mirror_name(name)
        if mirrored:
            table[mirrored] = [-x, h + cfg["floor_y"], z]
    return np.array([table[n] for n in joint_names(model_type)], dtype=np.float64)


def joint_shape_dirs(model_type: ModelType, num_betas: int) -> np.ndarray:
    """Joint displacement per unit beta, (J, 3, num_betas): J(beta) = J0 + dirs @ beta."""
    names = joint_names(model_type)
    par = parents(model_type)
    rest = template_joints(model_type)
    offsets = rest.copy()
    offsets[1:] -= rest[par[1:]]
    dirs = np.zeros((len(names), 3, num_betas))
    for k, shape in enumerate(_skeleton_config()["shape"][:num_betas]):
        members = names if shape["joints"] == "all" else shape["joints"]
        d_offset = np.zeros_like(offsets)
        for j, name in enumerate(names):
            if name in members and j > 0:
                for axis in shape["axes"]:
                    d_offset[j, axis] = offsets[j, axis] * shape["scale"]
        # Accumulate offset changes down the tree (parents precede children in SMPL order).
        d_joint = np.zeros_like(d_offset)
        for j in range(1, len(names)):
            d_joint[j] = d_joint[par[j]] + d_offset[j]
        dirs[:, :, k] = d_joint
    return dirs


def synthetic_rest_joints(betas: np.ndarray, model_type: ModelType) -> np.ndarray:
    """Rest joints (J, 3) of the synthetic model for a shape vector."""
    betas = np.asarray(betas, dtype=np.float64).reshape(-1)
    dirs = joint_shape_dirs(model_type, betas.size)
    return template_joints(model_type) + dirs @ betas
