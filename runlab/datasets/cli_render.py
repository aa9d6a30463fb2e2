"""Human-readable renderings (rich) of what the ``runlab store`` commands return as data."""

from __future__ import annotations

from typing import Any

from rich.console import Group
from rich.table import Table


def _short(value: Any, n: int = 12) -> str:
    return "-" if value is None else str(value)[:n]


def versions(rows: list[dict[str, Any]], store: str):
    table = Table(title=f"clip store {store}")
    for col in (
        "ver",
        "created (UTC)",
        "stage",
        "clips",
        "acc.",
        "mirr.",
        "frames",
        "config",
        "tags",
    ):
        left = col in ("created (UTC)", "stage", "config", "tags")
        table.add_column(col, justify="left" if left else "right", no_wrap=col != "tags")
    for r in rows:
        c = r["counts"]
        table.add_row(
            str(r["version"]),
            r["created_at"][5:16].replace("T", " "),
            str(r["stage"] or "-"),
            str(c.get("clips", "-")),
            str(c.get("accepted", "-")),
            str(c.get("mirrored", "-")),
            str(c.get("frames", "-")),
            _short(r["config_hash"], 8),
            ", ".join(r["tags"]),
        )
    return table


def show(s: dict[str, Any]):
    head = Table(title=f"store version {s['version']} ({s['created_at']})", show_header=False)
    for key, value in s["lineage"].items():
        head.add_row(key, _short(value, 40) if key.endswith("hash") else str(value))
    head.add_row("tags", ", ".join(s["tags"]) or "-")
    for key, value in s["counts"].items():
        if key != "classes":
            head.add_row(key, str(value))
    head.add_row("seconds", ", ".join(f"{k} {v:.1f}" for k, v in s["duration_s"].items()))
    classes = Table(title="classes")
    for col in ("class", "mirrored", "clips", "seconds"):
        classes.add_column(col)
    for c in s["classes"]:
        classes.add_row(
            str(c["motion_class"]),
            "yes" if c["mirror"] else "no",
            str(c["clips"]),
            f"{c['seconds'] or 0:.1f}",
        )
    quality = Table(title="quality of accepted original clips (mean / p95 / max)")
    for col in ("metric", "n", "mean", "p95", "max"):
        quality.add_column(col)
    for name, q in s["quality"]["accepted"].items():
        quality.add_row(name, str(q["n"]), f"{q['mean']:.4g}", f"{q['p95']:.4g}", f"{q['max']:.4g}")
    parts: list[Any] = [head, classes, quality]
    if s["reject_reasons"]:
        parts.append(
            "rejection reasons: " + ", ".join(f"{k} ×{v}" for k, v in s["reject_reasons"].items())
        )
    for r in s["rejected"][:20]:
        parts.append(
            f"  [yellow]rejected[/yellow] {r['clip_id']}: {'; '.join(r['reject_reasons'])}"
        )
    for f in s["failed"][:10]:
        parts.append(f"  [red]failed[/red] {f['clip_id']}: {f['error']}")
    return Group(*parts)


def diff(d: dict[str, Any]):
    parts: list[Any] = [f"[bold]store diff {d['a']} → {d['b']}[/bold]"]
    parts += [f"  {line}" for line in d["explanation"]]
    if d["changed"]:
        table = Table(title="changed clips (first 30)")
        for col in ("clip", "what changed"):
            table.add_column(col)
        for item in d["changed"][:30]:
            table.add_row(item["clip_id"], ", ".join(item["fields"]))
        parts.append(table)
    return Group(*parts)


def histogram(h: dict[str, Any], width: int = 40):
    parts: list[Any] = [f"[bold]store version {h['version']}, subset {h['subset']}[/bold]"]
    for name, hist in h["histograms"].items():
        counts = hist["counts"]
        edges = hist["edges"]
        top = max(counts) if counts and max(counts) > 0 else 1
        table = Table(
            title=f"{name} (n={hist['total']}, {hist['underflow']} below, "
            f"{hist['overflow']} above)",
            show_header=False,
            box=None,
        )
        for lo, hi, c in zip(edges[:-1], edges[1:], counts, strict=True):
            if c:
                table.add_row(
                    f"[{lo:6.2f}, {hi:6.2f})", "█" * max(1, round(width * c / top)), str(c)
                )
        parts.append(table)
    if h.get("png"):
        parts.append(f"PNG written to {h['png']}")
    return Group(*parts)


def verify(v: dict[str, Any]):
    status = "[green]ok[/green]" if v["ok"] else "[red]FAILED[/red]"
    parts: list[Any] = [f"verify {status}: {v['files_checked']} files of versions {v['versions']}"]
    parts += [f"  [red]{f}[/red]" for f in v["failures"]]
    for table, files in v["untracked"].items():
        parts.append(
            f"  [dim]{table}: {len(files)} untracked file(s) (debris of killed writers; "
            "`runlab store clean` deletes them)[/dim]"
        )
    return Group(*parts)


def sampler(r: dict[str, Any]):
    table = Table(
        title=f"speed-balanced sampling: version {r['version']}, split {r['split']}, "
        f"{r['windows']} windows, {r['n_draws']} draws"
    )
    for col in ("speed bin (m/s)", "windows", "weight", "expected", "sampled"):
        table.add_column(col, justify="right")
    for label, n, w, e, got in zip(
        r["bins"],
        r["item_counts"],
        r["bin_weights"],
        r["expected_counts"],
        r["sampled_counts"],
        strict=True,
    ):
        if n:
            table.add_row(label, str(n), f"{w:.2f}", f"{e:.0f}", str(got))
    return Group(
        table,
        (
            f"rarest / commonest bin: {r['ratio_before']:.4f} before → "
            f"{r['ratio_after_sampled']:.4f} sampled ({r['ratio_after_expected']:.4f} expected; "
            f"alpha {r['alpha']:g}, weight cap {r['max_weight_ratio']:g}×)"
        ),
    )
