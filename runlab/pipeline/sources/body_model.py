"""SMPL-H / SMPL-X body models: find the file, read it safely, give rest and posed joints.

Retargeting needs only joints, so ``BodyModel.joints`` runs joint-only forward kinematics on the
model's own rest skeleton (``J_regressor @ (v_template + shapedirs @ betas)``). ``smplx_forward``
runs smplx's full model (vertices and joints) to check that path against the real one.

Model files are read by runlab, never by smplx directly: ``.pkl`` goes through the restricted
unpickler, ``.npz`` is opened without pickle support, and smplx is handed the cleaned arrays.

Shape coefficients: a model defines ``num_betas`` of them (the smaller of what was asked for and
what the file has: SMPL-H files carry their columns as is, AMASS ones 16; SMPL-X files carry 300
shape + 100 expression columns, or 10 + 10 in the old layout). A motion's betas are zero-padded to
that count, and coefficients beyond it are dropped (with a warning when they are not zero).
"""

from __future__ import annotations

import tempfile
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch

from runlab.paths import body_models_dir
from runlab.pipeline.errors import BodyModelError
from runlab.pipeline.sources import skeleton, smpl_fk
from runlab.pipeline.sources.motion import HumanMotion
from runlab.pipeline.sources.pickle_safe import load_pickle
from runlab.pipeline.sources.skeleton import ModelType

GENDERS = ("neutral", "male", "female")
MODEL_TYPES = ("smplh", "smplx")
SHAPE_SPACE_DIM = 300  # smplx: fewer shape columns than this and it uses at most 10 betas
EXPRESSION_SPACE_DIM = 100
_REQUIRED = ("v_template", "shapedirs", "J_regressor", "kintree_table", "f", "weights", "posedirs")
_OPTIONAL = (
    "hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr", "lmk_faces_idx",
    "lmk_bary_coords", "dynamic_lmk_faces_idx", "dynamic_lmk_bary_coords", "runlab_synthetic",
)  # fmt: skip


@dataclass(frozen=True)
class MeshFrames:
    """smplx's output for some frames: ``joints[:, :J]`` are the skeleton joints, followed by
    smplx's extra joints (vertex keypoints, and for SMPL-X the face landmarks)."""

    vertices: np.ndarray  # (n, V, 3)
    joints: np.ndarray  # (n, K, 3)


def _check_kind(model_type: str, gender: str) -> None:
    if model_type not in MODEL_TYPES:
        raise BodyModelError(f"unknown body model type {model_type!r} (expected smplh or smplx)")
    if gender not in GENDERS:
        raise BodyModelError(f"unknown gender {gender!r} (expected one of {', '.join(GENDERS)})")


def model_file_candidates(folder: Path, model_type: ModelType, gender: str) -> list[Path]:
    """The files that may hold a model, in order: official names, then the AMASS layout, each
    under ``folder/<type>/`` and under ``folder`` itself (a folder that is the type folder)."""
    stem = f"{model_type.upper()}_{gender.upper()}"
    out: list[Path] = []
    for base in (folder / model_type, folder):
        out += [base / f"{stem}.npz", base / f"{stem}.pkl", base / gender / "model.npz"]
    return out


def find_model_file(folder: Path, model_type: ModelType, gender: str) -> Path:
    """The model file for a type and gender under ``folder`` (or ``folder`` if it is a file)."""
    _check_kind(model_type, gender)
    folder = Path(folder)
    if folder.is_file():
        return folder
    if not folder.is_dir():
        raise BodyModelError(f"body model folder {folder} does not exist")
    candidates = model_file_candidates(folder, model_type, gender)
    for path in candidates:
        if path.is_file():
            return path
    looked = ", ".join(str(p) for p in candidates)
    raise BodyModelError(
        f"no {model_type.upper()} {gender} body model in {folder}: looked for {looked}"
    )


