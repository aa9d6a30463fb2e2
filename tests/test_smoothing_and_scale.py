"""Zero-phase smoothing (no lag) and the per-subject scale fit (invariants)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from runlab.pipeline.retarget.config import load_retarget_config
from runlab.pipeline.retarget.scale_fit import fit_scale
from runlab.pipeline.retarget.smoothing import continuous_quat, lowpass
from runlab.pipeline.sources import skeleton
from runlab.pipeline.sources.human_amass import SMPL_TO_WORLD
from runlab.pipeline.sources.human_skeleton import HumanSkeletonMotion
from runlab.robot import load_g1


def test_lowpass_has_no_lag():
    fps = 50.0
    t = np.arange(500) / fps
    clean = np.sin(2 * np.pi * 1.5 * t)
    noisy = clean + 0.2 * np.random.default_rng(0).normal(size=t.size)
    out = lowpass(noisy, fps, 8.0)
    lags = np.arange(-10, 11)
    xcorr = [np.dot(np.roll(out, k)[20:-20], clean[20:-20]) for k in lags]
    assert lags[int(np.argmax(xcorr))] == 0
    rms = lambda e: float(np.sqrt(np.mean(e[25:-25] ** 2)))  # noqa: E731
    assert rms(out - clean) < 0.7 * rms(
        noisy - clean
    )  # an 8 Hz cutoff keeps ~1/3 of the noise power


def test_lowpass_keeps_a_fast_end_of_clip_bounded():
    x = np.zeros(100)
    x[-10:] = np.linspace(0, 1, 10)  # a fast motion right at the end
    out = lowpass(x, 50.0, 8.0)
    # A second-order Butterworth overshoots a little; it must not amplify the end motion more.
    assert np.abs(np.diff(out)).max() <= 1.15 * np.abs(np.diff(x)).max()


def test_quaternion_signs_are_made_continuous():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (6, 1))
    q[3:] *= -1
    out = continuous_quat(q)
    assert np.all(out[:, 0] > 0)


def _smpl_human(scale: float = 1.0, source_format: str = "amass-smplh") -> HumanSkeletonMotion:
    rest = skeleton.template_joints("smplh") * scale
    rest_w = (rest - rest[0]) @ SMPL_TO_WORLD.T
    rot = np.broadcast_to(SMPL_TO_WORLD, (52, 3, 3)).copy()
    return HumanSkeletonMotion(
        Path("x"), source_format, "s", 50.0, skeleton.SMPLH_JOINTS, skeleton.parents("smplh"),
        rest_w[None], rot[None], rest_w, rot,
    )  # fmt: skip


@pytest.fixture(scope="module")
def fitted():
    return fit_scale(_smpl_human(), load_g1(), load_retarget_config())


def test_scale_fit_is_plausible(fitted):
    d = fitted.as_dict()
    for group in ("thigh", "shank", "upper_arm", "forearm"):
        assert 0.5 < d["scales"][group] < 1.1, group
    assert d["rms_residual_mm"] < 60


def test_a_bigger_human_gets_proportionally_smaller_scales(fitted):
    big = fit_scale(_smpl_human(1.1), load_g1(), load_retarget_config())
    np.testing.assert_allclose(big.scales * 1.1, fitted.scales, rtol=0.02)


def test_matched_pose_maps_exactly_onto_the_robot(fitted):
    """With the per-bone offsets, the scaled human in the matched pose is the robot's pose."""
    names = [b for b in fitted.robot_matched_pos]
    assert len(names) == len(fitted.human_matched_pos)
    cfg = load_retarget_config()
    parent = [next((i for i, c in enumerate(cfg.bodies) if c.human == b.chain_parent), -1)
              for b in cfg.bodies]  # fmt: skip
    pos = np.zeros_like(fitted.human_matched_pos)
    for k, b in enumerate(cfg.bodies):
        if parent[k] >= 0:
            bone = fitted.human_matched_pos[k] - fitted.human_matched_pos[parent[k]]
            pos[k] = pos[parent[k]] + fitted.scale(b.scale_group) * bone + fitted.bone_offsets[k]
    np.testing.assert_allclose(pos, fitted.robot_matched_pos, atol=1e-9)


def _scrambled(human: HumanSkeletonMotion, seed: int) -> HumanSkeletonMotion:
    """The same skeleton whose zero pose has every joint turned at random (like LAFAN1's)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    local = Rotation.from_rotvec(rng.normal(0, 0.7, (52, 3))).as_matrix()
    par = human.parents
    glob, pos = np.empty((52, 3, 3)), np.empty((52, 3))
    for j in range(52):
        if par[j] < 0:
            glob[j], pos[j] = local[j], human.rest_positions[j]
        else:
            glob[j] = glob[par[j]] @ local[j]
            bone = human.rest_positions[j] - human.rest_positions[par[j]]
            pos[j] = pos[par[j]] + glob[par[j]] @ bone
    rot = np.einsum("jab,jbc->jac", glob, human.rest_rotations)
    return replace(human, rest_positions=pos - pos[0], rest_rotations=rot)


def test_generic_skeleton_fit_does_not_depend_on_its_zero_pose():
    """BVH skeletons go through a canonical T-pose built from bone lengths alone."""
    g1, cfg = load_g1(), load_retarget_config()
    plain = replace(_smpl_human(), source_format="bvh")
    reference = fit_scale(plain, g1, cfg)
    for seed in (0, 1):
        np.testing.assert_allclose(fit_scale(_scrambled(plain, seed), g1, cfg).scales,
                                   reference.scales, atol=1e-9)  # fmt: skip


def test_generic_and_smpl_paths_agree_roughly(fitted):
    """On SMPL's own skeleton both paths give similar scales; they differ where the canonical
    T-pose squares SMPL's slightly tilted collar and spine bones (up to ~10 %)."""
    generic = fit_scale(replace(_smpl_human(), source_format="bvh"), load_g1(),
                        load_retarget_config())  # fmt: skip
    np.testing.assert_allclose(generic.scales, fitted.scales, rtol=0.12)
