"""scan_folder reads a whole AMASS-like tree and keeps going past every kind of bad file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from runlab.pipeline.errors import MotionFileError, SkippedFile
from runlab.pipeline.sources import scan
from runlab.pipeline.sources.scan import READERS, ScanReport, register_reader, scan_folder


def smplh(n: int = 10) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(n)
    return {
        "trans": rng.normal(size=(n, 3)),
        "gender": np.array("female"),
        "mocap_framerate": np.array(100.0),
        "betas": np.zeros(16),
        "dmpls": np.zeros((n, 8)),
        "poses": rng.normal(scale=0.2, size=(n, 156)),
    }


def smplx(n: int = 10) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(n + 1)
    return {
        "trans": rng.normal(size=(n, 3)),
        "gender": np.array(b"male"),
        "surface_model_type": np.array("smplx"),
        "mocap_frame_rate": np.array(120.0),
        "betas": np.zeros(16),
        "num_betas": np.array(16),
        "poses": rng.normal(scale=0.2, size=(n, 165)),
        "latent_labels": np.array(["a", 1], dtype=object),
    }


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    root = tmp_path / "amass"
    (root / "CMU" / "01").mkdir(parents=True)
    (root / "CMU" / "02").mkdir(parents=True)
    (root / "SFU" / "0005").mkdir(parents=True)
    np.savez(root / "CMU" / "01" / "01_01_poses.npz", **smplh())
    np.savez(root / "CMU" / "02" / "02_01_poses.npz", **smplh(20))
    np.savez(root / "SFU" / "0005" / "walk_stageii.npz", **smplx())
    nan = smplh()
    nan["trans"][4] = np.nan
    np.savez(root / "CMU" / "01" / "01_02_poses.npz", **nan)
    (root / "CMU" / "01" / "01_03_poses.npz").write_bytes(b"PK\x03\x04 truncated")
    np.savez(root / "CMU" / "01" / "shape.npz", betas=np.zeros(16), gender=np.array("male"))
    np.savez(root / "SFU" / "0005" / "walk_stagei.npz", betas=np.zeros(16))
    (root / "CMU" / "notes.txt").write_text("not a motion")
    return root


def test_scan_reports_every_file_and_keeps_going(tree: Path) -> None:
    report = scan_folder(tree)
    rel = [p.relative_to(tree).as_posix() for p in report.motions]
    assert rel == ["CMU/01/01_01_poses.npz", "CMU/02/02_01_poses.npz", "SFU/0005/walk_stageii.npz"]
    errors = {e.path.name: e for e in report.errors}
    assert set(errors) == {"01_02_poses.npz", "01_03_poses.npz"}
    assert errors["01_02_poses.npz"].key == "trans" and "1 of 10 frames" in str(
        errors["01_02_poses.npz"]
    )
    assert errors["01_03_poses.npz"].key is None
    assert [s.path.name for s in report.skipped] == ["shape.npz", "walk_stagei.npz"]
    assert report.n_files == 7


def test_scan_is_sorted_and_deterministic(tree: Path) -> None:
    first, second = scan_folder(tree), scan_folder(tree)
    assert first.motions == second.motions == sorted(first.motions)
    assert [e.path for e in first.errors] == [e.path for e in second.errors]


def test_format_report_names_each_problem(tree: Path) -> None:
    text = scan_folder(tree).format_report()
    assert "7 files, 3 readable, 2 with errors, 2 skipped" in text
    assert "CMU/01/01_02_poses.npz [trans]: NaN" in text
    assert "CMU/01/01_03_poses.npz:" in text
    assert "CMU/01/shape.npz: AMASS subject shape file" in text
    assert "SFU/0005/walk_stagei.npz: MoSh stage-i" in text


def test_patterns_select_files(tree: Path) -> None:
    report = scan_folder(tree, patterns=("*_stageii.npz", "*.txt"))
    assert [p.name for p in report.motions] == ["walk_stageii.npz"]
    assert [s.path.name for s in report.skipped] == ["notes.txt"]
    assert "no registered reader" in report.skipped[0].reason


def test_registered_reader_plugs_in(tree: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(scan, "READERS", list(READERS))
    seen: list[Path] = []

    def read_txt(path: Path) -> str:
        seen.append(path)
        if "not" in path.read_text():
            raise MotionFileError(path, None, "text says it is not a motion")
        return path.read_text()

    register_reader(lambda p: p.suffix == ".txt", read_txt)
    report = scan_folder(tree, patterns=("*.txt",))
    assert [p.name for p in seen] == ["notes.txt"]
    assert [e.path.name for e in report.errors] == ["notes.txt"]

    def refuse(path: Path) -> None:
        raise SkippedFile(path, "claimed first")

    register_reader(lambda p: p.name == "shape.npz", refuse, first=True)
    report = scan_folder(tree, patterns=("shape.npz",))
    assert report.skipped[0].reason == "claimed first"


def test_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(NotADirectoryError, match="absent"):
        scan_folder(tmp_path / "absent")


def test_empty_report_formats() -> None:
    report = ScanReport(folder=Path("x"))
    assert report.format_report() == "x: 0 files, 0 readable, 0 with errors, 0 skipped"
