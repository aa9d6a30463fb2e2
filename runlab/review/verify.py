"""Checking a written recording: ``rerun rrd verify`` and what the file holds, read back.

The stage verifies every recording it writes, and the tests read the entities back from the file,
so "the recording shows X" is checked against the bytes a viewer would load.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field
from pathlib import Path


class RrdVerifyError(RuntimeError):
    """``rerun rrd verify`` rejected a recording, or the CLI is missing."""


def rerun_cli() -> Path:
    """The ``rerun`` binary shipped in the rerun-sdk wheel (``RERUN_CLI_PATH`` overrides it).

    The binary itself, not the Python ``rerun`` wrapper script, so a process started from it is
    the viewer or server, and stopping it stops that."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        path = Path(override)
    else:
        import rerun_cli

        path = Path(rerun_cli.__file__).parent / "rerun"
    if not path.is_file():
        raise RrdVerifyError(f"no rerun CLI at {path} (is rerun-sdk installed?)")
    return path


def verify_rrd(path: str | Path, timeout_s: float = 120.0) -> None:
    result = subprocess.run(
        [str(rerun_cli()), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    if result.returncode != 0:
        tail = (result.stderr or result.stdout).strip()[-2000:]
        raise RrdVerifyError(f"rerun rrd verify {path} failed ({result.returncode}): {tail}")


@dataclass
class EntityContents:
    """What one entity holds: whether it has static data, how many timed rows, which components."""

    static: bool = False
    rows: int = 0
    components: set[str] = field(default_factory=set)


def rrd_contents(path: str | Path) -> dict[str, EntityContents]:
    """Entity path -> contents of the first recording in an ``.rrd`` file."""
    from rerun.chunk import RrdReader

    out: dict[str, EntityContents] = {}
    for chunk in RrdReader(Path(path)).stream():
        entry = out.setdefault(chunk.entity_path, EntityContents())
        if chunk.is_static:
            entry.static = True
        else:
            entry.rows += chunk.num_rows
        names = chunk.to_record_batch().schema.names
        entry.components.update(n for n in names if ":" in n)
    return out


def rrd_blueprint_count(path: str | Path) -> int:
    from rerun.chunk import RrdReader

    return len(RrdReader(Path(path)).blueprints())
