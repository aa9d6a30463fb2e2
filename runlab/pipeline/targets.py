"""IK targets from a human skeleton: scaled chains, rest offsets, ground alignment, foot locks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from runlab.pipeline.contacts import foot_contacts, runs
from runlab.pipeline.human_skeleton import HumanSkeletonMotion
from runlab.pipeline.retarget_config import RetargetConfig
from runlab.pipeline.scale_fit import ScaleFit
from runlab.robot import G1


@dataclass(frozen=True)
class IKTargets:
    """Per-frame targets of the mapped robot bodies, in ``config.bodies`` order."""

    body_names: tuple[str, ...]  # robot bodies
    human_names: tuple[str, ...]
    position: np.ndarray  # (T, K, 3) final targets (ground-aligned, feet locked)
    rotation: np.ndarray  # (T, K, 3, 3)
    scaled_position: np.ndarray  # (T, K, 3) scaled human before foot locking (ground-aligned)
    contacts: np.ndarray  # (T, 2) human foot contacts, left/right
    ground_offset: float  # metres subtracted from every target height
    foot_flat_height: float  # foot body height above the ground when its sole is level


def _yaw_only(r: np.ndarray) -> np.ndarray:
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros(r.shape)
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


def human_contacts(human: HumanSkeletonMotion, config: RetargetConfig) -> np.ndarray:
    cfg = config.section("contacts")
    out = np.zeros((human.n_frames, 2), dtype=bool)
    for s, side in enumerate(("left", "right")):
        idx = [human.index(f"{side}_ankle"), human.index(f"{side}_foot")]
        out[:, s], _ = foot_contacts(
            human.positions[:, idx],
            human.fps,
            cfg["height_on"],
            cfg["height_off"],
            cfg["speed_on"],
            cfg["speed_off"],
            cfg["min_frames"],
            cfg["ground_percentile"],
        )
    return out


def scaled_targets(
    human: HumanSkeletonMotion, fit: ScaleFit, config: RetargetConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Scaled chain plus per-bone offsets (rotating with the bone's parent joint)."""
    bodies = config.bodies
    names = [b.human for b in bodies]
    idx = [human.index(n) for n in names]
    hp = human.positions[:, idx]
    hr = human.rotations[:, idx]
    # Rotation of each joint frame since the matched pose, in world coordinates.
    delta = np.einsum("tkab,kcb->tkac", hr, fit.human_matched_rot)
    pos = np.empty_like(hp)
    for k, b in enumerate(bodies):
        if not b.chain_parent:
            pos[:, k] = fit.scale("root") * hp[:, k]
            continue
        p = names.index(b.chain_parent)
        bone = fit.scale(b.scale_group) * (hp[:, k] - hp[:, p])
        pos[:, k] = pos[:, p] + bone + np.einsum("tab,b->ta", delta[:, p], fit.bone_offsets[k])
    rot = np.einsum("tkab,kbc->tkac", delta, fit.robot_matched_rot)
    return pos, rot


def build_targets(
    human: HumanSkeletonMotion, fit: ScaleFit, config: RetargetConfig, g1: G1
) -> IKTargets:
    pos, rot = scaled_targets(human, fit, config)
    contacts = human_contacts(human, config)
    names = [b.human for b in config.bodies]
    feet = {side: names.index(entry.human) for side, entry in config.feet.items()}
    flat = float(-min(g1.sole_points["left"][:, 2].min(), g1.sole_points["right"][:, 2].min()))
    # Ground: the height that puts the contact-frame foot targets level on the floor.
    in_contact = [pos[contacts[:, s], feet[side], 2] for s, side in enumerate(("left", "right"))]
    heights = np.concatenate(in_contact)
    if heights.size == 0:
        heights = np.minimum(pos[:, feet["left"], 2], pos[:, feet["right"], 2])
    ground = float(np.median(heights) - flat)
    pos[..., 2] -= ground
    scaled = pos.copy()
    cfg = config.section("foot_lock")
    for s, side in enumerate(("left", "right")):
        k = feet[side]
        _lock_foot(pos[:, k], rot[:, k], contacts[:, s], flat, cfg["blend_frames"],
                   cfg["flat_in_contact"])  # fmt: skip
        # No target may put a sole point under the floor, whatever the foot's tilt.
        lowest = np.einsum("tab,pb->tpa", rot[:, k], g1.sole_points[side])[..., 2].min(axis=1)
        pos[:, k, 2] = np.maximum(pos[:, k, 2], -lowest)
    return IKTargets(
        body_names=tuple(b.robot for b in config.bodies),
        human_names=tuple(names),
        position=pos,
        rotation=rot,
        scaled_position=scaled,
        contacts=contacts,
        ground_offset=ground,
        foot_flat_height=flat,
    )


def _lock_foot(
    pos: np.ndarray, rot: np.ndarray, contact: np.ndarray, flat: float, blend: int, level: bool
) -> None:
    """Hold the foot at its touchdown point (on the ground) through each contact, in place."""
    n = pos.shape[0]
    free_pos, free_rot = pos.copy(), rot.copy()
    for start, stop in runs(contact):
        locked = np.array([free_pos[start, 0], free_pos[start, 1], flat])
        pos[start:stop] = locked
        if level:
            rot[start:stop] = _yaw_only(free_rot[start])
        # Blend in and out so the target has no step at touchdown and lift-off.
        for i in range(1, blend + 1):
            w = i / (blend + 1)  # weight of the free target
            for t in (start - i, stop - 1 + i):
                if 0 <= t < n and not contact[t]:
                    pos[t] = w * free_pos[t] + (1 - w) * locked
