"""The store view: one store version at a glance.

Velocity histograms (vx, vy, ωz, speed) for each subset (all usable clips, the accepted ones, and
those plus their mirrors: before and after filtering and mirroring), clips per motion class,
rejections per rule, and the rejected clips with their reasons. Everything is read through
``runlab.datasets`` (``queries.all_histograms``, ``summary.version_summary``), so the view shows
exactly what the store's own reports say.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr

from runlab.datasets.store import ClipStore
from runlab.review import blueprint as bp
from runlab.review.config import ReviewConfig
from runlab.review.recording import rrd_recording

if TYPE_CHECKING:
    from runlab.datasets.histograms import Histogram

Histograms = dict[str, dict[str, "Histogram"]]  # subset -> name -> histogram


def _bar(values: list[float], at: int) -> rr.BarChart:
    return rr.BarChart(
        np.asarray(values, dtype=np.float64), abscissa=np.array([float(at)]), widths=[0.8]
    )


def log_histograms(rec: rr.RecordingStream, hists: Histograms) -> list[str]:
    """Bar charts over the bin centres (under- and overflow counts are in the version doc)."""
    paths = []
    for subset, by_name in hists.items():
        for name, h in by_name.items():
            edges = h.edges
            path = f"{bp.HISTOGRAMS}/{bp.subset_path(subset)}/{name}"
            rec.log(
                path,
                rr.BarChart(
                    h.counts.astype(np.float64),
                    abscissa=(edges[:-1] + edges[1:]) / 2,
                    widths=np.diff(edges),
                ),
                static=True,
            )
            paths.append(path)
    return paths


def log_categories(rec: rr.RecordingStream, root: str, counts: dict[str, float]) -> None:
    """One single-bar chart per category, so the legend names each bar (bar charts have no
    category axis)."""
    for i, (name, value) in enumerate(sorted(counts.items())):
        rec.log(f"{root}/{_part(name)}", _bar([value], i), static=True)


def _part(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "none"


def rejected_markdown(summary: dict[str, Any], limit: int) -> str:
    rejected = summary.get("rejected") or []
    lines = [f"# Rejected clips: {len(rejected)}", ""]
    if rejected:
        lines += ["| clip | reasons |", "|---|---|"]
        lines += [
            f"| `{r['clip_id']}` | {'; '.join(r.get('reject_reasons') or []) or '-'} |"
            for r in rejected[:limit]
        ]
        if len(rejected) > limit:
            lines.append(f"\n… and {len(rejected) - limit} more")
    failed = summary.get("failed") or []
    if failed:
        lines += ["", f"## Failed to retarget: {len(failed)}", ""]
        lines += [f"- `{f['clip_id']}`: {f.get('error')}" for f in failed[:limit]]
    return "\n".join(lines) + "\n"


def store_markdown(summary: dict[str, Any], hists: Histograms, notes: list[str]) -> str:
    lin = summary.get("lineage") or {}
    counts = summary.get("counts") or {}
    lines = [
        f"# Store version {summary['version']}",
        "",
        f"`{summary['store']}` · created {summary.get('created_at')} · "
        f"tags: {', '.join(summary.get('tags') or []) or 'none'}",
        "",
        f"stage **{lin.get('stage')}**, config `{str(lin.get('config_hash'))[:12]}`, "
        f"content `{str(lin.get('content_hash'))[:12]}`, git `{str(lin.get('git_commit'))[:10]}`",
        "",
        "| count | value |",
        "|---|---|",
        *[f"| {k} | {v} |" for k, v in sorted(counts.items()) if not isinstance(v, dict)],
        "",
        "| subset | seconds |",
        "|---|---|",
        *[f"| {k} | {v:.1f} |" for k, v in (summary.get("duration_s") or {}).items()],
    ]
    out_of_range = [
        f"| {s} | {n} | {h.underflow} | {h.overflow} |"
        for s, by_name in hists.items()
        for n, h in by_name.items()
        if h.underflow or h.overflow
    ]
    if out_of_range:
        lines += ["", "| subset | histogram | below range | above range |", "|---|---|---|---|"]
        lines += out_of_range
    quality = (summary.get("quality") or {}).get("accepted") or {}
    if quality:
        lines += [
            "",
            "## Quality of accepted clips",
            "",
            "| metric | mean | p95 | max |",
            "|---|---|---|---|",
        ]
        lines += [
            f"| {k} | {q['mean']:.4g} | {q['p95']:.4g} | {q['max']:.4g} |"
            for k, q in quality.items()
        ]
    if notes:
        lines += ["", "## Notes", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def record_store(
    path: Path, store: ClipStore, version: int | str | None, config: ReviewConfig
) -> dict[str, Any]:
    """Write the store view of one version to ``path``; returns what it holds."""
    from runlab.datasets.queries import all_histograms
    from runlab.datasets.schema import HISTOGRAMS
    from runlab.datasets.stats import StatsError
    from runlab.datasets.summary import version_summary

    cfg = config.section("store")
    summary = version_summary(store, version)
    v = summary["version"]
    notes: list[str] = []
    try:
        hists = {s: h for s, h in all_histograms(store, v).items() if s in cfg["subsets"]}
    except StatsError as exc:
        hists = {}
        notes.append(f"no velocity histograms: {exc}")
    classes: dict[str, float] = {}
    for c in summary["classes"]:
        key = f"{c['motion_class']}{' (mirrored)' if c['mirror'] else ''}"
        classes[key] = classes.get(key, 0) + c["clips"]
    subsets = [s for s in cfg["subsets"] if s in hists]
    layout = bp.store_blueprint(list(HISTOGRAMS), subsets)
    with rrd_recording(path, "store", f"store version {v}", layout, world=False) as rec:
        hist_paths = log_histograms(rec, hists)
        log_categories(rec, bp.CLASSES, classes)
        log_categories(rec, bp.REASONS, summary["reject_reasons"])
        limit = int(cfg["max_rejected_listed"])
        rec.log(
            bp.REJECTED,
            rr.TextDocument(rejected_markdown(summary, limit), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        rec.log(
            bp.STORE_INFO,
            rr.TextDocument(
                store_markdown(summary, hists, notes), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
    return {
        "path": str(path),
        "version": v,
        "histograms": hist_paths,
        "classes": classes,
        "rejected": len(summary.get("rejected") or []),
        "notes": notes,
    }
