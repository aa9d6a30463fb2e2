"""Curation of the clip store's latest version into a new version (one commit, or none if nothing
changed): motion classes, rejection with reasons, mirrored copies, smoothed command labels.

Idempotent: a clip whose row already carries this curate config hash (and whose mirror is in
place) is left alone, so a second run with the same settings writes nothing. Clips the retarget
stage replaced come back with no curate hash and are curated again, their old mirrors replaced.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from runlab.datasets.arrays import FrameArrays, read_arrays
from runlab.datasets.records import clips_table, frames_table
from runlab.datasets.schema import FRAME_VECTORS
from runlab.datasets.store import ClipStore, StoreError
from runlab.pipeline.curate.commands import raw_command, smooth_command
from runlab.pipeline.curate.config import CurateConfig
from runlab.pipeline.curate.feasibility import feasibility_reason
from runlab.pipeline.curate.gait import Posture, classify
from runlab.pipeline.curate.mirror import body_permutation, mirror_columns, mirror_row
from runlab.pipeline.curate.reject import reject_reasons
from runlab.robot import G1, load_g1


@dataclass
class Plan:
    """Which clips a curate run touches."""

    to_curate: list[dict[str, Any]] = field(default_factory=list)  # original rows
    remove: list[str] = field(default_factory=list)  # mirrors that go (replaced or orphaned)
    up_to_date: list[str] = field(default_factory=list)


def plan_curation(rows: list[dict[str, Any]], config: CurateConfig) -> Plan:
    h = config.hash
    mirrors = {r["mirror_of"]: r for r in rows if r["mirror"]}
    originals = {r["clip_id"]: r for r in rows if not r["mirror"]}
    plan = Plan()
    for cid, row in sorted(originals.items()):
        mirror = mirrors.get(cid)
        wants_mirror = bool(config.mirror["enabled"]) and row["status"] == "ok" and row["accepted"]
        mirror_ok = (
            mirror is not None
            and mirror["curate_config_hash"] == h
            and mirror["source_sha256"] == row["source_sha256"]
            and mirror["retarget_config_hash"] == row["retarget_config_hash"]
        )
        if row["curate_config_hash"] == h and (mirror_ok if wants_mirror else mirror is None):
            plan.up_to_date.append(cid)
            continue
        plan.to_curate.append(row)
        if mirror is not None:
            plan.remove.append(mirror["clip_id"])
    plan.remove += sorted(r["clip_id"] for o, r in mirrors.items() if o not in originals)
    return plan


@dataclass
class Curated:
    row: dict[str, Any]
    columns: dict[str, np.ndarray] | None
    mirror_row: dict[str, Any] | None = None
    mirror_columns: dict[str, np.ndarray] | None = None


def _finish(
    row: dict[str, Any], config: CurateConfig, extra: list[str] | None = None
) -> dict[str, Any]:
    reasons = reject_reasons(row, config) + list(extra or [])
    return {
        **row,
        "accepted": not reasons,
        "reject_reasons": reasons,
        "curate_config_hash": config.hash,
    }


def curate_clip(
    row: dict[str, Any],
    cols: dict[str, np.ndarray] | None,
    config: CurateConfig,
    g1: G1,
    body_perm: np.ndarray,
) -> Curated:
    """One original clip: its curated row and frames, and its mirrored copy when accepted."""
    if row["status"] != "ok" or cols is None:
        return Curated(_finish(row, config), None)
    fps = float(row["fps"])
    command, how = smooth_command(
        raw_command(cols["root_pos"], cols["root_quat"], fps), fps, config.command
    )
    speed = np.hypot(command[:, 0], command[:, 1])
    posture = Posture.of(cols["root_pos"], cols["joint_pos"], g1)
    gait = classify(speed, cols["contact"], fps, config.classify, posture, command[:, 2])
    new = _finish(
        {
            **row,
            "motion_class": gait.motion_class,
            "segments": gait.segments,
            "speed_mean": float(speed.mean()),
            "speed_max": float(speed.max()),
            "duty_factor": float(gait.duty.mean()),
            "cadence_spm": gait.cadence_spm,
            "command_filter": how,
            "mirror": False,
            "mirror_of": None,
        },
        config,
        [r] if (r := feasibility_reason(cols, command, fps, config.reject["feasibility"])) else [],
    )
    columns = {**cols, "command": command.astype(np.float32)}
    out = Curated(new, columns)
    if config.mirror["enabled"] and new["accepted"]:
        mcols = mirror_columns(columns, g1, body_perm)
        out.mirror_row = _finish(
            mirror_row(new, mcols["joint_pos"], g1, config.mirror["suffix"]), config
        )
        out.mirror_columns = mcols
    return out


def _chunks(rows: list[dict[str, Any]], max_frames: int) -> list[list[dict[str, Any]]]:
    chunks: list[list[dict[str, Any]]] = [[]]
    frames = 0
    for row in rows:
        n = int(row.get("n_frames") or 0)
        if chunks[-1] and frames + n > max_frames:
            chunks.append([])
            frames = 0
        chunks[-1].append(row)
        frames += n
    return [c for c in chunks if c]


class _Curation:
    """Curates chunk by chunk; the frames pass re-reads a chunk unless there is only one."""

    def __init__(self, store: ClipStore, version: int, config: CurateConfig, g1: G1):
        self.store, self.version, self.config, self.g1 = store, version, config, g1
        roles = store.frames_schema().field("body_pos").metadata
        self.body_perm = body_permutation(_roles(roles) or list(g1.key_bodies))
        self._cache: dict[int, list[Curated]] = {}

    def _arrays(self, rows: list[dict[str, Any]]) -> FrameArrays | None:
        ids = [r["clip_id"] for r in rows if r["status"] == "ok" and r["frames_sha256"]]
        if not ids:
            return None
        return read_arrays(
            self.store,
            self.version,
            tuple(FRAME_VECTORS),
            accepted_only=False,
            include_mirrors=False,
            clip_ids=ids,
        )

    def curate(self, index: int, rows: list[dict[str, Any]], keep: bool) -> list[Curated]:
        if index in self._cache:
            return self._cache[index]
        arrays = self._arrays(rows)
        where = {c: i for i, c in enumerate(arrays.clip_ids)} if arrays else {}
        out = []
        for row in rows:
            i = where.get(row["clip_id"])
            cols = arrays.clip(i) if arrays is not None and i is not None else None
            out.append(curate_clip(row, cols, self.config, self.g1, self.body_perm))
        if keep:
            self._cache[index] = out
        return out

    def rows(self, index: int, rows: list[dict[str, Any]], keep: bool) -> list[Curated]:
        """The curated rows of a chunk, its frames dropped unless kept for the frames pass."""
        out = self.curate(index, rows, keep)
        if keep:
            return out
        return [Curated(c.row, None, c.mirror_row, None) for c in out]


def _roles(meta: dict[bytes, bytes] | None) -> list[str] | None:
    import json

    raw = (meta or {}).get(b"runlab.names")
    if not raw:
        return None
    names = json.loads(raw)
    return [n[:-2] for n in names[::3]]


def _frames(results: list[Curated]) -> pa.Table | None:
    tables = []
    for c in results:
        if c.columns is not None:
            tables.append(frames_table(c.row["clip_id"], c.columns, float(c.row["fps"])))
        if c.mirror_row is not None and c.mirror_columns is not None:
            tables.append(
                frames_table(c.mirror_row["clip_id"], c.mirror_columns, float(c.mirror_row["fps"]))
            )
    return pa.concat_tables(tables) if tables else None


def run_curate(store_root: str | Path, config: CurateConfig) -> dict[str, Any]:
    """Curate the latest store version; returns the run summary (see ``summarise``)."""
    store = ClipStore(store_root)
    if not store.exists():
        raise StoreError(f"no clip store at {store_root}: run `python workflow.py retarget` first")
    base = store.latest_version()
    if base is None:
        raise StoreError(f"the clip store at {store_root} has no version yet: nothing to curate")
    rows = store.clips(base).to_pylist()
    plan = plan_curation(rows, config)
    if not plan.to_curate and not plan.remove:
        return summarise(store, base, base, plan, [], config, changed=False)
    g1 = load_g1()
    chunks = _chunks(plan.to_curate, config.max_frames)
    cur = _Curation(store, base, config, g1)
    single = len(chunks) == 1
    results = [c for i, chunk in enumerate(chunks) for c in cur.rows(i, chunk, single)]
    new_rows = [r for c in results for r in (c.row, c.mirror_row) if r is not None]

    def frames() -> Iterator[pa.Table]:
        for i, chunk in enumerate(chunks):
            table = _frames(cur.curate(i, chunk, False))
            if table is not None:
                yield table

    info = store.version_info(base)
    version = store.commit(
        frames(),
        clips_table(new_rows),
        replaced_clip_ids=plan.remove,
        metadata={
            "stage": "curate",
            "config_hash": config.hash,
            "config": config.raw,
            "source": f"store version {base}",
            "inputs": {"store_version": base, "content_hash": info.metadata.get("content_hash")},
            "input_sha256": {r["clip_id"]: r["source_sha256"] for r in plan.to_curate},
            "counts": _counts(plan, results),
        },
    )
    return summarise(store, base, version, plan, results, config, changed=True)


def _counts(plan: Plan, results: list[Curated]) -> dict[str, Any]:
    rows = [c.row for c in results]
    mirrors = [c.mirror_row for c in results if c.mirror_row is not None]
    reasons: Counter[str] = Counter()
    for r in rows + mirrors:
        reasons.update({x.split(":", 1)[0] for x in r["reject_reasons"]})
    return {
        "curated": len(rows),
        "up_to_date": len(plan.up_to_date),
        "accepted": sum(r["accepted"] for r in rows),
        "rejected": sum(not r["accepted"] for r in rows),
        "mirrored": len(mirrors),
        "mirrors_rejected": sum(not m["accepted"] for m in mirrors),
        "mirrors_replaced": len(plan.remove),
        "classes": dict(Counter(r["motion_class"] for r in rows if r["status"] == "ok")),
        "reject_reasons": dict(reasons),
    }


def summarise(
    store: ClipStore,
    base: int,
    version: int,
    plan: Plan,
    results: list[Curated],
    config: CurateConfig,
    changed: bool,
) -> dict[str, Any]:
    from runlab.datasets.queries import all_histograms

    hists = all_histograms(store, version)
    speed = {s: h["speed"] for s, h in hists.items()}
    return {
        "stage": "curate",
        "store": str(store.root),
        "base_version": base,
        "store_version": version,
        "changed": changed,
        "config_hash": config.hash,
        "counts": _counts(plan, results),
        "store_counts": store.version_info(version).metadata.get("store_counts"),
        "rejected": [
            {"clip_id": c.row["clip_id"], "reasons": c.row["reject_reasons"]}
            for c in results
            if not c.row["accepted"]
        ],
        "speed_histogram": {
            s: {
                "total": h.total,
                "rarest_to_commonest": h.rarest_to_commonest(),
                "counts": h.counts.tolist(),
            }
            for s, h in speed.items()
        },
        "speed_edges": next(iter(speed.values())).edges.tolist() if speed else [],
        "limits": limit_report([c.row for c in results], config),
        "sources": dict(
            Counter(r["clip_id"].split("/", 1)[0] for r in store.clips(version).to_pylist())
        ),
    }


def source_counts(store: ClipStore, version: int) -> dict[str, int]:
    """Clips of the version per source dataset (the first part of the clip id): where they came
    from, so a user's store that holds other clips than theirs shows it."""
    ids = store.clips(version).column("clip_id").to_pylist()
    return dict(Counter(str(i).split("/", 1)[0] for i in ids))


def limit_report(rows: list[dict[str, Any]], config: CurateConfig) -> list[dict[str, Any]]:
    """Each metric limit against the distribution of its metric over the curated clips: how many
    break it, and the quantiles, so a user sees whether a limit or the data is off."""
    out = []
    for rule in config.metric_rules:
        values = np.array(
            [float(r[rule.column]) for r in rows if r.get(rule.column) is not None], dtype=float
        )
        values = values[np.isfinite(values)]
        high = values > rule.max if rule.max is not None else np.zeros(len(values), bool)
        low = values < rule.min if rule.min is not None else np.zeros(len(values), bool)
        names = ("min_value", "median", "p90", "max_value")
        quantiles = np.quantile(values, [0.0, 0.5, 0.9, 1.0]) if len(values) else None
        out.append({
            "column": rule.column, "max": rule.max, "min": rule.min, "n": len(values),
            "failing": int((high | low).sum()),
            **{k: None if quantiles is None else float(q)
               for k, q in zip(names, quantiles if quantiles is not None else names, strict=True)},
        })  # fmt: skip
    return out
