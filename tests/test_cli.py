"""The ``runlab store`` command line: human output, ``--json``, exit codes, export round trip."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from runlab.cli import main
from runlab.datasets.store import ClipStore
from runlab.datasets.synthetic import synthetic_batch
from runlab.pipeline.curate.config import load_curate_config
from runlab.pipeline.curate.run import run_curate


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli") / "store"
    specs = [dict(clip_id=f"S1/c{i}", n=120, speed=0.6 + 0.5 * i, seed=i) for i in range(4)]
    frames, clips = synthetic_batch(specs)
    ClipStore(root).commit(frames, clips, [], {"stage": "retarget", "config_hash": "r" * 64})
    run_curate(root, load_curate_config())
    run_curate(root, load_curate_config({"reject.max_speed_m_s": 1.5}))
    return root


def run(store_dir, *args: str, capsys) -> tuple[int, str, str]:
    code = main(["--store", str(store_dir), *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_versions_and_show(store_dir, capsys):
    code, out, _ = run(store_dir, "store", "versions", capsys=capsys)
    assert code == 0 and "retarget" in out and "curate" in out
    code, out, _ = run(store_dir, "store", "versions", "--json", capsys=capsys)
    rows = json.loads(out)
    assert [r["version"] for r in rows] == [0, 1, 2]
    assert rows[1]["counts"]["mirrored"] == 4
    code, out, _ = run(store_dir, "store", "show", "1", "--json", capsys=capsys)
    shown = json.loads(out)
    assert shown["counts"]["accepted"] == 8 and shown["lineage"]["stage"] == "curate"
    assert "foot_skate_cm_s" in shown["quality"]["accepted"]
    code, out, _ = run(store_dir, "store", "show", capsys=capsys)
    assert code == 0 and "rejection reasons" in out and "speed_max_m_s" in out


def test_diff_explains(store_dir, capsys):
    code, out, _ = run(store_dir, "store", "diff", "1", "2", capsys=capsys)
    assert code == 0 and "reject.max_speed_m_s: 4.5 → 1.5" in out and "newly rejected" in out
    code, out, _ = run(store_dir, "--json", "store", "diff", "1", "2", capsys=capsys)
    assert json.loads(out)["removed"] == ["S1/c2#mirror", "S1/c3#mirror"]


def test_histogram_png_and_text(store_dir, tmp_path, capsys):
    png = tmp_path / "h.png"
    code, out, _ = run(store_dir, "store", "histogram", "1", "--png", str(png), capsys=capsys)
    assert code == 0 and png.read_bytes()[:4] == b"\x89PNG" and "speed" in out
    code, out, _ = run(store_dir, "store", "histogram", "1", "--json", capsys=capsys)
    h = json.loads(out)
    assert set(h["subsets"]) == {"all", "accepted", "accepted+mirrored"}
    speed = h["subsets"]["accepted+mirrored"]["speed"]
    assert speed["total"] == 2 * h["subsets"]["accepted"]["speed"]["total"]


def test_tags_by_name_everywhere(store_dir, capsys):
    assert run(store_dir, "store", "tag", "1", "paper", capsys=capsys)[0] == 0
    code, out, _ = run(store_dir, "store", "show", "paper", "--json", capsys=capsys)
    assert json.loads(out)["version"] == 1
    code, _, err = run(store_dir, "store", "tag", "2", "paper", capsys=capsys)
    assert code == 2 and "already names version 1" in err
    code, out, _ = run(store_dir, "store", "tags", "--json", capsys=capsys)
    assert json.loads(out)["current"]["paper"] == 1


def test_export_round_trips_through_the_format_readers(store_dir, tmp_path, capsys):
    from runlab.pipeline.sources.formats import read_robot_motion

    for fmt, ext in (("csv", ".csv"), ("mjlab-npz", ".npz")):
        out = tmp_path / fmt
        code, text, _ = run(
            store_dir,
            "store",
            "export",
            "1",
            "--format",
            fmt,
            "--out",
            str(out),
            "--clip",
            "S1/c0",
            "--clip",
            "S1/c0#mirror",
            capsys=capsys,
        )
        assert code == 0, text
        manifest = json.loads((out / "manifest.json").read_text())
        assert [c["clip_id"] for c in manifest["clips"]] == ["S1/c0", "S1/c0#mirror"]
        motion = read_robot_motion(out / ("S1/c0" + ext))
        stored = ClipStore(store_dir).frames(1, clip_ids=["S1/c0"]).sort_by("frame")
        q = np.stack(stored["joint_pos"].to_numpy(zero_copy_only=False))
        np.testing.assert_allclose(motion.joint_pos, q, atol=1e-6)
        assert (out / ("S1/c0__mirror" + ext)).is_file()


def test_sampler_report(store_dir, capsys):
    code, out, _ = run(
        store_dir,
        "store",
        "sampler",
        "1",
        "--window",
        "8",
        "--split",
        "all",
        "--json",
        capsys=capsys,
    )
    r = json.loads(out)
    assert code == 0 and r["ratio_after_sampled"] > r["ratio_before"]
    code, out, _ = run(store_dir, "store", "sampler", "1", "--split", "all", capsys=capsys)
    assert code == 0 and "rarest / commonest bin" in out


def test_verify_hash_and_errors(store_dir, capsys, tmp_path):
    code, out, _ = run(store_dir, "store", "verify", "--json", capsys=capsys)
    assert code == 0 and json.loads(out)["ok"]
    code, out, _ = run(store_dir, "store", "hash", "--recompute", "--json", capsys=capsys)
    assert code == 0 and json.loads(out)["ok"]
    code, _, err = run(store_dir, "store", "show", "42", capsys=capsys)
    assert code == 2 and "no version 42 (latest is 2)" in err
    code, out, _ = run(tmp_path / "none", "store", "versions", "--json", capsys=capsys)
    assert code == 0 and json.loads(out) == []
    code, _, err = run(tmp_path / "none", "store", "show", capsys=capsys)
    assert code == 2 and "no clip store" in err


def test_verify_exits_1_on_a_corrupted_file(tmp_path, capsys):
    root = tmp_path / "store"
    frames, clips = synthetic_batch([dict(clip_id="a", n=80)])
    ClipStore(root).commit(frames, clips, [], {})
    victim = next((root / "frames").glob("*.parquet"))
    data = bytearray(victim.read_bytes())
    data[len(data) // 2] ^= 0x01
    victim.write_bytes(bytes(data))
    code, out, _ = run(root, "store", "verify", capsys=capsys)
    assert code == 1 and "does not match the recorded" in out


def test_python_dash_m_runlab(store_dir):
    proc = subprocess.run(
        [sys.executable, "-m", "runlab", "--store", str(store_dir), "store", "hash", "0", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["content_hash"]) == 64


def test_data_and_store_go_before_or_after_the_command(store_dir, capsys):
    data = store_dir.parent  # the store is <data>/store
    outputs = []
    for argv in (
        ["--data", str(data), "store", "versions", "--json"],
        ["store", "versions", "--data", str(data), "--json"],
        ["store", "--store", str(store_dir), "versions", "--json"],
        ["--data", "/nonexistent", "store", "versions", "--store", str(store_dir), "--json"],
    ):
        assert main(argv) == 0, argv
        outputs.append(json.loads(capsys.readouterr().out))
    assert all(o == outputs[0] for o in outputs) and len(outputs[0]) == 3


def test_tables_keep_full_names_when_piped(store_dir):
    out = subprocess.run(
        [sys.executable, "-m", "runlab", "--store", str(store_dir), "store", "versions"],
        capture_output=True, text=True, timeout=120, env={"PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert str(store_dir) in out.stdout.replace("\n", "")
    assert "…" not in out.stdout
