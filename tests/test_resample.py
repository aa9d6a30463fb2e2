"""Resampling: frame counts, duration, slerp exactness, and axis-angle continuity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from runlab.pipeline.sources.motion import HumanMotion
from runlab.pipeline.sources.resample import (
    closest_rotvec,
    continuous_rotvec,
    resample,
    resample_linear,
    resample_quat_wxyz,
    resample_rotvec,
    resample_times,
    sample_positions,
)


def canonical(rotvec: np.ndarray) -> np.ndarray:
    """What a file usually stores: angles in [0, pi], so the axis flips at pi."""
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_rotvec().reshape(rotvec.shape)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ra, rb = Rotation.from_rotvec(a.reshape(-1, 3)), Rotation.from_rotvec(b.reshape(-1, 3))
    return (ra.inv() * rb).magnitude().reshape(a.shape[:-1])


def make_motion(rotations: np.ndarray, fps: float, trans: np.ndarray | None = None) -> HumanMotion:
    n = rotations.shape[0]
    if trans is None:
        trans = np.stack([np.linspace(0, 2, n), np.zeros(n), np.full(n, 0.9)], axis=1)
    return HumanMotion(
        source=Path("clip_poses.npz"),
        model_type="smplh",
        fps=fps,
        trans=trans,
        rotations=rotations,
        betas=np.zeros(16),
        gender="male",
        meta={"layout": "smplh_poses156"},
    )


def smooth_truth(n: int, fps: float, seed: int = 0) -> np.ndarray:
    """(n, 52, 3) smooth axis-angle paths from the identity, many crossing pi, all below 2 pi."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None, None] / fps
    amp, freq = rng.uniform(0.5, 3.0, (2, 1, 52, 3))  # |r| <= 3 sqrt(3) < 2 pi
    return amp * np.sin(freq * t)


def smooth_joint_rotations(n: int, fps: float, seed: int = 0) -> np.ndarray:
    """The same, as files store it: canonical axis-angle that flips at pi."""
    return canonical(smooth_truth(n, fps, seed))


# -- times and counts ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("n_in", "fps_in", "n_out"),
    [(121, 120.0, 51), (120, 120.0, 50), (61, 60.0, 51), (60, 60.0, 50), (1, 120.0, 1)],
)
def test_frame_counts(n_in: int, fps_in: float, n_out: int) -> None:
    times = resample_times(n_in, fps_in, 50.0)
    assert len(times) == n_out
    np.testing.assert_allclose(np.diff(times), 1 / 50.0)


@pytest.mark.parametrize("fps_in", [120.0, 60.0, 100.0, 30.0, 59.94, 250.0, 50.0])
@pytest.mark.parametrize("n_in", [2, 7, 333, 1000])
def test_duration_kept_within_one_output_frame(n_in: int, fps_in: float) -> None:
    times = resample_times(n_in, fps_in, 50.0)
    duration = (n_in - 1) / fps_in
    assert times[0] == 0.0
    assert times[-1] <= duration + 1e-12
    assert duration - times[-1] < 1 / 50.0


def test_bad_rates_and_empty_inputs() -> None:
    with pytest.raises(ValueError, match="fps_out"):
        resample_times(10, 120.0, 0.0)
    with pytest.raises(ValueError, match="fps_in"):
        resample_times(10, np.nan, 50.0)
    with pytest.raises(ValueError, match="at least one"):
        resample_times(0, 120.0, 50.0)
    with pytest.raises(ValueError, match=r"\(N, \.\.\., 3\)"):
        resample_rotvec(np.zeros((5, 4)), 100.0, 50.0)


# -- linear ----------------------------------------------------------------------------------------


