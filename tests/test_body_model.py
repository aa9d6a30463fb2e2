"""Body models: the synthetic files load through smplx, and runlab's joint-only path matches it."""

from __future__ import annotations

import os
import pickle
import shutil
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
import smplx
import torch
from smplx.vertex_ids import vertex_ids as SMPLX_VERTEX_IDS

from runlab.paths import body_models_dir
from runlab.pipeline.errors import BodyModelError
from runlab.pipeline.sources import skeleton
from runlab.pipeline.sources.body_model import BodyModel, resolve_body_model_folder
from runlab.pipeline.sources.motion import HumanMotion
from runlab.pipeline.sources.synthetic_body import (
    GENDERS,
    build_synthetic_model,
    synthetic_template_joints,
)

KINDS = [(t, g) for t in ("smplh", "smplx") for g in GENDERS]
N_JOINTS = {"smplh": 52, "smplx": 55}
N_VERTS = {"smplh": 6890, "smplx": 10475}
FLOOR_Y = -1.17


@pytest.fixture(scope="session")
def data_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="session")
def models(data_root) -> Path:
    """The synthetic models, generated once through the pipeline's own resolver."""
    folder, synthetic = resolve_body_model_folder(None, data_root)
    assert synthetic and folder == body_models_dir(data_root)
    return folder


def _motion(model_type: str, gender: str, n: int = 6, seed: int = 0) -> HumanMotion:
    rng = np.random.default_rng(seed)
    j = N_JOINTS[model_type]
    return HumanMotion(
        source=Path(f"synthetic_{model_type}.npz"),
        model_type=model_type,
        fps=30.0,
        trans=rng.normal(size=(n, 3)),
        rotations=rng.normal(scale=0.6, size=(n, j, 3)),
        betas=rng.normal(scale=1.0, size=16),
        gender=gender,
    )


def _smplx_params(motion: HumanMotion) -> dict[str, torch.Tensor]:
    """smplx forward arguments (float32) of a motion, pose split as smplx wants it."""
    rot = torch.tensor(motion.rotations, dtype=torch.float32)
    n = rot.shape[0]
    params = {
        "betas": torch.tensor(np.tile(motion.betas, (n, 1)), dtype=torch.float32),
        "global_orient": rot[:, 0],
        "body_pose": rot[:, 1:22].reshape(n, -1),
        "transl": torch.tensor(motion.trans, dtype=torch.float32),
    }
    hands = 22
    if motion.model_type == "smplx":
        params.update(jaw_pose=rot[:, 22], leye_pose=rot[:, 23], reye_pose=rot[:, 24])
        params["expression"] = torch.zeros(n, 10)
        hands = 25
    params["left_hand_pose"] = rot[:, hands : hands + 15].reshape(n, -1)
    params["right_hand_pose"] = rot[:, hands + 15 : hands + 30].reshape(n, -1)
    return params


@pytest.mark.parametrize(("model_type", "gender"), KINDS)
def test_smplx_own_loader_reads_synthetic_models(models, model_type, gender):
    model = smplx.create(
        str(models), model_type=model_type, gender=gender, ext="npz", num_betas=16, use_pca=False
    )
    assert model.num_betas == 16
    assert model.get_num_verts() == N_VERTS[model_type]
    faces = np.asarray(model.faces)
    assert faces.min() == 0 and faces.max() == N_VERTS[model_type] - 1
    motion = _motion(model_type, gender)
    with torch.no_grad():
        out = model(**_smplx_params(motion))
    # Joint-only FK equals smplx's own (float32) forward on its normal load path.
    ours = BodyModel.load(models, model_type, gender).joints(motion)
    np.testing.assert_allclose(out.joints[:, : N_JOINTS[model_type]].numpy(), ours, atol=1e-5)


