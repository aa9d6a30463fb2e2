"""File integrity: every data file against the sha256 recorded by the commit that added it.

Reads check each file of the version they read once per process (re-checked when the file's size
or modification time changes); ``store verify`` re-hashes everything.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from runlab.datasets import delta_log
from runlab.datasets.errors import IntegrityError
from runlab.datasets.files import file_sha256

# (absolute path, size, mtime_ns) -> sha256 already checked in this process.
_CHECKED: dict[tuple[str, int, int], str] = {}


@dataclass(frozen=True)
class FileCheck:
    table: str
    path: str
    status: str  # "ok" | "corrupt" | "missing" | "size" | "unrecorded"
    expected: str | None = None
    actual: str | None = None

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "unrecorded")

    def describe(self) -> str:
        if self.status == "corrupt":
            actual, expected = (self.actual or "")[:16], (self.expected or "")[:16]
            return (
                f"{self.table}/{self.path}: sha256 {actual}… does not match the "
                f"recorded {expected}… (file corrupted or replaced)"
            )
        if self.status == "missing":
            return f"{self.table}/{self.path}: file missing"
        if self.status == "size":
            return (
                f"{self.table}/{self.path}: size {self.actual} differs from the recorded "
                f"{self.expected}"
            )
        if self.status == "unrecorded":
            return f"{self.table}/{self.path}: no recorded sha256 (not written by runlab)"
        return f"{self.table}/{self.path}: ok"


def check_file(
    table: str,
    table_root: Path,
    active: delta_log.ActiveFile,
    expected: str | None,
    use_cache: bool = True,
) -> FileCheck:
    path = table_root / active.path
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return FileCheck(table, active.path, "missing", expected)
    if st.st_size != active.size:
        return FileCheck(table, active.path, "size", str(active.size), str(st.st_size))
    if expected is None:
        return FileCheck(table, active.path, "unrecorded")
    key = (str(path), st.st_size, st.st_mtime_ns)
    actual = _CHECKED.get(key) if use_cache else None
    if actual is None:
        actual = file_sha256(path)
    if actual != expected:
        _CHECKED.pop(key, None)
        return FileCheck(table, active.path, "corrupt", expected, actual)
    _CHECKED[key] = actual
    return FileCheck(table, active.path, "ok", expected, actual)


def check_files(
    table: str,
    uri: str,
    files: dict[str, delta_log.ActiveFile],
    recorded: dict[str, str],
    use_cache: bool = True,
) -> list[FileCheck]:
    root = Path(uri)
    return [
        check_file(table, root, active, recorded.get(path), use_cache)
        for path, active in sorted(files.items())
    ]


def raise_on_failure(checks: list[FileCheck], what: str) -> None:
    bad = [c for c in checks if not c.ok]
    if bad:
        lines = "\n  ".join(c.describe() for c in bad[:10])
        more = f"\n  … and {len(bad) - 10} more" if len(bad) > 10 else ""
        raise IntegrityError(
            f"{what}: {len(bad)} data file(s) failed their integrity check:\n  {lines}{more}\n"
            "Run `runlab store verify --all` for the full report; restore the files from a backup "
            "or re-run the stage that wrote them."
        )


def untracked_files(uri: str, recorded: dict[str, str], referenced: set[str]) -> list[str]:
    """Parquet files in the table folder that no commit references (debris of killed writers)."""
    root = Path(uri)
    if not root.is_dir():
        return []
    known = set(recorded) | referenced
    return sorted(p.name for p in root.glob("*.parquet") if p.name not in known)