def test_linear_is_exact_on_ramps_and_coincident_samples() -> None:
    rng = np.random.default_rng(3)
    values = rng.normal(size=(241, 29))
    out = resample_linear(values, 120.0, 50.0)
    assert out.shape == (101, 29)
    np.testing.assert_array_equal(out[::5], values[::12])  # t = 0.1 s k: input frame 12 k
    ramp = np.outer(np.arange(241) / 120.0, np.arange(1, 4))
    np.testing.assert_allclose(
        resample_linear(ramp, 120.0, 50.0), np.outer(np.arange(101) / 50, [1, 2, 3])
    )


def test_linear_upsampling_and_single_frame() -> None:
    out = resample_linear(np.array([[0.0], [1.0]]), 1.0, 4.0)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(resample_linear(np.ones((1, 3)), 30.0, 50.0), np.ones((1, 3)))
    i0, w = sample_positions(5, 100.0, 50.0)
    np.testing.assert_array_equal(i0, [0, 2, 3])  # last sample: left index 3, weight 1
    np.testing.assert_array_equal(w, [0.0, 0.0, 1.0])


# -- slerp ---------------------------------------------------------------------------------------


def test_slerp_exact_at_coincident_times() -> None:
    rot = smooth_joint_rotations(241, 120.0)
    cont = continuous_rotvec(rot)
    out = resample_rotvec(rot, 120.0, 50.0)
    assert angle_between(out[::5], rot[::12]).max() < 1e-12
    np.testing.assert_array_equal(out[::5], cont[::12])  # the input sample, not a round trip
    out60 = resample_rotvec(rot, 120.0, 60.0)
    np.testing.assert_array_equal(out60, cont[::2])
    np.testing.assert_array_equal(resample_rotvec(rot, 120.0, 120.0), cont)


def test_matches_scipy_slerp_per_joint() -> None:
    rot = smooth_joint_rotations(97, 120.0, seed=5)
    out = resample_rotvec(rot, 120.0, 50.0)
    times_in = np.arange(97) / 120.0
    times_out = resample_times(97, 120.0, 50.0)
    for j in (0, 7, 51):
        ref = Slerp(times_in, Rotation.from_rotvec(rot[:, j]))(times_out)
        assert np.abs(angle_between(out[:, j], ref.as_rotvec())).max() < 1e-9


def test_constant_angular_velocity_stays_constant_through_pi_and_full_turns() -> None:
    fps_in, omega = 120.0, np.array([2.0, 7.0, 11.0])  # rad/s; up to ~3.5 turns in 2 s
    axes = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 2.0], [-3.0, 0.0, 4.0]])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    t = np.arange(241)[:, None, None] / fps_in
    stored = canonical(omega[None, :, None] * t * axes[None])
    out = resample_rotvec(stored, fps_in, 50.0)
    step = angle_between(out[:-1], out[1:])
    np.testing.assert_allclose(step, np.broadcast_to(omega / 50.0, step.shape), atol=1e-9)
    # The output axis-angle is the unwrapped angle about the fixed axis: no flip at pi or 2 pi.
    expected = omega[None, :, None] * (np.arange(len(out)) / 50.0)[:, None, None] * axes[None]
    np.testing.assert_allclose(out, expected, atol=1e-9)


def test_rotation_continuity_on_smooth_input() -> None:
    fps_in = 120.0
    truth = smooth_truth(361, fps_in, seed=11)
    rot = canonical(truth)
    assert np.abs(np.diff(rot, axis=0)).max() > 3.0  # the stored input does flip at pi
    max_in_step = angle_between(rot[:-1], rot[1:]).max()
    out = resample_rotvec(rot, fps_in, 50.0)
    step = angle_between(out[:-1], out[1:])
    assert step.max() <= max_in_step * fps_in / 50.0 + 1e-9
    # No flips: the output follows the smooth path the file's values came from.
    i0, w = sample_positions(361, fps_in, 50.0)
    along = truth[i0] + w[:, None, None] * (truth[i0 + 1] - truth[i0])
    assert np.linalg.norm(out - along, axis=-1).max() < 0.05
    assert np.linalg.norm(np.diff(out, axis=0), axis=-1).max() < 0.6