@pytest.mark.parametrize(("model_type", "gender"), KINDS)
def test_joint_only_fk_matches_smplx_forward(models, model_type, gender):
    model = BodyModel.load(models, model_type, gender)
    assert model.is_synthetic and model.num_betas == 16
    motion = _motion(model_type, gender, seed=3)
    mesh = model.smplx_forward(motion, frames=slice(1, 5))
    assert mesh.vertices.shape == (4, N_VERTS[model_type], 3)
    joints = model.joints(motion)
    assert joints.shape == (6, N_JOINTS[model_type], 3)
    np.testing.assert_allclose(mesh.joints[:, : N_JOINTS[model_type]], joints[1:5], atol=1e-5)


@pytest.mark.parametrize(("model_type", "gender"), KINDS)
def test_rest_joints_are_the_synthetic_skeleton(models, model_type, gender):
    model = BodyModel.load(models, model_type, gender)
    betas = np.random.default_rng(7).normal(size=16)
    expected = synthetic_template_joints(model_type, gender, betas)
    np.testing.assert_allclose(model.rest_joints(betas), expected, atol=1e-6)
    if gender == "neutral":
        np.testing.assert_allclose(
            model.rest_joints(betas), skeleton.synthetic_rest_joints(betas, model_type), atol=1e-6
        )
        np.testing.assert_allclose(
            model.rest_joints(np.zeros(16)), skeleton.template_joints(model_type), atol=1e-6
        )


def _stature(model: BodyModel, betas) -> float:
    y = model.rest_vertices(np.asarray(betas, dtype=float))[:, 1]
    return float(y.max() - y.min())


@pytest.mark.parametrize("model_type", ["smplh", "smplx"])
def test_stature_and_shape_directions(models, model_type):
    neutral = BodyModel.load(models, model_type, "neutral")
    rest = neutral.rest_vertices(np.zeros(16))
    assert rest[:, 1].min() == pytest.approx(FLOOR_Y, abs=1e-5)  # flat sole on the floor
    assert _stature(neutral, [0]) == pytest.approx(1.70, abs=0.005)
    # beta 0 scales the whole body: about 5 % per unit.
    assert _stature(neutral, [1.0]) == pytest.approx(1.70 * 1.05, abs=0.005)
    assert _stature(neutral, [-2.0]) == pytest.approx(1.70 * 0.90, abs=0.005)
    male = BodyModel.load(models, model_type, "male")
    female = BodyModel.load(models, model_type, "female")
    assert _stature(male, [0]) > _stature(neutral, [0]) > _stature(female, [0])
    # beta 1 lengthens the legs only.
    names = skeleton.joint_names(model_type)
    hip, ankle, wrist = (names.index(n) for n in ("left_hip", "left_ankle", "left_wrist"))
    short, long = neutral.rest_joints(np.zeros(2)), neutral.rest_joints(np.array([0.0, 2.0]))
    assert long[hip, 1] - long[ankle, 1] > short[hip, 1] - short[ankle, 1] + 0.05
    np.testing.assert_allclose(long[wrist] - long[0], short[wrist] - short[0], atol=1e-9)
    assert _stature(neutral, [0.0, 2.0]) > _stature(neutral, [0]) + 0.05


@pytest.mark.parametrize("model_type", ["smplh", "smplx"])
def test_smplx_vertex_ids_sit_on_their_body_parts(models, model_type):
    v = BodyModel.load(models, model_type, "neutral").rest_vertices(np.zeros(1))
    ids = SMPLX_VERTEX_IDS[model_type]
    h = v[:, 1] - FLOOR_Y  # height above the floor
    for side, s in (("L", 1), ("R", -1)):
        heel, toe = v[ids[f"{side}Heel"]], v[ids[f"{side}BigToe"]]
        assert h[ids[f"{side}Heel"]] < 0.03 and h[ids[f"{side}BigToe"]] < 0.03
        assert toe[2] > heel[2] + 0.2 and s * heel[0] > 0
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            assert s * v[ids[f"{side.lower()}{finger}"], 0] > 0.75
    for key in ("nose", "leye", "reye", "lear", "rear"):
        assert 1.55 < h[ids[key]] < 1.66
    assert v[ids["nose"], 2] > 0.1 and v[ids["leye"], 0] > 0 > v[ids["reye"], 0]


