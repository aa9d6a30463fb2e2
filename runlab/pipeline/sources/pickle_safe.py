"""Read pickle files without letting them run code.

Official SMPL-family ``.pkl`` model files and GMR motion files are pickles. ``pickle.load`` would
execute whatever a file names (``os.system``, ``builtins.eval``...), so runlab reads them with an
unpickler that admits only NumPy array reconstruction and a few inert builtins. Two foreign kinds of
object are recognised and turned into plain arrays instead of being imported:

- ``chumpy`` objects (official SMPL files store ``shapedirs`` as ``chumpy.ch.Ch``; chumpy does not
  import on current NumPy): a chumpy object pickles its value under the state key ``'x'``;
- ``scipy.sparse`` CSC/CSR matrices (the official ``J_regressor``): rebuilt through scipy's public
  constructor from their stored arrays and densified.

Every value of the result is therefore built from NumPy arrays, builtins and containers only.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy._core.multiarray as _multiarray
import numpy._core.numeric as _numeric

# (module, name) globals that may be looked up. Python 2 names (``copy_reg``, ``__builtin__``) are
# listed explicitly because overriding ``find_class`` bypasses pickle's own name fixing.
_NUMPY_GLOBALS: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
}
for _mod in ("numpy.core", "numpy._core"):
    _NUMPY_GLOBALS[(f"{_mod}.multiarray", "_reconstruct")] = _multiarray._reconstruct
    _NUMPY_GLOBALS[(f"{_mod}.multiarray", "scalar")] = _multiarray.scalar
    # numpy's stub of ``numeric`` leaves out this private rebuilder its pickles name
    _NUMPY_GLOBALS[(f"{_mod}.numeric", "_frombuffer")] = _numeric._frombuffer  # type: ignore[attr-defined]

_SAFE_BUILTINS = (
    "object", "set", "frozenset", "list", "dict", "tuple", "complex", "slice", "bytearray", "bytes",
    "str", "int", "float", "bool", "range",
)  # fmt: skip


def _builtin_globals() -> dict[tuple[str, str], Any]:
    import builtins
    import codecs
    import copyreg

    table: dict[tuple[str, str], Any] = {}
    for module in ("builtins", "__builtin__"):
        for name in _SAFE_BUILTINS:
            table[(module, name)] = getattr(builtins, name)
    # Python 3 pickles bytes (protocol < 3) as _codecs.encode(str, 'latin1'): a pure transform.
    table[("_codecs", "encode")] = codecs.encode
    table[("codecs", "encode")] = codecs.encode
    # Protocol 0/1 object reconstruction; its class argument passes through find_class itself.
    # (typeshed leaves the private ``copyreg._reconstructor`` out, hence the ignores)
    table[("copyreg", "_reconstructor")] = copyreg._reconstructor  # type: ignore[attr-defined]
    table[("copy_reg", "_reconstructor")] = copyreg._reconstructor  # type: ignore[attr-defined]
    return table


_ALLOWED: dict[tuple[str, str], Any] = {**_NUMPY_GLOBALS, **_builtin_globals()}


class _Placeholder:
    """Stands in for a foreign class; records its pickled state, never runs its code."""

    origin: ClassVar[str] = ""

    def __new__(cls, *args: Any, **kwargs: Any) -> _Placeholder:
        obj = super().__new__(cls)
        obj.__dict__["_state"] = None
        return obj

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        self.__dict__["_state"] = state

    def state_dict(self) -> dict[str, Any]:
        state = self.__dict__["_state"]
        if isinstance(state, tuple) and len(state) == 2:  # (dict state, slot state)
            merged: dict[str, Any] = {}
            for part in state:
                if isinstance(part, dict):
                    merged.update(part)
            return merged
        return state if isinstance(state, dict) else {}


class _ChumpyPlaceholder(_Placeholder):
    """A chumpy object; its value is the array stored under ``'x'``."""


class _SparsePlaceholder(_Placeholder):
    """A scipy.sparse CSC/CSR matrix; ``fmt`` is ``'csc'`` or ``'csr'``."""

    fmt: ClassVar[str] = "csc"


_placeholder_classes: dict[tuple[str, str], type[_Placeholder]] = {}


def _placeholder_for(module: str, name: str) -> type[_Placeholder] | None:
    key = (module, name)
    if key in _placeholder_classes:
        return _placeholder_classes[key]
    cls: type[_Placeholder] | None = None
    if module == "chumpy" or module.startswith("chumpy."):
        cls = type(name, (_ChumpyPlaceholder,), {"origin": f"{module}.{name}"})
    elif module.startswith("scipy.sparse") and name in (
        "csc_matrix",
        "csr_matrix",
        "csc_array",
        "csr_array",
    ):
        cls = type(name, (_SparsePlaceholder,), {"origin": f"{module}.{name}", "fmt": name[:3]})
    if cls is not None:
        _placeholder_classes[key] = cls
    return cls


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: Any, path: Path):
        super().__init__(file, encoding="latin1")
        self._path = path

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ALLOWED:
            return _ALLOWED[(module, name)]
        placeholder = _placeholder_for(module, name)
        if placeholder is not None:
            return placeholder
        raise pickle.UnpicklingError(
            f"{self._path}: refused to load global '{module}.{name}': only NumPy arrays, "
            "chumpy values, scipy sparse matrices and plain builtins are allowed in pickles"
        )


def _to_array(obj: _Placeholder, path: Path) -> np.ndarray:
    state = obj.state_dict()
    if isinstance(obj, _SparsePlaceholder):
        import scipy.sparse as sp

        try:
            shape = state.get("_shape", state.get("shape"))
            if shape is None:
                raise KeyError("_shape")
            parts = (
                np.asarray(state["data"]),
                np.asarray(state["indices"]),
                np.asarray(state["indptr"]),
            )
            build = sp.csc_matrix if obj.fmt == "csc" else sp.csr_matrix
            return np.asarray(build(parts, shape=tuple(shape)).toarray())
        except (KeyError, TypeError, ValueError) as exc:
            raise pickle.UnpicklingError(
                f"{path}: cannot rebuild sparse matrix {obj.origin} from its state: {exc}"
            ) from exc
    if "x" not in state:
        raise pickle.UnpicklingError(
            f"{path}: chumpy object {obj.origin} has no stored value 'x' (only plain chumpy "
            "values can be read, not chumpy expressions)"
        )
    value = _convert(state["x"], path)
    return np.asarray(value)


def _convert(obj: Any, path: Path) -> Any:
    """Replace every placeholder, however deeply nested in containers, by its array."""
    if isinstance(obj, _Placeholder):
        return _to_array(obj, path)
    if isinstance(obj, dict):
        return {k: _convert(v, path) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_convert(v, path) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_convert(v, path) for v in obj)
    return obj


def load_pickle(path: str | Path) -> Any:
    """Load a pickle whose content is arrays, builtins and containers (dicts for model files).

    Raises ``pickle.UnpicklingError`` naming the file and the refused global for anything else; the
    refused object is never constructed.
    """
    path = Path(path)
    with path.open("rb") as f:
        try:
            raw = _RestrictedUnpickler(f, path).load()
        except pickle.UnpicklingError as exc:
            if str(path) in str(exc):  # a refused global: the message is complete
                raise
            raise pickle.UnpicklingError(f"{path}: not a readable pickle: {exc}") from exc
        except (EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
            raise pickle.UnpicklingError(f"{path}: not a readable pickle: {exc}") from exc
    return _convert(raw, path)