def test_continuous_rotvec_and_closest_rotvec_keep_rotations() -> None:
    truth = smooth_truth(200, 100.0, seed=2)
    rot = canonical(truth)
    cont = continuous_rotvec(rot)
    np.testing.assert_allclose(cont[0], rot[0], atol=1e-15)
    assert angle_between(cont, rot).max() < 1e-9
    np.testing.assert_allclose(cont, truth, atol=1e-9)
    # The first frame's representation is kept: start beyond pi and stay on that branch.
    shifted = truth[50:]
    assert (np.linalg.norm(shifted[0], axis=-1) > np.pi).any()
    np.testing.assert_allclose(
        continuous_rotvec(np.concatenate([shifted[:1], rot[51:]])), shifted, atol=1e-9
    )
    rot = rot[1:]  # frame 0 is the identity, handled below
    ref = rot + np.random.default_rng(0).normal(scale=10.0, size=rot.shape)
    near = closest_rotvec(rot, ref)
    assert angle_between(near, rot).max() < 1e-9
    for k in (-1.0, 1.0):  # any other representation is no closer
        axis = near / np.linalg.norm(near, axis=-1, keepdims=True)
        other = near + 2 * np.pi * k * axis
        assert (
            np.linalg.norm(other - ref, axis=-1) >= np.linalg.norm(near - ref, axis=-1) - 1e-9
        ).all()
    # The identity is any vector of length 2 pi k: the one nearest the reference.
    np.testing.assert_allclose(closest_rotvec(np.zeros(3), [0.0, 0.0, 7.0]), [0, 0, 2 * np.pi])
    np.testing.assert_allclose(closest_rotvec(np.zeros(3), [0.0, 0.1, 0.0]), [0, 0, 0])


def test_identity_frames_and_zero_rotations() -> None:
    rot = np.zeros((10, 4, 3))
    rot[5:, 1] = [0.0, 0.0, 0.3]
    out = resample_rotvec(rot, 100.0, 50.0)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, rot[::2], atol=1e-12)


def test_quaternion_resampling_is_continuous() -> None:
    yaw = np.linspace(0, 4 * np.pi, 121)
    quat = np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], 1)
    quat[1::3] *= -1  # arbitrary signs, as some files store them
    out = resample_quat_wxyz(quat, 30.0, 50.0)
    assert out.shape == (201, 4)
    assert (np.sum(out[1:] * out[:-1], axis=1) > 0.99).all()
    np.testing.assert_allclose(out[0], quat[0], atol=1e-12)
    expected_yaw = np.arange(201) / 50.0 * (4 * np.pi / 4.0)
    got = Rotation.from_quat(out, scalar_first=True).as_euler("xyz")[:, 2]
    np.testing.assert_allclose(np.unwrap(got), expected_yaw, atol=1e-9)


# -- HumanMotion ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("fps_in", "n_in", "n_out"), [(120.0, 241, 101), (60.0, 121, 101)])
def test_resample_motion(fps_in: float, n_in: int, n_out: int) -> None:
    motion = make_motion(smooth_joint_rotations(n_in, fps_in), fps_in)
    out = resample(motion)
    assert out.fps == 50.0 and out.n_frames == n_out
    assert out.rotations.shape == (n_out, 52, 3) and out.trans.shape == (n_out, 3)
    assert abs(out.duration - motion.duration) < 1 / 50.0
    np.testing.assert_allclose(out.trans[:, 0], np.arange(n_out) / 50.0 * 2 / motion.duration)
    assert out.meta["original_fps"] == fps_in and out.meta["original_n_frames"] == n_in
    assert out.meta["layout"] == "smplh_poses156" and out.meta["resampled_fps"] == 50.0
    assert motion.fps == fps_in and "original_fps" not in motion.meta  # input untouched
    assert (out.source, out.gender, out.model_type) == (motion.source, "male", "smplh")
    again = resample(out, 25.0)
    assert again.meta["original_fps"] == fps_in
