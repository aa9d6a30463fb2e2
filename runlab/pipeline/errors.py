"""Errors for bad motion input: each names the file, the key (or clip) and the problem."""

from __future__ import annotations

from pathlib import Path


class MotionFileError(ValueError):
    """A motion file cannot be used. ``str()`` reads ``<file>: <key>: <problem>``."""

    def __init__(self, path: str | Path, key: str | None, problem: str):
        self.path = Path(path)
        self.key = key
        self.problem = problem
        where = f"{self.path}" + (f": key {key!r}" if key else "")
        super().__init__(f"{where}: {problem}")


class SkippedFile(Exception):
    """A file that is deliberately not a motion (AMASS ``shape.npz``, ``*_stagei.npz``)."""

    def __init__(self, path: str | Path, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: skipped: {reason}")


class BodyModelError(ValueError):
    """A body-model file or folder cannot be used."""
