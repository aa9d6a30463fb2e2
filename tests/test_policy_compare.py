"""The learning-curve comparison reads train-policy runs and aggregates over seeds correctly."""

from __future__ import annotations

import json

import numpy as np
import pytest

from runlab.policy.compare import band_survival, curve, load_runs, main


def _run(root, seed: int, variant: str, lengths: list[float], assist: float | None = None):
    d = root / f"seed{seed}" / variant
    d.mkdir(parents=True)
    hist = [
        {"iteration": i, "env_steps": (i + 1) * 100, "mean_episode_length_s": x,
         "mean_episode_return": 2 * x, "fall_fraction": 0.5, "episodes_finished": 4,
         **({} if assist is None else {"assist_scale": assist})}
        for i, x in enumerate(lengths)
    ]  # fmt: skip
    (d / "history.json").write_text(json.dumps({"history": hist}))
    eps = [{"vx": v, "wz": 0.0, "length_s": 1.0, "fell": v > 1.0} for v in (0.0, 0.5, 1.5, 2.5)]
    trained = {"survival": 0.5, "mean_return": 3.0, "episodes_by_command": eps}
    (d / "result.json").write_text(json.dumps({"trained": trained}))
    return root / f"seed{seed}"


def test_curves_average_over_seeds_at_equal_steps(tmp_path):
    a = _run(tmp_path, 0, "run", [1.0, 1.0, 3.0])
    b = _run(tmp_path, 1, "run", [3.0, 3.0, 5.0, 9.0])  # a longer run is cut to the shortest
    runs = load_runs([a, b])
    c = curve(runs["run"], "mean_episode_length_s", window=1)
    assert c["env_steps"].tolist() == [100, 200, 300]
    assert c["mean"] == pytest.approx([2.0, 2.0, 4.0]) and c["std"] == pytest.approx([1, 1, 1])
    assert band_survival(runs["run"][0]["result"]) == [1.0, 1.0, 0.0]  # vx 0.5 is in the 2nd band
    out = tmp_path / "out"
    assert main([str(a), str(b), "--out", str(out)]) == 0
    text = (out / "curves.md").read_text()
    assert "| run | 2 |" in text and (out / "curves.png").stat().st_size > 1000
    assert np.isfinite(c["mean"]).all()
    falls = curve(runs["run"], "falls_per_100s", window=1)  # 2 falls in 100 steps of 0.02 s
    assert falls["mean"] == pytest.approx([100.0, 100.0, 100.0])


def test_no_runs_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"history\.json"):
        load_runs([tmp_path])


def test_the_assist_curve_shows_only_for_assisted_runs(tmp_path):
    plain = _run(tmp_path, 0, "run", [1.0, 2.0])
    out = tmp_path / "plain"
    assert main([str(plain), "--out", str(out)]) == 0
    assert "assist" not in (out / "curves.md").read_text()
    helped = _run(tmp_path / "b", 0, "run", [1.0, 2.0], assist=0.4)
    runs = load_runs([helped])
    assert curve(runs["run"], "assist_scale", window=1)["mean"] == pytest.approx([0.4, 0.4])
    assert main([str(helped), str(plain), "--out", str(tmp_path / "both")]) == 0
    assert "training assist scale" in (tmp_path / "both" / "curves.md").read_text()


def test_labels_put_two_settings_of_one_variant_side_by_side(tmp_path):
    a = _run(tmp_path / "a", 0, "run", [1.0, 2.0])
    b = _run(tmp_path / "b", 0, "run", [4.0, 6.0])
    out = tmp_path / "out"
    assert main([f"narrow={a}", f"wide={b}", "--out", str(out)]) == 0
    text = (out / "curves.md").read_text()
    assert "| run (narrow) | 1 |" in text and "| run (wide) | 1 |" in text