def read_model_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays smplx needs from a model file, read without executing any pickled code."""
    if path.suffix == ".pkl":
        try:
            raw = load_pickle(path)
        except Exception as exc:  # UnpicklingError names the refused global; keep it
            raise BodyModelError(f"{path}: cannot read body model pickle: {exc}") from exc
        if not isinstance(raw, dict):
            raise BodyModelError(f"{path}: expected a dict of arrays, found {type(raw).__name__}")
        source: Any = raw
    elif path.suffix == ".npz":
        try:
            source = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise BodyModelError(f"{path}: not a readable npz file: {exc}") from exc
    else:
        raise BodyModelError(f"{path}: body model files are .npz or .pkl")
    data: dict[str, np.ndarray] = {}
    try:
        for key in (*_REQUIRED, *_OPTIONAL):
            if key not in source:
                if key in _REQUIRED:
                    raise BodyModelError(f"{path}: missing key {key!r}; not an SMPL-family model?")
                continue
            try:
                data[key] = np.asarray(source[key])
            except ValueError as exc:  # an object array in an npz
                raise BodyModelError(f"{path}: key {key!r} is not a plain array: {exc}") from exc
    finally:
        if hasattr(source, "close"):
            source.close()
    return data


def _shape_columns(model_type: ModelType, n_columns: int) -> tuple[int, int, int]:
    """(shape count, expression start, expression end) as smplx reads the shapedirs columns."""
    if model_type == "smplh":
        return min(n_columns, SHAPE_SPACE_DIM), n_columns, n_columns
    if n_columns >= SHAPE_SPACE_DIM + EXPRESSION_SPACE_DIM:
        return SHAPE_SPACE_DIM, SHAPE_SPACE_DIM, SHAPE_SPACE_DIM + EXPRESSION_SPACE_DIM
    return min(n_columns, 10), min(n_columns, 10), min(n_columns, 20)


class BodyModel:
    """One SMPL-H or SMPL-X model file of one gender, with a fixed number of shape coefficients."""

    def __init__(
        self,
        path: Path,
        model_type: ModelType,
        gender: str,
        data: dict[str, np.ndarray],
        num_betas: int,
    ):
        _check_kind(model_type, gender)
        self.path = Path(path)
        self.model_type: ModelType = model_type
        self.gender = gender
        expected = skeleton.parents(model_type)
        v_template = data["v_template"].astype(np.float64)
        regressor = data["J_regressor"].astype(np.float64)
        shapedirs = data["shapedirs"]
        if shapedirs.ndim == 2:
            shapedirs = shapedirs[:, :, None]
        n_vertices = v_template.shape[0]
        if v_template.shape != (n_vertices, 3) or shapedirs.shape[:2] != (n_vertices, 3):
            raise BodyModelError(
                f"{path}: v_template {v_template.shape} and shapedirs {shapedirs.shape} disagree"
            )
        if regressor.shape != (len(expected), n_vertices):
            raise BodyModelError(
                f"{path}: J_regressor is {regressor.shape}, a {model_type.upper()} model needs "
                f"({len(expected)}, {n_vertices})"
            )
        parents = np.asarray(data["kintree_table"][0]).astype(np.int64)
        parents[0] = -1
        if not np.array_equal(parents, expected):
            raise BodyModelError(f"{path}: kinematic tree is not the {model_type.upper()} tree")
        available, _, _ = _shape_columns(model_type, shapedirs.shape[2])
        self.num_betas = max(1, min(int(num_betas), available))
        self.parents = expected
        self.faces = np.asarray(data["f"]).astype(np.int64)
        self.v_template = v_template
        self.shapedirs = shapedirs[:, :, : self.num_betas].astype(np.float64)
        self.is_synthetic = bool(np.asarray(data.get("runlab_synthetic", 0)))
        self._j_template = regressor @ v_template
        self._j_dirs = np.einsum("jv,vkb->jkb", regressor, self.shapedirs)
        for array in (self.parents, self.faces, self.v_template, self.shapedirs):
            array.flags.writeable = False  # instances are shared through the load cache

    @classmethod
    def load(
        cls, folder: Path, model_type: ModelType, gender: str, num_betas: int = 16
    ) -> BodyModel:
        """Load (cached per file, type, gender and betas) the model found under ``folder``."""
        path = find_model_file(Path(folder), model_type, gender)
        return _load_cached(path.resolve(), path.stat().st_mtime_ns, model_type, gender, num_betas)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return skeleton.joint_names(self.model_type)

    @property
    def num_joints(self) -> int:
        return len(self.parents)

    def fit_betas(self, betas: np.ndarray) -> np.ndarray:
        """Betas zero-padded or cut to the model's count (see the module docstring)."""
        betas = np.asarray(betas, dtype=np.float64).reshape(-1)
        if betas.size > self.num_betas and np.any(np.abs(betas[self.num_betas :]) > 1e-8):
            warnings.warn(
                f"{self.path}: the model uses {self.num_betas} betas; dropping "
                f"{betas.size - self.num_betas} non-zero coefficients beyond them",
                stacklevel=2,
            )
        out = np.zeros(self.num_betas)
        n = min(betas.size, self.num_betas)
        out[:n] = betas[:n]
        return out

    def rest_joints(self, betas: np.ndarray) -> np.ndarray:
        """Rest-pose joints (J, 3) for a shape, from the model's own regressor."""
        return self._j_template + self._j_dirs @ self.fit_betas(betas)

    def rest_vertices(self, betas: np.ndarray) -> np.ndarray:
        """Rest-pose vertices (V, 3) for a shape (no pose blend shapes)."""
        return self.v_template + self.shapedirs @ self.fit_betas(betas)

    def _check_motion(self, motion: HumanMotion) -> None:
        if motion.model_type != self.model_type:
            raise BodyModelError(
                f"{motion.source}: a {motion.model_type} motion cannot use the "
                f"{self.model_type} model {self.path}"
            )
        if motion.rotations.shape[1:] != (self.num_joints, 3):
            raise BodyModelError(
                f"{motion.source}: rotations {motion.rotations.shape} do not fit "
                f"{self.num_joints} joints"
            )

    def joints(self, motion: HumanMotion) -> np.ndarray:
        """World joint positions (N, J, 3) of a motion, joint-only forward kinematics."""
        self._check_motion(motion)
        rest = self.rest_joints(motion.betas)
        parents = self.parents.copy()  # torch warns on read-only arrays
        return smpl_fk.joint_positions(rest, parents, motion.rotations, motion.trans)

    def smplx_forward(
        self, motion: HumanMotion, frames: slice | np.ndarray | list[int] | None = None
    ) -> MeshFrames:
        """Vertices and joints of some frames through smplx's own model (float64), to verify."""
        self._check_motion(motion)
        sel = slice(None) if frames is None else frames
        rot = torch.as_tensor(np.asarray(motion.rotations[sel]), dtype=torch.float64)
        trans = torch.as_tensor(np.asarray(motion.trans[sel]), dtype=torch.float64)
        n = rot.shape[0]
        model = self._smplx_model()
        betas = torch.as_tensor(self.fit_betas(motion.betas), dtype=torch.float64).expand(n, -1)
        params: dict[str, torch.Tensor] = {
            "betas": betas,
            "global_orient": rot[:, 0],
            "body_pose": rot[:, 1:22].reshape(n, -1),
            "transl": trans,
        }
        hands = 22
        if self.model_type == "smplx":
            params.update(jaw_pose=rot[:, 22], leye_pose=rot[:, 23], reye_pose=rot[:, 24])
            params["expression"] = torch.zeros(n, model.num_expression_coeffs, dtype=torch.float64)
            hands = 25
        params["left_hand_pose"] = rot[:, hands : hands + 15].reshape(n, -1)
        params["right_hand_pose"] = rot[:, hands + 15 : hands + 30].reshape(n, -1)
        with torch.no_grad():
            out = model(**params)
        return MeshFrames(out.vertices.numpy(), out.joints.numpy())

    def _smplx_model(self) -> Any:
        """smplx's module for this file, built from cleaned arrays (never smplx's own pickle).

        Only the last one built is kept: a float64 SMPL-X module holds about 130 MB.
        """
        stamp = self.path.stat().st_mtime_ns
        key = (self.path, stamp, self.model_type, self.gender, self.num_betas)
        if _SMPLX_SLOT.get("key") != key:
            _SMPLX_SLOT.clear()
            module = _build_smplx(self.path, self.model_type, self.gender, self.num_betas)
            _SMPLX_SLOT.update(key=key, module=module)
        return _SMPLX_SLOT["module"]


