"""The CMG's acceptance checks judge the CMG's seed means, and say so with enough digits."""

from __future__ import annotations

from runlab.models.eval_cmg_stage import checks


def _results(ratios: list[float]) -> dict:
    per = [
        {
            "fd_frame": {"n": 2408, "ratio": r},
            "stability": {"standing": {"divergence_rate": 0.0, "freeze_rate": 0.0}},
        }
        for r in ratios
    ]
    agg = {
        "FD_frame / floor": {"mean": sum(ratios) / len(ratios)},
        "cadence slope": {"mean": 44.0},
        "walk-run transition": {"mean": 1.8, "finite": len(ratios), "seeds": len(ratios)},
    }
    return {"generators": {"cmg": {"aggregate": agg, "per_seed": per}}}


def test_a_mean_just_above_three_fails_and_shows_why() -> None:
    fd = checks(_results([3.09, 2.667, 3.255]))[0]
    assert not fd["ok"]
    assert "3.004" in fd["detail"] and "3.255" in fd["detail"] and "N = 2408" in fd["detail"]


def test_a_mean_at_or_below_three_passes() -> None:
    fd = checks(_results([3.2, 2.8, 3.0]))[0]
    assert fd["ok"]
    assert all(c["ok"] for c in checks(_results([2.5, 2.6, 2.7])))


def test_no_cmg_means_no_checks() -> None:
    assert checks({"generators": {"baseline": {}}}) == []
