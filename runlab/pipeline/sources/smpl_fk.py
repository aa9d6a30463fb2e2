"""Joint-only forward kinematics of SMPL-family skeletons through smplx's own kinematic chain.

smplx's model ``forward`` also skins every vertex; retargeting only needs joints, so this calls the
same ``batch_rodrigues`` / ``batch_rigid_transform`` that smplx uses, without the mesh.
"""

from __future__ import annotations

import numpy as np
import torch
from smplx.lbs import batch_rigid_transform, batch_rodrigues


def joint_frames(
    rest_joints: np.ndarray,
    parents: np.ndarray,
    rotations: np.ndarray,
    trans: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """World joint positions (N, J, 3) and orientations (N, J, 3, 3).

    Inputs: rest joints (J, 3), axis-angle rotations (N, J, 3), root translation (N, 3). Matches
    smplx: the posed pelvis is at ``rest_joints[0] + trans``, rotated about itself.
    """
    n, j = rotations.shape[:2]
    if rest_joints.shape != (j, 3):
        raise ValueError(
            f"rest joints {rest_joints.shape} do not match rotations {rotations.shape}"
        )
    with torch.no_grad():
        rot = batch_rodrigues(torch.as_tensor(rotations, dtype=torch.float64).reshape(-1, 3))
        rot = rot.reshape(n, j, 3, 3)
        joints = torch.as_tensor(rest_joints, dtype=torch.float64).expand(n, j, 3).contiguous()
        par = torch.as_tensor(parents, dtype=torch.long)
        posed, rel = batch_rigid_transform(rot, joints, par, dtype=torch.float64)
    positions = posed.numpy() + np.asarray(trans, dtype=np.float64)[:, None, :]
    return positions, rel[..., :3, :3].numpy()


def joint_positions(
    rest_joints: np.ndarray,
    parents: np.ndarray,
    rotations: np.ndarray,
    trans: np.ndarray,
) -> np.ndarray:
    """World joint positions (N, J, 3); see :func:`joint_frames`."""
    return joint_frames(rest_joints, parents, rotations, trans)[0]