def test_official_layouts_resolve(models, tmp_path):
    src = models / "smplh" / "SMPLH_MALE.npz"
    expected = BodyModel.load(models, "smplh", "male").rest_joints(np.ones(16))
    layouts = {
        "official": ("official", "smplh/SMPLH_MALE.npz"),
        "amass": ("amass", "smplh/male/model.npz"),
        "type folder": ("typefolder", "SMPLH_MALE.npz"),
        "amass type folder": ("amasstype", "male/model.npz"),
    }
    for root, rel in layouts.values():
        target = tmp_path / root / rel
        target.parent.mkdir(parents=True)
        shutil.copy(src, target)
        model = BodyModel.load(tmp_path / root, "smplh", "male")
        assert model.path == target.resolve()
        np.testing.assert_allclose(model.rest_joints(np.ones(16)), expected, atol=1e-12)
    direct = BodyModel.load(tmp_path / "amass" / "smplh" / "male" / "model.npz", "smplh", "male")
    np.testing.assert_allclose(direct.rest_joints(np.ones(16)), expected, atol=1e-12)
    # smplx's own default folder layout too.
    smplx_model = BodyModel.load(models / "smplx", "smplx", "female")
    assert smplx_model.path.name == "SMPLX_FEMALE.npz"


def test_missing_model_names_folder_and_files(tmp_path):
    (tmp_path / "smplh").mkdir()
    with pytest.raises(BodyModelError) as info:
        BodyModel.load(tmp_path, "smplh", "female")
    message = str(info.value)
    assert str(tmp_path) in message
    assert "SMPLH_FEMALE.npz" in message and "SMPLH_FEMALE.pkl" in message
    assert str(Path("female") / "model.npz") in message
    with pytest.raises(BodyModelError, match="does not exist"):
        BodyModel.load(tmp_path / "nowhere", "smplx", "male")
    with pytest.raises(BodyModelError, match="gender"):
        BodyModel.load(tmp_path, "smplh", "other")
    with pytest.raises(BodyModelError, match="does not exist"):
        resolve_body_model_folder(tmp_path / "nowhere", tmp_path)


def test_model_file_with_missing_key_is_named(tmp_path):
    data = build_synthetic_model("smplh", "male")
    del data["J_regressor"]
    path = tmp_path / "SMPLH_MALE.npz"
    np.savez(path, **data)
    with pytest.raises(BodyModelError, match="J_regressor"):
        BodyModel.load(path, "smplh", "male")


class _Ch:
    """Pickles like a chumpy value (state dict with the array under 'x')."""

    def __init__(self, x):
        self.x = np.asarray(x, dtype=np.float64)


def _write_official_style_pkl(path: Path, data: dict[str, np.ndarray]) -> None:
    """Write a model pkl the way the official ones are: chumpy shapedirs, sparse J_regressor."""
    package, module = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")
    module.Ch = type("Ch", (_Ch,), {"__module__": "chumpy.ch", "__qualname__": "Ch"})
    saved = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    sys.modules.update({"chumpy": package, "chumpy.ch": module})
    try:
        official = dict(data)
        official["shapedirs"] = module.Ch(data["shapedirs"])
        official["J_regressor"] = sp.csc_matrix(data["J_regressor"])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(official, protocol=2))
    finally:
        for key, value in saved.items():
            if value is None:
                sys.modules.pop(key, None)
            else:
                sys.modules[key] = value


