"""Aggregation over seeds and the Markdown comparison table of ``eval-cmg``."""

from __future__ import annotations

from typing import Any

import numpy as np

# (label, path into one generator's metrics, format, unit)
ROWS: tuple[tuple[str, tuple[str, ...], str, str], ...] = (
    ("FD_frame", ("fd_frame", "fd"), ".3f", ""),
    ("FD_frame floor", ("fd_frame", "floor"), ".3f", ""),
    ("FD_frame / floor", ("fd_frame", "ratio"), ".2f", "×"),
    (
        "  training data at the test commands: FD_frame / floor",
        ("fd_frame", "training_data", "ratio"),
        ".2f",
        "×",
    ),
    ("FD_win", ("fd_win", "fd"), ".2f", ""),
    ("FD_win floor", ("fd_win", "floor"), ".2f", ""),
    ("L_rec h=1", ("l_rec", "h1"), ".2e", "rad²"),
    ("L_rec h=10", ("l_rec", "h10"), ".2e", "rad²"),
    ("L_rec h=100", ("l_rec", "h100"), ".2e", "rad²"),
    ("divergence (standing)", ("stability", "standing", "divergence_rate"), ".3f", ""),
    ("divergence (test starts)", ("stability", "test", "divergence_rate"), ".3f", ""),
    (
        "  of which joint-limit breach (standing)",
        ("stability", "standing", "divergence_causes", "joint_limit"),
        ".3f",
        "",
    ),
    (
        "  of which |z| > 8 or non-finite (standing)",
        ("stability", "standing", "divergence_causes", "z_score"),
        ".3f",
        "",
    ),
    (
        "frames with a joint on its limit (standing; test data: same row below)",
        ("stability", "standing", "at_joint_bound"),
        ".3f",
        "",
    ),
    (
        "  test data: frames with a joint on its limit",
        ("stability", "data_at_joint_bound"),
        ".3f",
        "",
    ),
    ("freeze (standing)", ("stability", "standing", "freeze_rate"), ".3f", ""),
    ("freeze (test starts)", ("stability", "test", "freeze_rate"), ".3f", ""),
    ("divergence (standing, off-grid)", ("stability", "off_grid", "divergence_rate"), ".3f", ""),
    ("freeze (standing, off-grid)", ("stability", "off_grid", "freeze_rate"), ".3f", ""),
    ("drift FD_win 50-60 s vs 5-15 s", ("stability", "drift", "fd"), ".2f", ""),
    ("drift floor", ("stability", "drift", "floor"), ".2f", ""),
    ("cadence slope", ("gait", "cadence_slope_spm_per_m_s"), ".1f", "spm per m/s"),
    ("walk-run transition", ("gait", "transition_speed"), ".2f", "m/s"),
    ("anti-phase", ("gait", "anti_phase_mean"), ".3f", ""),
    ("implied speed MAE (vx ≥ 0.5)", ("gait", "implied_speed_mae"), ".2f", "m/s"),
)
N_ROWS = (
    ("FD_frame N", ("fd_frame", "n")),
    ("FD_win N", ("fd_win", "n")),
    ("drift N", ("stability", "drift", "n")),
    ("L_rec segments", ("l_rec", "segments")),
    ("L_rec cells used / skipped", ("l_rec", "cells_used")),
)


def dig(d: dict[str, Any], path: tuple[str, ...]) -> Any:
    for key in path:
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def mean_std(values: list[Any]) -> dict[str, Any]:
    xs = np.array([float(v) for v in values if v is not None], dtype=float)
    finite = xs[np.isfinite(xs)]
    return {
        "mean": float(finite.mean()) if finite.size else float("nan"),
        "std": float(finite.std(ddof=1)) if finite.size > 1 else 0.0,
        "seeds": int(xs.size),
        "finite": int(finite.size),
    }


