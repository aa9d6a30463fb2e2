"""The ``retarget`` stage: a folder of clips (default: the fixtures) into the clip store."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table

from runlab.config import load_toml
from runlab.paths import fixtures_dir, store_dir
from runlab.stages import StageContext, StageFailed


def check_targets(aggregate: dict[str, Any]) -> list[dict[str, Any]]:
    checks = []
    for target in load_toml("retarget/targets.toml")["target"]:
        entry = aggregate.get(target["metric"])
        if entry is None:
            value = None
        elif target["stat"] == "value":
            value = entry
        else:
            value = entry[target["stat"]]
        limit = target.get("max", target.get("min"))
        ok = value is not None and (
            value <= target["max"] if "max" in target else value >= target["min"]
        )
        checks.append({**target, "value": value, "limit": limit, "ok": bool(ok)})
    return checks


def run(ctx: StageContext) -> dict[str, Any]:
    from runlab.pipeline.retarget.batch import (
        BatchFailed,
        CommitFailed,
        RetargetInterrupted,
        run_retarget,
    )
    from runlab.pipeline.retarget.config import load_retarget_config
    from runlab.pipeline.sources.body_model import resolve_body_model_folder
    from runlab.pipeline.sources.formats.bvh_rig import load_mapping

    opts = ctx.options
    config = load_retarget_config(overrides=opts.get("set"))  # checked before any work
    source = Path(opts.get("source") or fixtures_dir(ctx.data_root))
    user_models = Path(opts["body_models"]) if opts.get("body_models") else None
    folder, synthetic = resolve_body_model_folder(user_models, ctx.data_root)
    try:
        summary = run_retarget(
            source,
            Path(opts.get("store") or store_dir(ctx.data_root)),
            config,
            folder,
            synthetic,
            workers=int(opts.get("workers") or 1),
            backend=opts.get("backend") or "process",
            ray_address=opts.get("ray_address"),
            retry_failed=bool(opts.get("retry_failed")),
            commit_every=opts.get("commit_every"),
            bvh_map=load_mapping(opts["bvh_map"]) if opts.get("bvh_map") else None,
        )
    except (BatchFailed, CommitFailed, RetargetInterrupted) as exc:
        raise StageFailed(str(exc)) from None
    if synthetic:
        summary["notes"] = [
            "no --body-models folder given: AMASS clips were posed with runlab's synthetic "
            f"SMPL-H/SMPL-X body model ({folder}), not the licensed one"
        ]
    summary["config_hash"] = config.hash
    summary["source_kind"] = "user" if opts.get("source") else "fixtures"
    summary["targets"] = check_targets(summary["aggregate"])
    return summary


# Per-clip columns of the summary: (metric, header, format). Skate has two definitions: the
# contact point (a pivot on a pinned sole is not sliding) and the ankle (every slide shows).
CLIP_COLUMNS = (
    ("keypoint_error_feet_pelvis_mm", "feet+pelvis mm", "{:.0f}"),
    ("keypoint_error_elbows_mm", "elbows mm", "{:.0f}"),
    ("keypoint_error_wrists_mm", "wrists mm", "{:.0f}"),
    ("foot_skate_cm_s", "skate contact cm/s", "{:.1f}"),
    ("ankle_skate_cm_s", "skate ankle cm/s", "{:.1f}"),
    ("shoulder_at_limit_pct", "shoulder on limit %", "{:.0f}"),
    ("joint_speed_max_rad_s", "max joint rad/s", "{:.1f}"),
    ("continuity_limited_pct", "step-limited %", "{:.1f}"),
    ("zmp_inside_pct", "ZMP in support %", "{:.0f}"),
)
MAX_CLIP_ROWS = 12


def per_clip_table(clips: list[dict[str, Any]]) -> Table:
    """One row per clip, the worst arms first (elbow error), at most ``MAX_CLIP_ROWS`` rows."""
    ranked = sorted(clips, key=lambda c: -float(c.get("keypoint_error_elbows_mm") or 0.0))
    shown = ranked[:MAX_CLIP_ROWS]
    more = f", the {len(shown)} with the largest elbow error" if len(ranked) > len(shown) else ""
    table = Table(title=f"per clip ({len(ranked)} clips{more}; all in the summary JSON)")
    for col in ("clip", "looks like", *(h for _, h, _ in CLIP_COLUMNS)):
        table.add_column(col)
    for c in shown:
        cells = [fmt.format(c[m]) if c.get(m) is not None else "-" for m, _, fmt in CLIP_COLUMNS]
        table.add_row(str(c["clip_id"]).rsplit("/", 1)[-1], str(c.get("looks_like") or "-"),
                      *cells)  # fmt: skip
    return table


def rig_table(clips: list[dict[str, Any]]) -> Table | None:
    """How each BVH clip's skeleton was read: a wrong guess shows here before anyone trains."""
    rows = [(c["clip_id"], json.loads(c["source_skeleton"])) for c in clips
            if c.get("source_skeleton")]  # fmt: skip
    if not rows:
        return None
    table = Table(title="BVH skeletons as read (runlab/pipeline/sources/formats/bvh_rig.py)")
    for col in ("clip", "rig", "namespace", "unit", "up", "rest pose", "joints mapped"):
        table.add_column(col)
    for cid, rig in rows:
        mapped = rig.get("mapped", {})
        optional = [j for j in ("spine1", "spine2", "neck", "head", "left_collar",
                                "right_collar") if j not in mapped]  # fmt: skip
        extent = f"{len(mapped)}" + (f" (no {', '.join(optional)})" if optional else "")
        table.add_row(str(cid).rsplit("/", 1)[-1], rig.get("rig", "?"), rig.get("prefix") or "-",
                      f"{rig.get('unit')} ({rig.get('unit_to_m'):g} m)", rig.get("up_axis", "?"),
                      rig.get("rest_pose", "?"), extent)  # fmt: skip
    return table


