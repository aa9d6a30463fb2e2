"""The restricted unpickler: arrays in, code never runs, chumpy and sparse become arrays."""

from __future__ import annotations

import builtins
import os
import pickle
import re
import subprocess
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from runlab.pipeline.sources.pickle_safe import load_pickle


class _Evil:
    """Pickles as a call of ``func(*args)``: what a malicious model file would contain."""

    def __init__(self, func, args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _evil_calls(marker: Path) -> dict[str, tuple]:
    return {
        "os.system": (os.system, (f"touch {marker}",)),
        "builtins.exec": (builtins.exec, (f"open({str(marker)!r}, 'w').close()",)),
        "builtins.eval": (builtins.eval, (f"open({str(marker)!r}, 'w')",)),
        "subprocess": (subprocess.check_call, (["touch", str(marker)],)),
    }


class _Ch:
    """Like a chumpy value: its pickled state holds the array under 'x'."""

    def __init__(self, x):
        self.x = np.asarray(x, dtype=np.float64)
        self._dirty_vars = set()
        self._depends_on_deps = {}


class _Select:
    """Like a chumpy expression: no stored value."""

    def __init__(self):
        self.a, self.idxs = np.zeros(3), np.arange(2)


@contextmanager
def fake_chumpy() -> Iterator[tuple[type, type]]:
    """Stand-ins ``chumpy.ch.Ch`` / ``chumpy.reordering.Select`` to write pickles with; they are
    gone from ``sys.modules`` before anything is loaded."""
    modules = {
        name: types.ModuleType(name) for name in ("chumpy", "chumpy.ch", "chumpy.reordering")
    }
    for cls, module in ((_Ch, "chumpy.ch"), (_Select, "chumpy.reordering")):
        name = cls.__name__.lstrip("_")
        fake = type(name, (cls,), {"__module__": module, "__qualname__": name})
        setattr(modules[module], name, fake)
    saved = {k: sys.modules.get(k) for k in modules}
    sys.modules.update(modules)
    try:
        yield modules["chumpy.ch"].Ch, modules["chumpy.reordering"].Select
    finally:
        for key, value in saved.items():
            if value is None:
                sys.modules.pop(key, None)
            else:
                sys.modules[key] = value


def _write(path: Path, obj, protocol: int = 2) -> Path:
    path.write_bytes(pickle.dumps(obj, protocol=protocol))
    return path


@pytest.mark.parametrize("name", ["os.system", "builtins.exec", "builtins.eval", "subprocess"])
@pytest.mark.parametrize("protocol", [0, 2, 5])
def test_malicious_pickle_is_refused_and_never_runs(tmp_path, name, protocol):
    marker = tmp_path / "pwned"
    func, args = _evil_calls(marker)[name]
    payload = {"v_template": np.zeros((3, 3)), "evil": _Evil(func, args)}
    path = _write(tmp_path / "model.pkl", payload, protocol)
    with pytest.raises(pickle.UnpicklingError) as info:
        load_pickle(path)
    message = str(info.value)
    assert str(path) in message
    assert "refused" in message and func.__name__ in message
    assert not marker.exists()


@pytest.mark.parametrize(
    ("raw", "refused"),
    [
        (b"cposix\nsystem\n(S'touch {m}'\ntR.", "posix.system"),
        (b'c__builtin__\neval\n(S\'open("{m}", "w")\'\ntR.', "__builtin__.eval"),
        (b"cbuiltins\ngetattr\n(cbuiltins\nobject\nS'__subclasses__'\ntR.", "builtins.getattr"),
        (
            b"ccopyreg\n_reconstructor\n(cos\n_wrap_close\nc__builtin__\nobject\nNtR.",
            "os._wrap_close",
        ),
    ],
)
def test_hand_written_exploits_are_refused(tmp_path, raw, refused):
    marker = tmp_path / "pwned"
    path = tmp_path / "raw.pkl"
    path.write_bytes(raw.replace(b"{m}", str(marker).encode()))
    with pytest.raises(pickle.UnpicklingError, match=re.escape(refused)):
        load_pickle(path)
    assert not marker.exists()


def test_fake_chumpy_objects_load_as_arrays(tmp_path):
    shapedirs = np.random.default_rng(0).normal(size=(5, 3, 4))
    dense = np.array([[0.5, 0.0, 0.5], [0.0, 1.0, 0.0]])
    with fake_chumpy() as (Ch, _):
        model = {
            "shapedirs": Ch(shapedirs),
            "nested": [Ch([1.0, 2.0]), (Ch(3.0),)],
            "J_regressor": sp.csc_matrix(dense),
            "f": np.arange(6, dtype=np.uint32).reshape(2, 3),
            "bs_style": "lbs",
        }
        paths = [_write(tmp_path / f"p{p}.pkl", model, p) for p in (0, 1, 2, 4)]
    assert "chumpy" not in sys.modules and "chumpy.ch" not in sys.modules
    for path in paths:
        data = load_pickle(path)
        assert isinstance(data["shapedirs"], np.ndarray)
        np.testing.assert_array_equal(data["shapedirs"], shapedirs)
        np.testing.assert_array_equal(data["nested"][0], [1.0, 2.0])
        assert data["nested"][1][0] == 3.0
        assert isinstance(data["J_regressor"], np.ndarray)
        np.testing.assert_array_equal(data["J_regressor"], dense)
        assert data["f"].dtype == np.uint32 and data["bs_style"] == "lbs"
    assert "chumpy" not in sys.modules


def test_chumpy_expression_without_value_is_a_clear_error(tmp_path):
    with fake_chumpy() as (_, Select):
        path = _write(tmp_path / "expr.pkl", {"x": Select()})
    with pytest.raises(pickle.UnpicklingError, match=r"chumpy\.reordering\.Select"):
        load_pickle(path)


@pytest.mark.parametrize("protocol", [0, 2, 3, 4, 5])
def test_plain_numpy_dict_round_trips(tmp_path, protocol):
    rng = np.random.default_rng(1)
    data = {
        "root_pos": rng.normal(size=(7, 3)).astype(np.float32),
        "dof_pos": rng.normal(size=(7, 29)),
        "index": np.arange(5, dtype=np.int64),
        "flags": np.array([True, False]),
        "name": np.array("walk"),
        "fps": 30,
        "scale": np.float64(1.5),
        "tags": ["a", "b"],
        "raw": b"\x00\x01",
        "empty": np.zeros((0, 3)),
        "fortran": np.asfortranarray(rng.normal(size=(3, 4))),
    }
    loaded = load_pickle(_write(tmp_path / "motion.pkl", data, protocol))
    assert loaded.keys() == data.keys()
    for key, value in data.items():
        if isinstance(value, np.ndarray):
            assert loaded[key].dtype == value.dtype
            np.testing.assert_array_equal(loaded[key], value)
        else:
            assert loaded[key] == value


def test_not_a_pickle_names_the_file(tmp_path):
    path = tmp_path / "broken.pkl"
    path.write_bytes(b"\x80\x02}q\x00(X")
    with pytest.raises(pickle.UnpicklingError, match=r"broken\.pkl"):
        load_pickle(path)


def _tiny_pickles() -> dict[str, bytes]:
    """Pickles of a few dozen bytes that ask for about 1 GB."""
    import struct

    from numpy._core.multiarray import _reconstruct

    giga = 10**9
    return {
        "declared bytes": b"\x80\x04\x8e" + struct.pack("<Q", giga) + b".",
        "declared string": b"\x80\x04\x8d" + struct.pack("<Q", giga) + b".",
        "bytearray(n)": pickle.dumps(_Evil(bytearray, (giga,)), protocol=2),
        "list(range(n))": pickle.dumps(_Evil(list, (range(giga // 8),)), protocol=4),
        "empty array": pickle.dumps(
            _Evil(_reconstruct, (np.ndarray, (giga // 8,), np.dtype("f8"))), protocol=2
        ),
    }


@pytest.mark.parametrize("kind", list(_tiny_pickles()))
def test_a_tiny_pickle_cannot_allocate_a_gigabyte(tmp_path, kind):
    import tracemalloc

    data = _tiny_pickles()[kind]
    assert len(data) < 200
    path = _write_bytes(tmp_path / "tiny.pkl", data)
    tracemalloc.start()
    try:
        with pytest.raises(pickle.UnpicklingError, match=r"tiny\.pkl: (refused|not a readable)"):
            load_pickle(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20, f"{kind}: peak {peak / 2**20:.0f} MiB"


def test_a_large_legitimate_array_is_within_budget(tmp_path):
    big = np.random.default_rng(0).normal(size=(2_000_000,))  # 16 MB, more than the floor
    loaded = load_pickle(_write(tmp_path / "big.pkl", {"x": big}, 4))
    np.testing.assert_array_equal(loaded["x"], big)


def _write_bytes(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path