def aggregate(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    return {label: mean_std([dig(m, path) for m in per_seed]) for label, path, _, _ in ROWS}


def _cell(agg: dict[str, Any], fmt: str) -> str:
    if agg["finite"] == 0:
        return "n/a"
    text = f"{agg['mean']:{fmt}} ± {agg['std']:{fmt}}"
    return text if agg["finite"] == agg["seeds"] else f"{text} ({agg['finite']}/{agg['seeds']})"


def selection_line(results: dict[str, Any], kinds: list[str]) -> str:
    """Which epoch each seed exported, and by what rule."""
    sel = results.get("selection") or {}
    epochs = "; ".join(
        f"{k} {[m.get('epoch') for m in results['generators'][k]['per_seed']]}" for k in kinds
    )
    if sel.get("rollout_seconds", 0) > 0:
        rule = (
            f"fewest diverged + frozen {sel['rollout_seconds']:g} s rollouts from standing "
            f"({sel['command_set']} commands), then the lowest "
            + ("validation FD_frame/floor" if sel["rank"] == "fd" else "validation loss")
            + f", from epoch {sel['start_epoch']} or a shorter run's last"
        )
    elif sel.get("rank") == "fd":
        rule = f"lowest validation FD_frame/floor from epoch {sel['start_epoch']}"
    else:
        rule = "lowest validation loss"
    return f"Exported epochs: {epochs} (selection: {rule})."


def motion_table(results: dict[str, Any], kinds: list[str]) -> list[str]:
    """Per held-out motion: what FD_frame/floor would be without it, the FD of its own frames
    and the generated legs' amplitude (generated / data leg-joint std), mean ± std over seeds."""
    first = results["generators"][kinds[0]]["per_seed"][0]["fd_frame"].get("by_motion")
    if not first:
        return []
    head = "| motion | frames | mean vx | mean abs wz | data leg std (rad) | "
    head += " | ".join(
        f"{k} FD/floor without it | {k} FD own frames | {k} leg amplitude" for k in kinds
    )
    lines = [
        "",
        "## Where FD_frame comes from (per held-out motion: a clip with its mirror)",
        "",
        head + " |",
        "|---|---|---|---|---|" + "---|---|---|" * len(kinds),
    ]
    for i, row in enumerate(first):
        cells = [
            f"`{row['motion']}`",
            str(row["frames"]),
            f"{row['mean_vx']:.2f}",
            f"{row['mean_abs_wz']:.2f}",
            f"{row['data_leg_std']:.3f}",
        ]
        for k in kinds:
            seeds = [m["fd_frame"]["by_motion"][i] for m in results["generators"][k]["per_seed"]]
            for key, fmt in (("ratio_without", ".2f"), ("fd_own", ".2f"), ("leg_amplitude", ".3f")):
                cells.append(_cell(mean_std([r[key] for r in seeds]), fmt))
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "FD/floor without it: the table's FD_frame/floor with that motion's clips left out of both "
        "sides (its own N and floor). FD own frames: that motion's generated frames against its "
        "data frames (a few hundred frames: biased upward, compare rows with each other only). "
        "Leg amplitude 1 means the generated legs swing as far as the data's.",
    ]
    return lines


def command_label(c: list[float]) -> str:
    """A velocity command (vx, vy, ωz) as one short label."""
    return f"({c[0]:g}, {c[1]:g}, {c[2]:g})"