def render(summary: dict[str, Any]):
    counts = summary["counts"]
    head = Table(title=f"retarget → store version {summary['store_version']}", show_header=False)
    for key in ("files", "retargeted", "up_to_date", "failed", "kept_good", "skipped_files"):
        head.add_row(key, str(counts.get(key, 0)))
    head.add_row("body models", summary["body_models"])
    head.add_row("store", summary["store"])
    user = summary.get("source_kind") == "user"
    title = "quality targets (set on the fixtures; your data may differ)" if user else (
        "quality targets (fixtures)"
    )  # fmt: skip
    checks = Table(title=title)
    for col in ("metric", "stat", "value", "limit", "ok"):
        checks.add_column(col)
    for c in summary.get("targets", []):
        value = "-" if c["value"] is None else f"{c['value']:.3g}"
        checks.add_row(c["metric"], c["stat"], value, f"{c['limit']:g}",
                       "[green]yes" if c["ok"] else "[red]no")  # fmt: skip
    subjects = Table(title="scale fit per subject (human -> G1 bone scale, residual)")
    for col in ("subject", "clips", "root", "thigh", "shank", "torso", "upper arm", "rms mm"):
        subjects.add_column(col)
    for name, fit in sorted(summary.get("subjects", {}).items()):
        sc = fit["scales"]
        subjects.add_row(name, str(fit["clips"]), *(f"{sc.get(k, float('nan')):.3f}" for k in
                         ("root", "thigh", "shank", "torso", "upper_arm")),
                         f"{fit['rms_residual_mm']:.1f}")  # fmt: skip
    parts: list[Any] = [head, checks, subjects]
    if summary.get("clips"):
        parts.append(per_clip_table(summary["clips"]))
    looks = [(c["clip_id"], c.get("looks_like")) for c in summary.get("clips", [])]
    if looks:
        from collections import Counter

        counts_by = Counter(k for _, k in looks if k)
        moving = sum(n for k, n in counts_by.items() if k != "other")
        listing = ", ".join(f"{k} {n}" for k, n in sorted(counts_by.items()))
        parts.append(f"looks like locomotion: {moving} of {len(looks)} clips ({listing})")
        others = [cid for cid, k in looks if k == "other"]
        if others:
            more = f" … and {len(others) - 8} more" if len(others) > 8 else ""
            parts.append(
                f"[yellow]not locomotion[/yellow] (curate rejects class other): "
                f"{', '.join(others[:8])}{more}"
            )
    rigs = rig_table(summary.get("clips", []))
    if rigs is not None:
        parts.append(rigs)
    repaired = [(c["clip_id"], c["repairs"]) for c in summary.get("clips", []) if c.get("repairs")]
    if repaired:
        listing = ", ".join(f"{cid} {rep}" for cid, rep in repaired[:8])
        more = f" … and {len(repaired) - 8} more" if len(repaired) > 8 else ""
        parts.append(f"[yellow]repaired on import[/yellow] ({len(repaired)}): {listing}{more}")
    for f in summary.get("failed", [])[:10]:
        parts.append(f"[red]failed[/red] {f['clip_id']}: {f['error']}")
    for f in summary.get("kept_good", [])[:10]:
        parts.append(f"[yellow]kept[/yellow] {f['clip_id']}: the stored good clip stays; this run "
                     f"failed: {f['error']}")  # fmt: skip
    for note in summary.get("notes", []):
        parts.append(f"[yellow]note:[/yellow] {note}")
    return Group(*parts)
