"""IK targets from a human skeleton: scaled chains, rest offsets, ground alignment, foot locks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from runlab.pipeline.retarget.config import RetargetConfig
from runlab.pipeline.retarget.contacts import foot_contacts, runs
from runlab.pipeline.retarget.scale_fit import ScaleFit
from runlab.pipeline.sources.human_skeleton import HumanSkeletonMotion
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


def smooth_targets(
    pos: np.ndarray, rot: np.ndarray, fps: float, cutoff_hz: float, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-phase low-pass of target positions and orientations (sign-continuous quaternions)."""
    from scipy.spatial.transform import Rotation

    from runlab.pipeline.retarget.smoothing import continuous_quat, lowpass

    n, k = pos.shape[:2]
    pos = lowpass(pos.reshape(n, -1), fps, cutoff_hz, order).reshape(n, k, 3)
    quat = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(n, k, 4)
    quat = lowpass(continuous_quat(quat).reshape(n, -1), fps, cutoff_hz, order).reshape(n, k, 4)
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    return pos, Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(n, k, 3, 3)


def build_targets(
    human: HumanSkeletonMotion, fit: ScaleFit, config: RetargetConfig, g1: G1
) -> IKTargets:
    pos, rot = scaled_targets(human, fit, config)
    sm = config.section("smoothing")
    pos, rot = smooth_targets(pos, rot, human.fps, sm["cutoff_hz"], sm["order"])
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
    legs = {side: [names.index(f"{side}_ankle"), names.index(f"{side}_knee")]
            for side in ("left", "right")}  # fmt: skip
    separate_feet(pos, rot[:, 0], legs, config.section("foot_lock")["min_foot_separation"])
    scaled = pos.copy()
    for s, side in enumerate(("left", "right")):
        k = feet[side]
        _lock_foot(pos[:, k], rot[:, k], contacts[:, s], g1.sole_points[side],
                   config.section("foot_lock")["blend_frames"])  # fmt: skip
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


def separate_feet(
    pos: np.ndarray, pelvis_rot: np.ndarray, legs: dict[str, list[int]], min_separation: float
) -> None:
    """Keep the feet at least ``min_separation`` apart sideways (in the heading frame), in place.

    A person can stand with the feet together; the G1's feet would collide, so the IK would
    fight the foot locks. Each leg's targets (ankle, knee) move apart by half the shortfall.
    """
    forward = pelvis_rot[:, :, 0].copy()
    forward[:, 2] = 0.0
    forward /= np.maximum(np.linalg.norm(forward, axis=1, keepdims=True), 1e-9)
    lateral = np.column_stack([-forward[:, 1], forward[:, 0], np.zeros(len(forward))])
    left, right = legs["left"][0], legs["right"][0]
    gap = np.einsum("ta,ta->t", pos[:, left] - pos[:, right], lateral)
    push = np.maximum(min_separation - gap, 0.0)[:, None] / 2 * lateral
    for k in legs["left"]:
        pos[:, k] += push
    for k in legs["right"]:
        pos[:, k] -= push


def _lock_foot(
    pos: np.ndarray,
    rot: np.ndarray,
    contact: np.ndarray,
    sole: np.ndarray,
    blend: int,
) -> None:
    """Pin the foot's lowest sole point to the floor where it touched down, in place.

    The foot keeps the human's orientation, so it rolls heel -> flat -> toe as the human foot does;
    at each frame the lowest sole point (for that orientation) is held still on the ground, and
    when the lowest point changes the new one takes over from where it is. No point slides.
    """
    n = pos.shape[0]
    free = pos.copy()
    local = np.einsum("tab,pb->tpa", rot, sole)  # sole points relative to the foot body, world axes
    for start, stop in runs(contact):
        pivot = int(np.argmin(local[start, :, 2]))
        anchor = free[start] + local[start, pivot]
        anchor[2] = 0.0
        for t in range(start, stop):
            lowest = int(np.argmin(local[t, :, 2]))
            if lowest != pivot:
                anchor = pos[t - 1] + local[t - 1, lowest]
                anchor[2] = 0.0
                pivot = lowest
            pos[t] = anchor - local[t, pivot]
        # Blend in and out so the target has no step at touchdown and lift-off.
        into = pos[start] - free[start]
        out_of = pos[stop - 1] - free[stop - 1]
        for i in range(1, blend + 1):
            w = 1.0 - i / (blend + 1)  # weight of the lock's offset
            if start - i >= 0 and not contact[start - i]:
                pos[start - i] = free[start - i] + w * into
            if stop - 1 + i < n and not contact[stop - 1 + i]:
                pos[stop - 1 + i] = free[stop - 1 + i] + w * out_of
