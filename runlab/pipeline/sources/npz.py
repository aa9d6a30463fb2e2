"""Opening ``.npz`` motion files without ever unpickling, with errors that name the file."""

from __future__ import annotations

import zipfile
import zlib
from pathlib import Path

import numpy as np

from runlab.pipeline.errors import MotionFileError

# What a damaged or foreign archive raises while it is opened or a member is read.
READ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, KeyError)


def open_npz(path: Path) -> np.lib.npyio.NpzFile:
    """The archive, opened with ``allow_pickle=False``; use it as a context manager."""
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise MotionFileError(path, None, "file not found") from None
    except READ_ERRORS as exc:
        raise MotionFileError(path, None, f"not a readable npz archive ({exc})") from exc
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise MotionFileError(path, None, "is a single .npy array, not an npz archive of keys")
    return archive
