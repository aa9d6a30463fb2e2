"""Quaternion helpers (w x y z, MuJoCo's order) for batched base-frame quantities."""

from __future__ import annotations

import torch


def rotate_inverse(quat: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Express world vectors ``v`` (N, 3) in the frame of unit quaternions ``quat`` (N, 4)."""
    w, xyz = quat[:, :1], quat[:, 1:]
    t = 2.0 * torch.cross(xyz, v, dim=-1)
    return v - w * t + torch.cross(xyz, t, dim=-1)


def rotate(quat: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Express vectors ``v`` (N, 3) of the frames of ``quat`` (N, 4) in the world frame."""
    conjugate = torch.cat([quat[:, :1], -quat[:, 1:]], -1)
    return rotate_inverse(conjugate, v)


def yaw(quat: torch.Tensor) -> torch.Tensor:
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def to_heading(v_world: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
    """Planar world velocity (N, 2+) into the yaw-only heading frame (N, 2)."""
    c, s = torch.cos(heading), torch.sin(heading)
    vx, vy = v_world[:, 0], v_world[:, 1]
    return torch.stack([c * vx + s * vy, -s * vx + c * vy], dim=-1)


def projected_gravity(quat: torch.Tensor) -> torch.Tensor:
    g = torch.zeros((quat.shape[0], 3), dtype=quat.dtype, device=quat.device)
    g[:, 2] = -1.0
    return rotate_inverse(quat, g)
