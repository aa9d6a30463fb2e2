"""Walk a motion folder, read every file, and report which are usable, broken or not motions.

A scan never stops at a bad file: a person fixing a dataset wants the whole list at once. Readers
are found through a small registry so that other source formats (BVH, G1 CSV) plug in later with
``register_reader`` and no change here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from runlab.pipeline.errors import MotionFileError, SkippedFile
from runlab.pipeline.sources.amass import is_amass_file, read_amass

Detector = Callable[[Path], bool]
Reader = Callable[[Path], Any]

# First matching detector wins; readers raise MotionFileError or SkippedFile for bad input.
READERS: list[tuple[Detector, Reader]] = [(is_amass_file, read_amass)]


def register_reader(detector: Detector, reader: Reader, *, first: bool = False) -> None:
    """Add a source format; ``first`` puts it ahead of the existing ones (to override them)."""
    entry = (detector, reader)
    if first:
        READERS.insert(0, entry)
    else:
        READERS.append(entry)


def find_reader(path: Path) -> Reader | None:
    """The reader of the first detector that claims ``path``, or None."""
    return next((reader for detect, reader in READERS if detect(path)), None)


@dataclass
class ScanReport:
    """Outcome of reading every file under ``folder``, each list in sorted path order."""

    folder: Path
    motions: list[Path] = field(default_factory=list)
    errors: list[MotionFileError] = field(default_factory=list)
    skipped: list[SkippedFile] = field(default_factory=list)

    @property
    def n_files(self) -> int:
        return len(self.motions) + len(self.errors) + len(self.skipped)

    def _rel(self, path: Path) -> str:
        try:
            return path.relative_to(self.folder).as_posix()
        except ValueError:
            return str(path)

    def format_report(self) -> str:
        """A plain-text summary for a person: counts, then one line per problem or skip."""
        lines = [
            f"{self.folder}: {self.n_files} files, {len(self.motions)} readable, "
            f"{len(self.errors)} with errors, {len(self.skipped)} skipped"
        ]
        if self.errors:
            lines.append("errors:")
            for err in self.errors:
                key = f" [{err.key}]" if err.key else ""
                lines.append(f"  {self._rel(err.path)}{key}: {err.problem}")
        if self.skipped:
            lines.append("skipped:")
            lines += [f"  {self._rel(s.path)}: {s.reason}" for s in self.skipped]
        return "\n".join(lines)


def _candidates(folder: Path, patterns: Iterable[str]) -> list[Path]:
    found = {p for pattern in patterns for p in folder.rglob(pattern) if p.is_file()}
    return sorted(found, key=lambda p: p.relative_to(folder).as_posix())


def scan_folder(folder: str | Path, patterns: tuple[str, ...] = ("*.npz",)) -> ScanReport:
    """Read every file matching ``patterns`` below ``folder`` (recursively) and sort the results."""
    folder = Path(folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"motion folder {folder} does not exist or is not a folder")
    report = ScanReport(folder=folder)
    for path in _candidates(folder, patterns):
        reader = find_reader(path)
        if reader is None:
            report.skipped.append(SkippedFile(path, "no registered reader for this file type"))
            continue
        try:
            reader(path)
        except MotionFileError as err:
            report.errors.append(err)
        except SkippedFile as skip:
            report.skipped.append(skip)
        else:
            report.motions.append(path)
    return report
