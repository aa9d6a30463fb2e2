"""read_amass on files written in the exact AMASS SMPL-H and SMPL-X layouts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runlab.pipeline.errors import MotionFileError, SkippedFile
from runlab.pipeline.sources.amass import read_amass

N = 12
TRIPPED: list[str] = []


def _trip(label: str) -> str:
    TRIPPED.append(label)
    return label


class Tripwire:
    """Records itself if anything ever unpickles it."""

    def __init__(self, label: str):
        self.label = label

    def __reduce__(self):
        return (_trip, (self.label,))


def smplh_arrays(n: int = N, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "trans": rng.normal(size=(n, 3)),
        "gender": np.array("male"),  # <U4, 0-d
        "mocap_framerate": np.array(120.0),
        "betas": rng.normal(size=16),
        "dmpls": rng.normal(size=(n, 8)),
        "poses": rng.normal(scale=0.3, size=(n, 156)),
    }


def smplx_arrays(n: int = N, seed: int = 1, num_betas: int = 16) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    parts = {
        "root_orient": rng.normal(scale=0.3, size=(n, 3)),
        "pose_body": rng.normal(scale=0.3, size=(n, 63)),
        "pose_jaw": rng.normal(scale=0.1, size=(n, 3)),
        "pose_eye": rng.normal(scale=0.1, size=(n, 6)),
        "pose_hand": rng.normal(scale=0.3, size=(n, 90)),
    }
    poses = np.concatenate([parts[k] for k in parts], axis=1)
    return {
        "gender": np.array(b"female"),  # |S6, 0-d
        "surface_model_type": np.array("smplx"),
        "mocap_frame_rate": np.array(60.0),
        "mocap_time_length": np.array(n / 60.0),
        "markers_latent": rng.normal(size=(41, 3)),
        "latent_labels": np.array([Tripwire("latent_labels")], dtype=object),
        "trans": rng.normal(size=(n, 3)),
        "betas": rng.normal(size=num_betas),
        "num_betas": np.array(num_betas),
        "poses": poses,
        **parts,
    }


def write(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **arrays)
    return path


def expect_error(path: Path, key: str | None, *words: str) -> MotionFileError:
    with pytest.raises(MotionFileError) as info:
        read_amass(path)
    message = str(info.value)
    assert path.name in message
    if key is not None:
        assert info.value.key == key and key in message, message
    for word in words:
        assert word in message, message
    return info.value


# -- good files ----------------------------------------------------------------------------------


def test_smplh_poses_layout(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    path = write(tmp_path / "ACCAD" / "Female1" / "walk_poses.npz", arrays)
    motion = read_amass(path, root=tmp_path)
    assert motion.model_type == "smplh" and motion.gender == "male" and motion.fps == 120.0
    assert motion.rotations.shape == (N, 52, 3) and motion.rotations.dtype == np.float64
    np.testing.assert_array_equal(motion.rotations.reshape(N, -1), arrays["poses"])
    np.testing.assert_array_equal(motion.trans, arrays["trans"])
    assert motion.betas.shape == (16,)
    assert motion.duration == pytest.approx((N - 1) / 120.0)
    assert motion.meta["relative_path"] == "ACCAD/Female1/walk_poses.npz"
    assert motion.meta["layout"] == "smplh_poses156"
    assert motion.meta["dmpls"] is True and motion.meta["num_betas"] == 16
    assert motion.meta["fps_key"] == "mocap_framerate"


def test_smplx_parts_preferred_and_markers_never_unpickled(tmp_path: Path) -> None:
    arrays = smplx_arrays()
    arrays["poses"] = np.zeros_like(arrays["poses"])  # parts win when both are present
    TRIPPED.clear()
    motion = read_amass(write(tmp_path / "clip_stageii.npz", arrays))
    assert not TRIPPED
    assert motion.model_type == "smplx" and motion.gender == "female" and motion.fps == 60.0
    assert motion.rotations.shape == (N, 55, 3)
    np.testing.assert_array_equal(motion.rotations[:, 0], arrays["root_orient"])
    np.testing.assert_array_equal(motion.rotations[:, 1:22].reshape(N, -1), arrays["pose_body"])
    np.testing.assert_array_equal(motion.rotations[:, 22], arrays["pose_jaw"])
    np.testing.assert_array_equal(motion.rotations[:, 23:25].reshape(N, -1), arrays["pose_eye"])
    np.testing.assert_array_equal(motion.rotations[:, 25:].reshape(N, -1), arrays["pose_hand"])
    assert motion.meta["layout"] == "smplx_parts"
    assert motion.meta["surface_model_type"] == "smplx" and motion.meta["dmpls"] is False


def test_smplx_poses_only_matches_parts(tmp_path: Path) -> None:
    arrays = smplx_arrays()
    from_parts = read_amass(write(tmp_path / "a_stageii.npz", arrays))
    for key in ("root_orient", "pose_body", "pose_jaw", "pose_eye", "pose_hand"):
        del arrays[key]
    from_poses = read_amass(write(tmp_path / "b_stageii.npz", arrays))
    assert from_poses.meta["layout"] == "smplx_poses165"
    np.testing.assert_array_equal(from_parts.rotations, from_poses.rotations)


@pytest.mark.parametrize("num_betas", [16, 10])
def test_smplx_betas_16_or_10(tmp_path: Path, num_betas: int) -> None:
    motion = read_amass(write(tmp_path / "c_stageii.npz", smplx_arrays(num_betas=num_betas)))
    assert motion.betas.shape == (num_betas,) and motion.meta["num_betas"] == num_betas


def test_smplh_betas_10_and_framerate_spellings_swap(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["betas"] = arrays["betas"][:10]
    arrays["mocap_frame_rate"] = arrays.pop("mocap_framerate")
    motion = read_amass(write(tmp_path / "d_poses.npz", arrays))
    assert motion.betas.shape == (10,) and motion.fps == 120.0

    x = smplx_arrays()
    x["mocap_framerate"] = x.pop("mocap_frame_rate")
    assert read_amass(write(tmp_path / "e_stageii.npz", x)).fps == 60.0


@pytest.mark.parametrize(
    ("stored", "expected"),
    [
        (np.array("male"), "male"),
        (np.array(b"female"), "female"),
        (np.array(np.str_("Neutral ")), "neutral"),
        (np.array(["female"]), "female"),
        (np.array("b'male'"), "male"),
        (np.array("female", dtype=object), "female"),
        (np.array(b"male", dtype=object), "male"),
    ],
)
def test_gender_forms(tmp_path: Path, stored: np.ndarray, expected: str) -> None:
    arrays = smplh_arrays()
    arrays["gender"] = stored
    assert read_amass(write(tmp_path / "g_poses.npz", arrays)).gender == expected


def test_gender_object_array_with_code_is_refused(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["gender"] = np.array(Tripwire("gender"), dtype=object)
    TRIPPED.clear()
    expect_error(write(tmp_path / "evil_poses.npz", arrays), "gender", "refusing")
    assert not TRIPPED


@pytest.mark.parametrize("width", [72, 66])
def test_smpl_style_layouts_map_body_joints(tmp_path: Path, width: int) -> None:
    arrays = smplh_arrays()
    arrays["poses"] = arrays["poses"][:, :width]
    if width == 72:
        arrays["surface_model_type"] = np.array("smpl")
    motion = read_amass(write(tmp_path / "s_poses.npz", arrays))
    assert motion.model_type == "smplh" and motion.meta["layout"] == f"smpl_poses{width}"
    np.testing.assert_array_equal(motion.rotations[:, :22].reshape(N, -1), arrays["poses"][:, :66])
    assert not motion.rotations[:, 22:].any()


# -- files that are not motions ------------------------------------------------------------------


def test_shape_and_stagei_are_skipped(tmp_path: Path) -> None:
    shape = write(tmp_path / "shape.npz", {"betas": np.zeros(16), "gender": np.array("male")})
    stagei = write(tmp_path / "x_stagei.npz", {"betas": np.zeros(16)})
    betas_only = write(tmp_path / "other.npz", {"betas": np.zeros(16)})
    for path in (shape, stagei, betas_only):
        with pytest.raises(SkippedFile) as info:
            read_amass(path)
        assert path.name in str(info.value) and info.value.reason


# -- bad files -----------------------------------------------------------------------------------


def test_corrupt_and_non_zip_files(tmp_path: Path) -> None:
    good = write(tmp_path / "good_poses.npz", smplh_arrays())
    truncated = tmp_path / "truncated_poses.npz"
    truncated.write_bytes(good.read_bytes()[:300])
    expect_error(truncated, None, "npz")
    garbage = tmp_path / "garbage_poses.npz"
    garbage.write_bytes(b"not a zip at all")
    expect_error(garbage, None)
    npy = tmp_path / "single_poses.npz"
    with npy.open("wb") as f:
        np.save(f, np.zeros(3))
    expect_error(npy, None, "npy")
    expect_error(tmp_path / "absent_poses.npz", None, "not found")


def test_corrupt_member_names_key(tmp_path: Path) -> None:
    path = write(tmp_path / "crc_poses.npz", smplh_arrays())
    data = bytearray(path.read_bytes())
    start = data.index(b"trans.npy") + 200  # inside the stored trans array, past its header
    data[start : start + 8] = b"\xff" * 8
    path.write_bytes(bytes(data))
    expect_error(path, "trans", "corrupt")


@pytest.mark.parametrize("key", ["poses", "trans", "gender", "betas", "mocap_framerate"])
def test_missing_keys(tmp_path: Path, key: str) -> None:
    arrays = smplh_arrays()
    del arrays[key]
    expect_error(write(tmp_path / f"no_{key}_poses.npz", arrays), key, "missing")


def test_missing_smplx_part_without_poses(tmp_path: Path) -> None:
    arrays = smplx_arrays()
    del arrays["poses"], arrays["pose_hand"]
    expect_error(write(tmp_path / "nohand_stageii.npz", arrays), "pose_hand", "missing")


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("poses", np.zeros((N, 150)), ("(N, 156)", "SMPL-X")),
        ("poses", np.zeros(156), ("(156,)",)),
        ("trans", np.zeros((N, 2)), ("expected shape (N, 3)", f"({N}, 2)")),
        ("betas", np.zeros((2, 16)), ("(B,)", "(2, 16)")),
        ("mocap_framerate", np.array([120.0, 60.0]), ("single number",)),
    ],
)
def test_wrong_shapes(tmp_path: Path, key: str, value: np.ndarray, words: tuple[str, ...]) -> None:
    arrays = smplh_arrays()
    arrays[key] = value
    expect_error(write(tmp_path / f"shape_{key}_poses.npz", arrays), key, *words)


def test_smplx_wrong_part_shape(tmp_path: Path) -> None:
    arrays = smplx_arrays()
    arrays["pose_body"] = np.zeros((N, 69))
    expect_error(write(tmp_path / "body_stageii.npz", arrays), "pose_body", "(N, 63)", "69")


def test_declared_smplx_with_smplh_poses(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["surface_model_type"] = np.array("smplx")
    expect_error(write(tmp_path / "mixed_poses.npz", arrays), "poses", "(N, 165)")


def test_mismatched_frame_counts(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["trans"] = arrays["trans"][:-2]
    expect_error(write(tmp_path / "frames_poses.npz", arrays), "trans", f"poses={N}", "trans=10")
    x = smplx_arrays()
    x["pose_hand"] = x["pose_hand"][:5]
    expect_error(write(tmp_path / "frames_stageii.npz", x), "pose_hand", "pose_hand=5")


def test_nan_and_inf_count_frames(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["poses"][[3, 7], 10] = np.nan
    arrays["poses"][7, 11] = np.inf
    expect_error(write(tmp_path / "nan_poses.npz", arrays), "poses", "2 of 12 frames", "frame 3")
    arrays = smplh_arrays()
    arrays["trans"][5] = -np.inf
    expect_error(write(tmp_path / "inf_poses.npz", arrays), "trans", "1 of 12 frames")


@pytest.mark.parametrize("n", [0, 1])
def test_too_few_frames(tmp_path: Path, n: int) -> None:
    expect_error(write(tmp_path / f"short{n}_poses.npz", smplh_arrays(n=n)), "trans", "frame")


@pytest.mark.parametrize("fps", [0.0, 10.0, 1000.5, -60.0, np.nan])
def test_implausible_fps(tmp_path: Path, fps: float) -> None:
    arrays = smplh_arrays()
    arrays["mocap_framerate"] = np.array(fps)
    expect_error(write(tmp_path / "fps_poses.npz", arrays), "mocap_framerate", "frame rate")


def test_fps_1000_is_accepted(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["mocap_framerate"] = np.array(1000.0)
    assert read_amass(write(tmp_path / "fast_poses.npz", arrays)).fps == 1000.0


@pytest.mark.parametrize("model", ["mano", "smpl", "flame"])
def test_unknown_surface_model_type(tmp_path: Path, model: str) -> None:
    arrays = smplx_arrays()
    arrays["surface_model_type"] = np.array(model)
    expect_error(write(tmp_path / f"{model}_stageii.npz", arrays), "surface_model_type", model)


def test_unknown_gender(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["gender"] = np.array("robot")
    expect_error(write(tmp_path / "who_poses.npz", arrays), "gender", "robot")


def test_object_array_in_needed_key_is_not_unpickled(tmp_path: Path) -> None:
    arrays = smplh_arrays()
    arrays["trans"] = np.array([Tripwire("trans")] * N, dtype=object)
    TRIPPED.clear()
    expect_error(write(tmp_path / "obj_poses.npz", arrays), "trans", "pickled")
    assert not TRIPPED


def test_num_betas_larger_than_betas(tmp_path: Path) -> None:
    arrays = smplx_arrays(num_betas=10)
    arrays["num_betas"] = np.array(16)
    expect_error(write(tmp_path / "nb_stageii.npz", arrays), "num_betas", "16", "10")


@pytest.mark.parametrize("value", [np.array(np.nan), np.array([16, 10]), np.array(10.5)])
def test_num_betas_not_one_integer(tmp_path: Path, value: np.ndarray) -> None:
    arrays = smplx_arrays()
    arrays["num_betas"] = value
    expect_error(write(tmp_path / "nbi_stageii.npz", arrays), "num_betas", "one integer")
