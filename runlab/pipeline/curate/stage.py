"""The ``curate`` stage: classify, filter and mirror the store's clips, smooth command labels, and
plot the version's velocity histograms."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table

from runlab.paths import store_dir
from runlab.stages import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    from runlab.datasets.plots import histogram_png
    from runlab.datasets.queries import all_histograms
    from runlab.datasets.store import ClipStore
    from runlab.pipeline.curate.config import load_curate_config
    from runlab.pipeline.curate.run import run_curate

    opts = ctx.options
    root = Path(opts.get("store") or store_dir(ctx.data_root))
    config = load_curate_config(opts.get("set"))
    summary = run_curate(root, config)
    version = summary["store_version"]
    png = ctx.summaries / f"curate_histograms_v{version}.png"
    counts = summary.get("store_counts") or {}
    histogram_png(
        all_histograms(ClipStore(root), version),
        png,
        f"store version {version}: {counts.get('accepted', '?')} of {counts.get('ok', '?')} clips "
        f"accepted (incl. {counts.get('mirrored', 0)} mirrored copies)",
    )
    summary["histogram_png"] = str(png)
    return summary


def render(summary: dict[str, Any]):
    c = summary["counts"]
    verb = "→ store version" if summary["changed"] else "up to date at store version"
    head = Table(title=f"curate {verb} {summary['store_version']}", show_header=False)
    for key in ("curated", "up_to_date", "accepted", "rejected", "mirrored", "mirrors_replaced"):
        head.add_row(key, str(c.get(key, 0)))
    head.add_row("classes", ", ".join(f"{k} {v}" for k, v in sorted(c.get("classes", {}).items())))
    head.add_row("histograms", summary.get("histogram_png", "-"))
    sources = summary.get("sources") or {}
    head.add_row("clips from", ", ".join(f"{k} {v}" for k, v in sorted(sources.items())) or "-")
    speed = Table(title="speed histogram (frames)")
    for col in ("subset", "frames", "rarest/commonest bin"):
        speed.add_column(col)
    hists = summary.get("speed_histogram", {})
    for subset in ("all", "accepted", "accepted+mirrored"):
        if subset not in hists:
            continue
        h = hists[subset]
        speed.add_row(subset, str(h["total"]), f"{h['rarest_to_commonest']:.3f}")
    parts: list[Any] = [head, speed]
    curated, rejected = c.get("curated", 0), c.get("rejected", 0)
    limits = [row for row in summary.get("limits", []) if row["failing"]]
    if curated and rejected / curated > 0.5:
        parts.append(
            f"[bold red]{rejected} of {curated} curated clips rejected "
            f"({100 * rejected / curated:.0f} %): check the limits below against your data; "
            "change one with --set reject.max.<column>=<value>[/bold red]"
        )
    if limits:
        table = Table(title="limits that rejected clips (metric over the curated clips)")
        for col in ("metric", "limit", "failing", "min", "median", "p90", "max"):
            table.add_column(col)
        for row in limits:
            bound = f"≤ {row['max']:g}" if row["max"] is not None else f"≥ {row['min']:g}"
            table.add_row(
                row["column"], bound, f"{row['failing']} / {row['n']}",
                *(f"{row[k]:.3g}" for k in ("min_value", "median", "p90", "max_value")),
            )  # fmt: skip
        parts.append(table)
    for r in summary.get("rejected", [])[:15]:
        parts.append(f"[yellow]rejected[/yellow] {r['clip_id']}: {'; '.join(r['reasons'])}")
    return Group(*parts)