_SMPLX_SLOT: dict[str, Any] = {}


@lru_cache(maxsize=16)
def _load_cached(
    path: Path, mtime_ns: int, model_type: ModelType, gender: str, num_betas: int
) -> BodyModel:
    return BodyModel(path, model_type, gender, read_model_arrays(path), num_betas)


def _smplx_arrays(path: Path, model_type: ModelType) -> dict[str, np.ndarray]:
    """The file's arrays in the layout smplx reads in full: 300 shape (+ 100 expression) columns."""
    data = read_model_arrays(path)
    shapedirs = data["shapedirs"]
    if shapedirs.ndim == 2:
        shapedirs = shapedirs[:, :, None]
    n_shape, e0, e1 = _shape_columns(model_type, shapedirs.shape[2])
    n_vertices = shapedirs.shape[0]

    def padded(block: np.ndarray, width: int) -> np.ndarray:
        pad = np.zeros((n_vertices, 3, width - block.shape[2]), dtype=block.dtype)
        return np.concatenate([block, pad], axis=2)

    blocks = [padded(shapedirs[:, :, :n_shape], SHAPE_SPACE_DIM)]
    if model_type == "smplx":
        blocks.append(padded(shapedirs[:, :, e0:e1], EXPRESSION_SPACE_DIM))
        for key in ("lmk_faces_idx", "lmk_bary_coords"):
            if key not in data:
                raise BodyModelError(f"{path}: missing key {key!r}, which smplx's SMPL-X needs")
    data["shapedirs"] = np.concatenate(blocks, axis=2)
    eye, zeros = np.eye(45, dtype=np.float32), np.zeros(45, dtype=np.float32)
    for side in "lr":
        data.setdefault(f"hands_components{side}", eye)
        data.setdefault(f"hands_mean{side}", zeros)
    data.pop("runlab_synthetic", None)
    return data


