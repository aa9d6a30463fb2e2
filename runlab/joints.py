"""The G1's joint order: the one definition of how many joints (29) and motion dimensions (58)
every stage's arrays have. Kept apart from ``runlab.robot`` so the store and the models can size
their arrays without importing MuJoCo; ``runlab.robot.load_g1`` checks the MJCF against it."""

from __future__ import annotations

# The hinge joints in MJCF order (legs, waist, arms), as the store, the CMG and the policy use.
JOINT_ORDER: tuple[str, ...] = (
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)
NUM_JOINTS = len(JOINT_ORDER)
MOTION_DIM = 2 * NUM_JOINTS  # a motion frame: joint positions, then joint velocities
