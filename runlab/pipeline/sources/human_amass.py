"""AMASS motion to world joint frames through the body model (SMPL-H or SMPL-X)."""

from __future__ import annotations

import numpy as np

from runlab.pipeline.sources import skeleton, smpl_fk
from runlab.pipeline.sources.human_skeleton import HumanSkeletonMotion
from runlab.pipeline.sources.motion import HumanMotion

# SMPL's rest frame (x = body's left, y = up, z = forward) expressed in runlab's world
# (x forward, y left, z up): the columns are the images of SMPL's axes.
SMPL_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def skeleton_motion(motion: HumanMotion, body_model) -> HumanSkeletonMotion:
    """World joint positions and orientations of an AMASS clip for its subject's shape."""
    rest = body_model.rest_joints(motion.betas)
    parents = skeleton.parents(motion.model_type)
    positions, rotations = smpl_fk.joint_frames(rest, parents, motion.rotations, motion.trans)
    rest_positions = (rest - rest[0]) @ SMPL_TO_WORLD.T
    rest_rotations = np.broadcast_to(SMPL_TO_WORLD, (len(parents), 3, 3)).copy()
    return HumanSkeletonMotion(
        source=motion.source,
        source_format=f"amass-{motion.model_type}",
        subject=str(motion.meta.get("subject", motion.source.parent.name)),
        fps=motion.fps,
        joint_names=motion.joint_names,
        parents=parents,
        positions=positions,
        rotations=rotations,
        rest_positions=rest_positions,
        rest_rotations=rest_rotations,
        meta={
            "gender": motion.gender,
            "betas": np.asarray(motion.betas).tolist(),
            "body_model_synthetic": bool(getattr(body_model, "is_synthetic", False)),
            **{k: v for k, v in motion.meta.items() if isinstance(v, str | int | float | bool)},
        },
    )


def posed_rest(
    human: HumanSkeletonMotion, pose: dict[str, list[float]]
) -> tuple[np.ndarray, np.ndarray]:
    """The subject's rest skeleton with a few local rotations applied (the scale fit's matched
    pose), as positions (J, 3) and orientations (J, 3, 3) in the rest-aligned world frame."""
    from scipy.spatial.transform import Rotation

    n = len(human.joint_names)
    local = np.zeros((1, n, 3))
    for name, rotvec in pose.items():
        if name in human.joint_names:
            local[0, human.index(name)] = rotvec
    if human.source_format.startswith("amass"):
        # SMPL local rotations act in SMPL's frame: express the rest skeleton there.
        rest_smpl = human.rest_positions @ SMPL_TO_WORLD
        pos, rot = smpl_fk.joint_frames(rest_smpl, human.parents, local, np.zeros((1, 3)))
        return pos[0] @ SMPL_TO_WORLD.T, SMPL_TO_WORLD @ rot[0]
    # Other skeletons: first the canonical T-pose, then each rotation turns the joint's subtree
    # about the joint, in the world frame (the config gives them in SMPL's frame).
    from runlab.pipeline.sources.tpose import canonical_tpose

    pos, rot = canonical_tpose(
        human.joint_names, human.parents, human.rest_positions, human.rest_rotations
    )
    for name, rotvec in pose.items():
        if name not in human.joint_names:
            continue
        j = human.index(name)
        turn = Rotation.from_rotvec(SMPL_TO_WORLD @ np.asarray(rotvec)).as_matrix()
        subtree = [k for k in range(n) if _descends(human.parents, k, j)]
        pos[subtree] = pos[j] + (pos[subtree] - pos[j]) @ turn.T
        rot[subtree] = turn @ rot[subtree]
    return pos, rot


def _descends(parents: np.ndarray, k: int, j: int) -> bool:
    """Whether joint k is j or below j."""
    while k >= 0:
        if k == j:
            return True
        k = int(parents[k])
    return False