def _build_smplx(path: Path, model_type: ModelType, gender: str, num_betas: int) -> Any:
    import smplx
    from smplx.utils import Struct

    data = _smplx_arrays(path, model_type)
    options: dict[str, Any] = dict(
        num_betas=num_betas, use_pca=False, flat_hand_mean=True, dtype=torch.float64, gender=gender
    )
    if model_type == "smplh":
        return smplx.SMPLH(str(path), data_struct=Struct(**data), **options)
    # SMPL-X always reads its own file: give it a clean npz of plain arrays.
    with tempfile.TemporaryDirectory(prefix="runlab-smplx-") as tmp:
        clean = Path(tmp) / f"SMPLX_{gender.upper()}.npz"
        np.savez(clean, allow_pickle=False, **data)
        return smplx.SMPLX(str(clean), ext="npz", **options)


def resolve_body_model_folder(user_folder: Path | None, data_root: Path) -> tuple[Path, bool]:
    """The body-model folder to use and whether it is runlab's synthetic one.

    A user folder must exist. Without one, the synthetic models under
    ``paths.body_models_dir(data_root)`` are used, generated first if missing or out of date.
    """
    from runlab.pipeline.sources.synthetic_body import (
        synthetic_models_current,
        write_synthetic_body_models,
    )

    if user_folder is not None:
        user_folder = Path(user_folder)
        if not user_folder.exists():
            raise BodyModelError(f"body model folder {user_folder} does not exist")
        return user_folder, False
    folder = body_models_dir(Path(data_root))
    if not synthetic_models_current(folder):
        write_synthetic_body_models(folder)
    return folder, True


def body_model_fingerprint(folder: Path) -> str:
    """sha256 over the model files ``folder`` provides (type, gender, content): part of a clip's
    skip key, so adding or replacing a model file retargets the AMASS clips it poses."""
    import hashlib

    from runlab.config import file_sha256

    h = hashlib.sha256()
    for model_type in MODEL_TYPES:
        for gender in GENDERS:
            try:
                path = find_model_file(folder, model_type, gender)  # type: ignore[arg-type]
            except BodyModelError:
                continue
            h.update(f"{model_type}/{gender}:{file_sha256(path)}\n".encode())
    return h.hexdigest()
