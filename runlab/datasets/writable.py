"""Can a store be written here? Checked before a long write starts, not at its first commit.

A retarget run may spend hours of IK before its first commit; a store path that is a file, a
read-only folder or a full disk should stop it in the first second with one line that says what
to fix, not after the work is done.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from runlab.datasets.errors import StoreError


def _existing_ancestor(path: Path) -> Path:
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path


def check_store_writable(root: Path, min_free_mb: float) -> None:
    """Raise ``StoreError`` if ``root`` cannot take a commit: not a folder, not writable, or
    less than ``min_free_mb`` MiB free on its file system."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise StoreError(f"store path {root} is a file, not a folder: give --store a folder")
    base = _existing_ancestor(root)
    if not base.is_dir():
        raise StoreError(f"store path {root}: {base} is a file, not a folder")
    try:  # os.access says yes to root on a read-only mount; a real file says the truth
        fd, probe = tempfile.mkstemp(prefix=".runlab-write-probe-", dir=base)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise StoreError(
            f"store {root} is not writable ({base}: {exc.strerror or exc}); choose another "
            "--store or fix its permissions"
        ) from None
    free_mb = shutil.disk_usage(base).free / 2**20
    if free_mb < min_free_mb:
        raise StoreError(
            f"store {root}: only {free_mb:.0f} MiB free on its disk, less than the "
            f"{min_free_mb:g} MiB a write needs ([batches] min_free_mb in assets/store.toml)"
        )