@pytest.mark.parametrize(("model_type", "num_betas"), [("smplh", 16), ("smplx", 10)])
def test_pkl_model_round_trips_through_restricted_unpickler(
    models, tmp_path, model_type, num_betas
):
    # Unpadded shape columns, as in real files: 16 (AMASS SMPL-H) or 10 + 10 (SMPL-X v1.0).
    data = build_synthetic_model(model_type, "female", num_betas, pad_shape_space=False)
    pkl = tmp_path / model_type / f"{model_type.upper()}_FEMALE.pkl"
    _write_official_style_pkl(pkl, data)
    assert "chumpy" not in sys.modules
    model = BodyModel.load(tmp_path, model_type, "female", num_betas=16)
    assert model.path == pkl.resolve() and model.is_synthetic
    assert model.num_betas == num_betas  # the file's own count caps the request
    reference = BodyModel.load(models, model_type, "female")
    betas = np.random.default_rng(2).normal(size=num_betas)
    np.testing.assert_allclose(model.rest_joints(betas), reference.rest_joints(betas), atol=1e-6)
    motion = _motion(model_type, "female", n=3)
    motion = HumanMotion(**{**motion.__dict__, "betas": motion.betas[:num_betas]})
    mesh = model.smplx_forward(motion)
    np.testing.assert_allclose(
        mesh.joints[:, : N_JOINTS[model_type]], model.joints(motion), atol=1e-5
    )


def test_malicious_pkl_model_is_refused(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    path = tmp_path / "smplh" / "SMPLH_MALE.pkl"
    path.parent.mkdir()
    path.write_bytes(pickle.dumps({"v_template": Evil()}, protocol=2))
    with pytest.raises(BodyModelError, match="refused"):
        BodyModel.load(tmp_path, "smplh", "male")
    assert not marker.exists()


def test_betas_are_padded_or_cut(models):
    model = BodyModel.load(models, "smplh", "neutral")
    np.testing.assert_array_equal(model.fit_betas(np.array([1.0, 2.0]))[:3], [1.0, 2.0, 0.0])
    assert model.fit_betas(np.zeros(20)).shape == (16,)
    with pytest.warns(UserWarning, match="dropping 4 non-zero"):
        model.fit_betas(np.ones(20))
    np.testing.assert_allclose(
        model.rest_joints(np.r_[np.ones(16), np.zeros(4)]), model.rest_joints(np.ones(16))
    )


def test_models_are_cached_and_not_regenerated(models, data_root):
    assert BodyModel.load(models, "smplx", "male") is BodyModel.load(models, "smplx", "male")
    stamp = (models / "smplh" / "SMPLH_NEUTRAL.npz").stat().st_mtime_ns
    folder, synthetic = resolve_body_model_folder(None, data_root)
    assert folder == models and synthetic
    assert (models / "smplh" / "SMPLH_NEUTRAL.npz").stat().st_mtime_ns == stamp
    assert resolve_body_model_folder(models, data_root) == (models, False)


def test_motion_of_other_model_type_is_refused(models):
    model = BodyModel.load(models, "smplh", "male")
    with pytest.raises(BodyModelError, match="smplx motion"):
        model.joints(_motion("smplx", "male"))


def test_smplx_caps_unpadded_smplh_at_ten_betas_but_body_model_does_not(tmp_path):
    """smplx 0.1.28 uses at most 10 betas of a file with < 300 shape columns (AMASS SMPL-H has
    16); runlab's own path and its smplx verification path use all 16."""
    path = tmp_path / "smplh" / "SMPLH_MALE.npz"
    path.parent.mkdir()
    np.savez(path, **build_synthetic_model("smplh", "male", 16, pad_shape_space=False))
    loaded = smplx.create(str(tmp_path), model_type="smplh", gender="male", ext="npz", num_betas=16)
    assert loaded.num_betas == 10
    model = BodyModel.load(tmp_path, "smplh", "male")
    assert model.num_betas == 16
    motion = _motion("smplh", "male", n=2)
    mesh = model.smplx_forward(motion)
    np.testing.assert_allclose(mesh.joints[:, :52], model.joints(motion), atol=1e-5)
