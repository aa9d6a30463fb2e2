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

A pickle is also a program that can ask for memory: a few bytes may declare a 1 GB string or call
``bytearray(10**9)``. The reader first walks the opcodes (every declared length must fit in the
file), then counts what the admitted constructors would allocate against a budget proportional to
the file's size (``memory_budget``), and refuses the file before allocating past it.
"""

from __future__ import annotations

import io
import pickle
import pickletools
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

BUDGET_FLOOR_BYTES = 16 * 2**20  # what any small file may allocate (dicts, a small dense matrix)
BUDGET_PER_FILE_BYTE = 8  # arrays are stored in the file; densifying a sparse matrix grows them
_SIZE_LIMITED = ("bytes", "bytearray", "list", "tuple", "set", "frozenset", "dict")


def memory_budget(file_bytes: int) -> int:
    """Bytes a pickle of ``file_bytes`` may allocate while it is read."""
    return BUDGET_FLOOR_BYTES + BUDGET_PER_FILE_BYTE * file_bytes


class _Budget:
    """Counts bytes the admitted constructors are asked to allocate; refuses past the limit."""

    def __init__(self, path: Path, limit: int):
        self.path, self.limit, self.used = path, limit, 0

    def take(self, nbytes: int, what: str) -> None:
        self.used += max(int(nbytes), 0)
        if self.used > self.limit:
            raise pickle.UnpicklingError(
                f"{self.path}: refused: {what} would make a {self.path.stat().st_size}-byte "
                f"pickle allocate more than {self.limit / 2**20:.0f} MiB"
            )


def _requested_bytes(args: tuple[Any, ...]) -> int:
    """What a container or bytes constructor allocates for its first argument, when that is
    not already a materialised object of the file: an int size or a lazy range."""
    if not args:
        return 0
    first = args[0]
    if isinstance(first, bool):
        return 0
    if isinstance(first, int):
        return first
    if isinstance(first, range):
        return 8 * len(first)
    return 0


def _array_bytes(shape: Any, dtype: Any) -> int:
    try:
        count = int(np.prod(np.asarray(shape, dtype=np.int64).reshape(-1), dtype=np.float64))
        return count * np.dtype(dtype).itemsize
    except (TypeError, ValueError, OverflowError):
        return 0


def _metered(key: tuple[str, str], target: Any, budget: _Budget) -> Any:
    """``target`` wrapped so that what it would allocate is charged to ``budget`` first."""
    module, name = key
    if name == "_reconstruct":

        def reconstruct(subtype: Any, shape: Any, dtype: Any) -> Any:
            budget.take(_array_bytes(shape, dtype), f"an array of shape {shape}")
            return target(subtype, shape, dtype)

        return reconstruct
    if name == "_reconstructor":

        def reconstructor(cls: Any, base: Any, state: Any) -> Any:
            budget.take(_requested_bytes((state,)), f"{getattr(base, '__name__', base)}({state!r})")
            return target(cls, base, state)

        return reconstructor
    if name == "encode":

        def encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> Any:
            if str(encoding).replace("-", "").lower() not in ("latin1", "utf8"):
                raise pickle.UnpicklingError(f"{budget.path}: refused codec {encoding!r}")
            return target(obj, encoding, errors)

        return encode
    if name in _SIZE_LIMITED and module in ("builtins", "__builtin__"):

        def construct(*args: Any, **kwargs: Any) -> Any:
            budget.take(_requested_bytes(args), f"{name}({args[0]!r})" if args else name)
            return target(*args, **kwargs)

        return construct
    return target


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
    def __init__(self, file: Any, path: Path, budget: _Budget):
        super().__init__(file, encoding="latin1")
        self._path = path
        self._budget = budget

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ALLOWED:
            return _metered((module, name), _ALLOWED[(module, name)], self._budget)
        placeholder = _placeholder_for(module, name)
        if placeholder is not None:
            return placeholder
        raise pickle.UnpicklingError(
            f"{self._path}: refused to load global '{module}.{name}': only NumPy arrays, "
            "chumpy values, scipy sparse matrices and plain builtins are allowed in pickles"
        )


def _to_array(obj: _Placeholder, path: Path, budget: _Budget) -> np.ndarray:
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
            budget.take(_array_bytes(tuple(shape), np.float64), f"a dense {tuple(shape)} matrix")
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
    value = _convert(state["x"], path, budget)
    return np.asarray(value)


def _convert(obj: Any, path: Path, budget: _Budget) -> Any:
    """Replace every placeholder, however deeply nested in containers, by its array."""
    if isinstance(obj, _Placeholder):
        return _to_array(obj, path, budget)
    if isinstance(obj, dict):
        return {k: _convert(v, path, budget) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_convert(v, path, budget) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_convert(v, path, budget) for v in obj)
    return obj


def _check_declared_lengths(data: bytes, path: Path) -> None:
    """Walk the opcodes without building anything: a string, bytes or frame whose declared
    length runs past the end of the file is refused here, before the unpickler would allocate
    the declared size."""
    try:
        for _ in pickletools.genops(data):
            pass
    except (ValueError, EOFError) as exc:
        raise pickle.UnpicklingError(f"{path}: not a readable pickle: {exc}") from exc


def load_pickle(path: str | Path) -> Any:
    """Load a pickle whose content is arrays, builtins and containers (dicts for model files).

    Raises ``pickle.UnpicklingError`` naming the file and the refused global for anything else; the
    refused object is never constructed.
    """
    path = Path(path)
    data = path.read_bytes()
    _check_declared_lengths(data, path)
    budget = _Budget(path, memory_budget(len(data)))
    with io.BytesIO(data) as f:
        try:
            raw = _RestrictedUnpickler(f, path, budget).load()
        except pickle.UnpicklingError as exc:
            if str(path) in str(exc):  # a refused global: the message is complete
                raise
            raise pickle.UnpicklingError(f"{path}: not a readable pickle: {exc}") from exc
        except (EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
            raise pickle.UnpicklingError(f"{path}: not a readable pickle: {exc}") from exc
    return _convert(raw, path, budget)
