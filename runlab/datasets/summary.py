"""What a store version holds: counts, classes, rejection reasons, quality aggregates, lineage."""

from __future__ import annotations

from collections import Counter
from typing import Any

import polars as pl

from runlab.datasets.schema import QUALITY_METRICS
from runlab.datasets.store import ClipStore, StoreVersion


def version_row(store: ClipStore, info: StoreVersion, tags: dict[str, int]) -> dict[str, Any]:
    """One line of ``store versions``."""
    m = info.metadata
    return {
        "version": info.version,
        "created_at": info.created_at,
        "stage": m.get("stage"),
        "config_hash": m.get("config_hash"),
        "content_hash": m.get("content_hash"),
        "git_commit": m.get("git_commit"),
        "counts": m.get("store_counts") or {},
        "tags": sorted(t for t, v in tags.items() if v == info.version),
    }


def quality_aggregates(clips: pl.DataFrame) -> dict[str, dict[str, Any]]:
    """Mean, median, p95 and max of each quality metric over ``clips`` (nulls skipped): numbers,
    typed by polars as any Python scalar."""
    out: dict[str, dict[str, Any]] = {}
    for name in QUALITY_METRICS:
        col = clips.get_column(f"q_{name}").drop_nulls().drop_nans()
        if col.len() == 0:
            continue
        out[name] = {
            "n": col.len(),
            "mean": col.mean(),
            "p50": col.median(),
            "p95": col.quantile(0.95, "linear"),
            "max": col.max(),
        }
    return out


def reason_key(reason: str) -> str:
    """The rule part of a stored rejection reason (``"q_x: 3.1 > 2 (max)"`` -> ``"q_x"``)."""
    return reason.split(":", 1)[0].strip()


def version_summary(store: ClipStore, version: int | str | None = None) -> dict[str, Any]:
    info = store.version_info(version)
    clips = pl.DataFrame(store.clips(info.version))
    ok = clips.filter(pl.col("status") == "ok")
    originals = ok.filter(~pl.col("mirror"))
    accepted = originals.filter(pl.col("accepted"))
    classes = (
        ok.group_by(pl.col("motion_class").fill_null("unclassified"), "mirror")
        .agg(pl.len().alias("clips"), pl.col("duration").sum().alias("seconds"))
        .sort("motion_class", "mirror")
    )
    reasons: Counter[str] = Counter()
    for rs in ok.filter(~pl.col("accepted")).get_column("reject_reasons").to_list():
        reasons.update({reason_key(r) for r in rs or []})
    failed = clips.filter(pl.col("status") != "ok").select("clip_id", "error").to_dicts()
    tags = store.tags()
    return {
        "store": str(store.root),
        "version": info.version,
        "created_at": info.created_at,
        "tags": sorted(t for t, v in tags.items() if v == info.version),
        "lineage": {
            k: info.metadata.get(k)
            for k in (
                "stage",
                "base_version",
                "config_hash",
                "runlab_version",
                "git_commit",
                "git_dirty",
                "content_hash",
                "frames_version",
                "stats_version",
                "source",
            )
        },
        "counts": info.metadata.get("store_counts") or {},
        "run_counts": info.metadata.get("counts"),
        "duration_s": {
            "all": float(originals.get_column("duration").sum() or 0.0),
            "accepted": float(accepted.get_column("duration").sum() or 0.0),
            "accepted+mirrored": float(
                ok.filter(pl.col("accepted")).get_column("duration").sum() or 0.0
            ),
        },
        "classes": classes.to_dicts(),
        "reject_reasons": dict(reasons.most_common()),
        "rejected": ok.filter(~pl.col("accepted")).select("clip_id", "reject_reasons").to_dicts(),
        "failed": failed,
        "quality": {"accepted": quality_aggregates(accepted), "all": quality_aggregates(originals)},
    }