def prior_markdown(result: dict[str, Any]) -> list[str]:
    """``runlab.sim.feasibility_report.prior_feasibility``'s result as a markdown table."""
    lines = [
        f"Zero residual, from the standing frame, {result['seconds']:g} s per command; gains "
        f"{result['gains']}. Randomised rows: mean (worst) over N robots.",
        "",
        "| command (vx, vy, ωz) | randomised | N | time to fall s | survived | drift m "
        "| drift vs command m | tracking err rad (1st s) | saturated joints (worst) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        fall = f"{r['time_to_fall_s']:.2f}"
        if r["n"] > 1:
            fall += f" ({r['time_to_fall_min_s']:.2f})"
        randomized = "yes" if r["randomized"] else "no"
        lines.append(
            f"| {command_label(r['command'])} | {randomized} | {r['n']} | {fall} "
            f"| {r['survived']:.2f} | {r['drift_m']:.2f} | {r['drift_error_m']:.2f} "
            f"| {r['tracking_error_rad']:.3f} | {', '.join(r['saturated'][:3]) or '-'} |"
        )
    return lines


def feasibility_section(per_seed: dict[str, Any]) -> list[str]:
    """The residual policy's starting point: the policy simulator's PD controller tracking each
    CMG seed with zero residual (runlab/sim/feasibility.py)."""
    if not per_seed:
        return []
    lines = ["", "## Zero-residual feasibility (the residual policy's starting point)", ""]
    for seed in sorted(per_seed, key=int):
        lines += [f"CMG seed {seed}:", "", *prior_markdown(per_seed[seed]), ""]
    return lines


def grid_section(cov: dict[str, Any] | None) -> list[str]:
    """Which cells of the evaluation grid the training data covers."""
    if not cov:
        return []
    rng = cov.get("data_range", {})
    ranges = ", ".join(f"{k} [{lo:.2f}, {hi:.2f}]" for k, (lo, hi) in rng.items())
    missing = cov["without_data"]
    listing = "; ".join(f"({vx:g}, {vy:g}, {wz:g})" for vx, vy, wz in missing[:12])
    more = f" and {len(missing) - 12} more" if len(missing) > 12 else ""
    judged = cov.get("judged_cells", cov["cells"])
    return [
        "",
        f"## Command grid ({cov['grid']})",
        "",
        f"vx {cov['vx']}, vy {cov['vy']}, ωz {cov['wz']}: {cov['cells_with_data']} of "
        f"{cov['cells']} cells have training data (≥ 25 frames within half a grid step); the "
        f"stability, freeze, L_rec and selection checks run on {judged} cells. "
        f"Training commands span {ranges}.",
        *([f"Cells without data: {listing}{more}."] if missing else []),
    ]


def markdown(results: dict[str, Any]) -> str:
    kinds = sorted(results["generators"], key=lambda k: (k != "cmg", k))
    lines = [
        f"# CMG evaluation — store version {results['store_version']}",
        "",
        f"Run `{results['run']}`; test split: {results['test']['clips']} clips, "
        f"{results['test']['frames']} frames. Mean ± std over seeds "
        + ", ".join(f"{k}: {results['generators'][k]['seeds']}" for k in kinds)
        + ".",
        "",
        selection_line(results, kinds),
        "",
        "| metric | " + " | ".join(kinds) + " | unit |",
        "|---|" + "---|" * len(kinds) + "---|",
    ]
    for label, _, fmt, unit in ROWS:
        cells = [_cell(results["generators"][k]["aggregate"][label], fmt) for k in kinds]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {unit} |")
    for label, path in N_ROWS:
        cells = []
        for k in kinds:
            vals = {dig(m, path) for m in results["generators"][k]["per_seed"]}
            if label.startswith("L_rec cells"):
                m0 = results["generators"][k]["per_seed"][0]
                vals = {
                    f"{dig(m0, ('l_rec', 'cells_used'))} / {dig(m0, ('l_rec', 'cells_skipped'))}"
                }
            cells.append(", ".join(str(v) for v in sorted(vals, key=str)))
        lines.append(f"| {label} | " + " | ".join(cells) + " | |")
    lines += motion_table(results, kinds)
    ref = results["reference_gait"]
    lines += [
        "",
        "## Reference data gait (all splits, steady 4 s windows)",
        "",
        "| vx m/s | " + " | ".join(f"{v:g}" for v in ref["vx"]) + " |",
        "|---|" + "---|" * len(ref["vx"]),
    ]
    for key in ("cadence", "duty", "source_duty", "anti_phase", "implied_speed"):
        lines.append(
            f"| {key} | "
            + " | ".join("-" if not np.isfinite(v) else f"{v:.2f}" for v in ref[key])
            + " |"
        )
    lines += [
        "",
        f"Reference walk-run transition: {ref['transition_speed']:.2f} m/s (fixed-base "
        f"estimator), {ref['transition_speed_source']:.2f} m/s (source contacts).",
    ]
    lines += grid_section(results.get("grid_coverage"))
    lines += [
        "",
        "## Checks",
        "",
    ]
    for c in results["checks"]:
        lines.append(f"- [{'x' if c['ok'] else ' '}] {c['name']}: {c['detail']}")
    lines += feasibility_section(results.get("feasibility") or {})
    lines += [
        "",
        "Definitions: docs/metrics.md. Duty factor and implied speed of generated motion come "
        "from fixed-base Pinocchio foot kinematics (runlab/models/gait_metrics.py) and a stance "
        "classifier fit to the training clips' source contacts (runlab/models/stance.py); the "
        "reference table shows the same estimator next to the duty of the source contacts.",
        "",
    ]
    err = ref.get("duty_error", {})
    if err:
        lines.insert(
            -2,
            "Stance estimator: "
            + ref.get("stance_estimator", "?")
            + "; duty error "
            + ", ".join(
                f"{k} {v['bias']:+.3f} bias / {v['mae']:.3f} MAE over {v['windows']} windows"
                for k, v in err.items()
            )
            + ".",
        )
    return "\n".join(lines)
