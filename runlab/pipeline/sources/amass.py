"""Read AMASS ``.npz`` clips (SMPL-H ``*_poses.npz``, SMPL-X ``*_stageii.npz``) into HumanMotion.

AMASS files are read with ``allow_pickle=False`` and only the keys a motion needs are touched, so
marker keys stored as pickled object arrays (``markers_latent``, ``latent_labels``) are never
unpickled. Every problem with a file is a MotionFileError naming the file and the key; files that
are deliberately not motions (``shape.npz``, ``*_stagei.npz``) raise SkippedFile.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from runlab.pipeline.errors import MotionFileError, SkippedFile
from runlab.pipeline.sources.formats import _checks
from runlab.pipeline.sources.motion import HumanMotion
from runlab.pipeline.sources.npz import READ_ERRORS, open_npz
from runlab.pipeline.sources.skeleton import ModelType, joint_names

FPS_KEYS = ("mocap_framerate", "mocap_frame_rate")  # SMPL-H spelling, SMPL-X spelling
GENDERS = {
    "male": "male",
    "m": "male",
    "female": "female",
    "f": "female",
    "neutral": "neutral",
    "n": "neutral",
}

# SMPL-X parts in the order of ``poses (N, 165)`` and of skeleton.SMPLX_JOINTS.
SMPLX_PARTS = (
    ("root_orient", 3),
    ("pose_body", 63),
    ("pose_jaw", 3),
    ("pose_eye", 6),
    ("pose_hand", 90),
)
SMPLH_PARTS = (("root_orient", 3), ("pose_body", 63), ("pose_hand", 90))
N_BODY = 22  # joints shared by SMPL, SMPL-H and SMPL-X (pelvis .. right_wrist)

# What a pickled NumPy object array needs to rebuild itself; its items must be builtins.
_ARRAY_GLOBALS = frozenset(
    {
        ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "_reconstruct"),
        ("numpy", "ndarray"),
        ("numpy", "dtype"),
    }
)


def is_amass_file(path: Path) -> bool:
    """Detector for the reader registry: AMASS clips are ``.npz`` archives."""
    return path.suffix.lower() == ".npz"


def read_amass(path: str | Path, root: str | Path | None = None) -> HumanMotion:
    """Read one AMASS clip; ``root`` (the dataset folder) makes ``meta['relative_path']``."""
    path = Path(path)
    _skip_by_name(path)
    archive = open_npz(path)
    with archive:
        return _Reader(path, archive, root).motion()


def _skip_by_name(path: Path) -> None:
    name = path.name.lower()
    if name == "shape.npz":
        raise SkippedFile(path, "AMASS subject shape file (betas only, no motion)")
    if name.endswith("_stagei.npz"):
        raise SkippedFile(path, "MoSh stage-i file (shape and marker fit, no motion)")


class _Reader:
    """One open archive; reads and checks only the keys that a motion needs."""

    def __init__(self, path: Path, archive: np.lib.npyio.NpzFile, root: str | Path | None):
        self.path = path
        self.archive = archive
        self.keys = set(archive.files)
        self.root = root
        self.cache: dict[str, np.ndarray] = {}

    # -- raw access -------------------------------------------------------------------------

    def fail(self, key: str | None, problem: str) -> MotionFileError:
        return MotionFileError(self.path, key, problem)

    def raw(self, key: str, text: bool = False) -> np.ndarray:
        """The array under ``key``; object arrays are refused unless ``text`` (then decoded)."""
        if key in self.cache:
            return self.cache[key]
        if key not in self.keys:
            raise self.fail(key, f"missing (the file has: {', '.join(sorted(self.keys))})")
        try:
            value = self.archive[key]
        except ValueError as exc:
            if "allow_pickle" not in str(exc):
                raise self.fail(key, f"cannot be read ({exc})") from exc
            if not text:
                raise self.fail(
                    key, "stored as a pickled object array; runlab does not unpickle motion data"
                ) from exc
            value = self._object_array(key)
        except READ_ERRORS as exc:
            raise self.fail(key, f"corrupt entry in the archive ({exc})") from exc
        self.cache[key] = value
        return value

    def numeric(self, key: str) -> np.ndarray:
        value = self.raw(key)
        if value.dtype.kind not in "biuf":
            raise self.fail(key, f"expected numbers, got dtype {value.dtype}")
        return value.astype(np.float64)

    def text(self, key: str) -> str:
        """A 0-d (or 1-element) string key: unicode, bytes, or a pickled object holding one."""
        value = self.raw(key, text=True)
        if value.size != 1:
            raise self.fail(key, f"expected a single string, got shape {value.shape}")
        item = value.reshape(-1)[0]
        if isinstance(item, bytes):
            item = item.decode("utf-8", errors="replace")
        if not isinstance(item, str):
            raise self.fail(key, f"expected a string, got {type(item).__name__}")
        item = item.strip()
        # str(b'male') written by some converters: "b'male'".
        if len(item) >= 3 and item[:2] in ("b'", 'b"') and item[-1] == item[1]:
            item = item[2:-1]
        return item

    def _object_array(self, key: str) -> np.ndarray:
        """Decode a pickled object array of strings, admitting only NumPy's array rebuilders."""
        members = self.archive.zip
        if members is None:  # NpzFile drops it on close
            raise self.fail(key, "read after the archive was closed")
        try:
            with members.open(f"{key}.npy") as member:
                data = io.BytesIO(member.read())
            version = np.lib.format.read_magic(data)
            if version == (1, 0):
                np.lib.format.read_array_header_1_0(data)
            else:
                np.lib.format.read_array_header_2_0(data)  # 2.0 and 3.0 share the layout
            value = _ArrayOnlyUnpickler(data).load()
        except Exception as exc:  # an untrusted pickle can fail in any way; all mean "bad key"
            raise self.fail(key, f"pickled object array that is not plain text ({exc})") from exc
        if not isinstance(value, np.ndarray):
            raise self.fail(key, f"pickled {type(value).__name__}, expected an array of text")
        return value

    # -- checks -----------------------------------------------------------------------------

    def frames(self, key: str, width: int) -> np.ndarray:
        value = self.numeric(key)
        if value.ndim != 2 or value.shape[1] != width:
            raise self.fail(key, f"expected shape (N, {width}), got {value.shape}")
        return value

    def finite(self, key: str, value: np.ndarray) -> None:
        bad = ~np.isfinite(value).all(axis=tuple(range(1, value.ndim)))
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise self.fail(
                key,
                f"NaN or infinite values in {int(bad.sum())} of {value.shape[0]} frames "
                f"(first at frame {first})",
            )

    # -- fields -----------------------------------------------------------------------------

    def model_type(self) -> tuple[ModelType, str | None]:
        """Model type from ``surface_model_type`` when present, else from the key layout."""
        declared = None
        if "surface_model_type" in self.keys:
            declared = self.text("surface_model_type").lower()
            if declared in ("smplx", "smplh"):
                return declared, declared  # type: ignore[return-value]
            if declared == "smpl" and self._poses_width() in (66, 72):
                return "smplh", declared
            raise self.fail(
                "surface_model_type",
                f"unsupported body model {declared!r} with this layout; runlab reads 'smplh' and "
                "'smplx' (and 'smpl' with poses (N, 72) or (N, 66))",
            )
        if {"pose_jaw", "pose_eye"} & self.keys or self._poses_width() == 165:
            return "smplx", None
        if "poses" not in self.keys and {"root_orient", "pose_body", "pose_hand"} <= self.keys:
            return "smplh", None
        if "poses" not in self.keys:
            raise self.fail("poses", "missing: no pose keys (poses or root_orient/pose_body/...)")
        width = self._poses_width()
        if width in (156, 72, 66):
            return "smplh", None
        raise self.fail(
            "poses",
            f"cannot tell the body model from shape {self._poses_shape()}: expected (N, 156) "
            "SMPL-H, (N, 165) SMPL-X, or SMPL-style (N, 72) / (N, 66)",
        )

    def _poses_shape(self) -> tuple[int, ...] | None:
        return self.raw("poses").shape if "poses" in self.keys else None

    def _poses_width(self) -> int | None:
        shape = self._poses_shape()
        return shape[1] if shape is not None and len(shape) == 2 else None

    def rotations(self, model_type: ModelType) -> tuple[np.ndarray, str, str]:
        """(N, J, 3) axis-angle, the layout name, and the key to blame for frame problems."""
        parts = SMPLX_PARTS if model_type == "smplx" else SMPLH_PARTS
        n_joints = len(joint_names(model_type))
        if all(key in self.keys for key, _ in parts):
            arrays = [self.frames(key, width) for key, width in parts]
            self._same_frames([(key, a) for (key, _), a in zip(parts, arrays, strict=True)])
            for (key, _), a in zip(parts, arrays, strict=True):
                self.finite(key, a)
            rot = np.concatenate(arrays, axis=1).reshape(-1, n_joints, 3)
            return rot, f"{model_type}_parts", parts[0][0]
        if "poses" not in self.keys:
            missing = next(key for key, _ in parts if key not in self.keys)
            raise self.fail(missing, "missing, and there is no 'poses' array to use instead")
        width = 3 * n_joints
        if model_type == "smplh" and self._poses_width() in (66, 72):
            poses = self.frames("poses", self._poses_width() or 0)
            self.finite("poses", poses)
            rot = np.zeros((poses.shape[0], n_joints, 3))
            rot[:, :N_BODY] = poses[:, : 3 * N_BODY].reshape(-1, N_BODY, 3)
            return rot, f"smpl_poses{poses.shape[1]}", "poses"
        poses = self.frames("poses", width)
        self.finite("poses", poses)
        return poses.reshape(-1, n_joints, 3), f"{model_type}_poses{width}", "poses"

    def _same_frames(self, arrays: list[tuple[str, np.ndarray]]) -> None:
        counts = {key: a.shape[0] for key, a in arrays}
        if len(set(counts.values())) > 1:
            listing = ", ".join(f"{k}={n}" for k, n in counts.items())
            key = next(k for k, n in counts.items() if n != arrays[0][1].shape[0])
            raise self.fail(key, f"frame counts differ between keys: {listing}")

    def fps(self) -> tuple[float, str]:
        present = [key for key in FPS_KEYS if key in self.keys]
        if not present:
            raise self.fail(FPS_KEYS[0], f"missing (also looked for {FPS_KEYS[1]!r})")
        values = {}
        for key in present:
            value = self.numeric(key)
            if value.size != 1:
                raise self.fail(key, f"expected a single number, got shape {value.shape}")
            values[key] = float(value.reshape(-1)[0])
        key = present[0]
        if len({*values.values()}) > 1:
            raise self.fail(key, f"the two frame-rate keys disagree: {values}")
        return _checks.frame_rate(self.path, key, values[key]), key

    def betas(self) -> tuple[np.ndarray, int]:
        betas = self.numeric("betas")
        if betas.ndim == 2 and betas.shape[0] == 1:
            betas = betas[0]
        if betas.ndim != 1 or betas.size == 0:
            raise self.fail("betas", f"expected shape (B,), got {betas.shape}")
        if not np.isfinite(betas).all():
            raise self.fail("betas", "NaN or infinite shape coefficients")
        stored = betas.size
        if "num_betas" in self.keys:
            num = self.numeric("num_betas").reshape(-1)
            if num.size != 1 or not (np.isfinite(num[0]) and num[0] == np.round(num[0])):
                raise self.fail("num_betas", f"expected one integer, got {num.tolist()}")
            n = int(num[0])
            if not 0 < n <= stored:
                raise self.fail("num_betas", f"says {n} but 'betas' holds {stored} coefficients")
            betas = betas[:n]
        return betas, stored

    def gender(self) -> str:
        raw = self.text("gender")
        gender = GENDERS.get(raw.lower())
        if gender is None:
            raise self.fail("gender", f"unknown gender {raw!r} (expected male, female or neutral)")
        return gender

    def relative_path(self) -> str:
        if self.root is not None:
            try:
                return self.path.resolve().relative_to(Path(self.root).resolve()).as_posix()
            except ValueError:
                pass
        return self.path.name

    # -- the motion -------------------------------------------------------------------------

    def motion(self) -> HumanMotion:
        if not ({"poses", "trans", "root_orient"} & self.keys) and "betas" in self.keys:
            raise SkippedFile(self.path, "shape-only file (betas but no poses or trans)")
        model_type, declared = self.model_type()
        rotations, layout, pose_key = self.rotations(model_type)
        trans = self.frames("trans", 3)
        self._same_frames([(pose_key, rotations), ("trans", trans)])
        self.finite("trans", trans)
        _checks.require_frames(self.path, "trans", trans.shape[0])
        fps, fps_key = self.fps()
        betas, stored = self.betas()
        meta: dict[str, Any] = {
            "format": f"amass_{model_type}",
            "relative_path": self.relative_path(),
            "layout": layout,
            "surface_model_type": declared,
            "fps_key": fps_key,
            "num_betas": int(betas.size),
            "betas_stored": int(stored),
            "dmpls": "dmpls" in self.keys,
            "keys": sorted(self.keys),
        }
        if layout.startswith("smpl_poses"):
            meta["note"] = "SMPL-style poses: 22 body joints kept, SMPL-H hand joints set to zero"
        return HumanMotion(
            source=self.path,
            model_type=model_type,
            fps=fps,
            trans=trans,
            rotations=rotations,
            betas=betas,
            gender=self.gender(),
            meta=meta,
        )


class _ArrayOnlyUnpickler(pickle.Unpickler):
    """Rebuilds a NumPy object array of builtins; any other class or function is refused."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ARRAY_GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}")
