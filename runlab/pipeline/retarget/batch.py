"""Retarget a folder of clips into the clip store: discover, skip what is done, run, commit once.

A clip whose input sha256 and retarget-config hash are already in the latest store version is not
retargeted again. Failures are stored as rows with their reason; the rest of the batch goes on.
A failure never replaces a clip the latest version holds good (it is reported, the row stays),
and a batch in which every clip fails commits nothing: ``BatchFailed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from runlab.config import config_hash, file_sha256
from runlab.datasets.records import clips_table, frames_table
from runlab.datasets.schema import QUALITY_METRICS
from runlab.datasets.store import ClipStore
from runlab.pipeline.retarget.backends import make_backend
from runlab.pipeline.retarget.clip_job import ClipJob, ClipOutcome, clip_id_for, process_clip
from runlab.pipeline.retarget.config import RetargetConfig

ROBOT_SUFFIXES = {".csv", ".pkl"}


@dataclass
class Discovery:
    jobs: list[tuple[Path, str]] = field(default_factory=list)  # (path, kind)
    skipped: list[tuple[Path, str]] = field(default_factory=list)  # (path, reason)


def classify(path: Path) -> tuple[str | None, str]:
    """The source kind of one file (amass / bvh / robot), or None with the reason."""
    name = path.name
    if name.startswith("._") or name.startswith("."):
        return None, "hidden file"
    if name == "shape.npz" or name.endswith("_stagei.npz"):
        return None, "AMASS shape/stage-i file, not a motion"
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh", ""
    if suffix in ROBOT_SUFFIXES:
        return "robot", ""
    if suffix == ".npz":
        from runlab.pipeline.sources.formats import detect_format

        try:
            fmt = detect_format(path)
        except Exception:  # unreadable: let the reader report it with the file and key
            fmt = None
        if fmt == "mjlab-npz":
            return "robot", ""
        return "amass", ""
    return None, f"unsupported file type {suffix or '(none)'}"


def discover(source: Path) -> Discovery:
    found = Discovery()
    files = [source] if source.is_file() else sorted(p for p in source.rglob("*") if p.is_file())
    for path in files:
        if path.suffix == ".json" and path.with_suffix("").exists():
            continue  # sidecar of a CSV (its frame rate)
        kind, reason = classify(path)
        if kind:
            found.jobs.append((path, kind))
        else:
            found.skipped.append((path, reason))
    return found


def run_retarget(
    source: Path,
    store_root: Path,
    config: RetargetConfig,
    body_models: Path | None,
    body_models_synthetic: bool,
    *,
    workers: int = 1,
    backend: str = "process",
    ray_address: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    source = Path(source)
    if not source.exists():
        raise FileNotFoundError(f"retarget source {source} does not exist")
    root = source if source.is_dir() else source.parent
    store = ClipStore(store_root)
    found = discover(source)
    done = _done_clips(store)
    cfg_hash = config_hash(config.raw)
    jobs, up_to_date = [], []
    ids = [clip_id_for(path, root) for path, _ in found.jobs]
    for (path, kind), cid in zip(found.jobs, ids, strict=True):
        if ids.count(cid) > 1:  # e.g. walk.csv next to walk.npz: keep both, told apart
            cid = f"{cid}_{path.suffix.lstrip('.').lower()}"
        sha = file_sha256(path)
        if done.get(cid, Done("", "", "")).inputs == (sha, cfg_hash):
            up_to_date.append(cid)
            continue
        jobs.append(ClipJob(path, cid, sha, kind, config.raw, body_models, body_models_synthetic))
    if jobs:
        from runlab.pipeline.retarget.ik import check_ik_config

        check_ik_config(config)
    outcomes = _run_jobs(jobs, workers, backend, ray_address, progress)
    skipped = [(o.clip_id, o.error) for o in outcomes if o.error and o.error.startswith("skipped")]
    attempted = [o for o in outcomes if not (o.error and o.error.startswith("skipped"))]
    _fail_if_all_failed(attempted)
    # A failure never replaces a clip the latest version holds good: reported, the row stays.
    kept = [o for o in attempted if o.error and done.get(o.clip_id, Done("", "", "")).ok]
    kept_ids = {o.clip_id for o in kept}
    stored = [o for o in attempted if o.clip_id not in kept_ids]
    version = store.latest_version()
    if stored:
        frames = [frames_table(o.clip_id, o.frames, o.fps) for o in stored if o.frames is not None]
        frames_tbl = pa.concat_tables(frames) if frames else None
        from runlab.datasets.schema import FRAMES_SCHEMA

        version = store.commit(
            frames_tbl if frames_tbl is not None else FRAMES_SCHEMA.empty_table(),
            clips_table([o.row for o in stored]),
            replaced_clip_ids=[o.clip_id for o in stored if o.clip_id in done],
            metadata={
                "stage": "retarget",
                "config_hash": cfg_hash,
                "source": str(source),
                "input_sha256": {o.clip_id: o.row["source_sha256"] for o in stored},
                "counts": {
                    "processed": len(stored),
                    "ok": sum(o.error is None for o in stored),
                    "failed": sum(o.error is not None for o in stored),
                },
            },
        )
    summary = _summary(source, store, version, found, up_to_date, stored, skipped, workers,
                       backend, body_models, body_models_synthetic)  # fmt: skip
    summary["counts"]["kept_good"] = len(kept)
    summary["kept_good"] = [{"clip_id": o.clip_id, "error": o.error} for o in kept]
    return summary


class BatchFailed(RuntimeError):
    """Every clip of a batch failed: nothing is committed."""


@dataclass(frozen=True)
class Done:
    """What the latest store version holds for a clip."""

    sha256: str
    config_hash: str
    status: str

    @property
    def inputs(self) -> tuple[str, str]:
        return self.sha256, self.config_hash

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _fail_if_all_failed(attempted: list[ClipOutcome]) -> None:
    failed = [o for o in attempted if o.error]
    if attempted and len(failed) == len(attempted):
        first = " ".join(str(failed[0].error).split())
        raise BatchFailed(
            f"every clip failed ({len(failed)} of {len(attempted)}), nothing was stored; "
            f"first: {failed[0].clip_id}: {first}"
        )


def _done_clips(store: ClipStore) -> dict[str, Done]:
    if not store.exists():
        return {}
    table = store.clips()
    rows = zip(
        table["clip_id"].to_pylist(),
        table["source_sha256"].to_pylist(),
        table["retarget_config_hash"].to_pylist(),
        table["status"].to_pylist(),
        table["mirror"].to_pylist(),
        strict=True,
    )
    return {i: Done(s, c, st) for i, s, c, st, m in rows if not m}


def _run_jobs(jobs, workers, backend, ray_address, progress) -> list[ClipOutcome]:
    if not jobs:
        return []
    runner = make_backend(backend, workers, ray_address)
    outcomes: list[ClipOutcome] = []
    columns = (TextColumn("[bold]retarget"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("{task.description}"))  # fmt: skip
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task("", total=len(jobs))
        for outcome in runner.map_unordered(process_clip, jobs):
            outcomes.append(outcome)
            status = "[red]failed" if outcome.error else "ok"
            bar.update(task, advance=1, description=f"{outcome.clip_id} {status}")
    return sorted(outcomes, key=lambda o: o.clip_id)


def aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over clips plus the worst clip for each quality metric; throughput over all frames."""
    ok = [r for r in rows if r.get("status") == "ok"]
    out: dict[str, Any] = {"clips": len(ok)}
    for name in QUALITY_METRICS:
        values = [r["metrics"][name] for r in ok if name in r.get("metrics", {})]
        if values:
            out[name] = {"mean": float(np.mean(values)), "max": float(np.max(values))}
    frames = sum(r["metrics"]["frames"] for r in ok)
    seconds = sum(r["metrics"]["frames"] / r["metrics"]["throughput_fps"] for r in ok
                  if r["metrics"].get("throughput_fps"))  # fmt: skip
    out["frames"] = int(frames)
    if seconds:
        out["throughput_frames_per_s_per_core"] = frames / seconds
    return out


def per_subject_scale(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The scale fit of each subject (identical across a subject's clips for AMASS: one shape)."""
    out: dict[str, Any] = {}
    for r in rows:
        fit = r.get("scale_fit")
        if r.get("status") != "ok" or not isinstance(fit, dict):
            continue
        entry = out.setdefault(str(r.get("subject")), {"clips": 0, **fit})
        entry["clips"] += 1
    return out


def _summary(source, store, version, found, up_to_date, stored, skipped, workers, backend,
             body_models, synthetic) -> dict[str, Any]:  # fmt: skip
    rows = [o.row for o in stored]
    failed = [{"clip_id": o.clip_id, "error": o.error} for o in stored if o.error]
    return {
        "stage": "retarget",
        "source": str(source),
        "store": str(store.root),
        "store_version": version,
        "body_models": "synthetic" if synthetic else str(body_models),
        "workers": workers,
        "backend": backend,
        "counts": {
            "files": len(found.jobs) + len(found.skipped),
            "retargeted": sum(o.error is None for o in stored),
            "failed": len(failed),
            "up_to_date": len(up_to_date),
            "skipped_files": len(found.skipped) + len(skipped),
        },
        "failed": failed,
        "skipped_files": [{"file": str(p), "reason": r} for p, r in found.skipped]
        + [{"file": c, "reason": r} for c, r in skipped],
        "aggregate": aggregate(rows),
        "subjects": per_subject_scale(rows),
        "clips": [
            {
                "clip_id": r["clip_id"],
                "frames": r.get("n_frames"),
                "scale_fit": r.get("scale_fit"),
                **{k: round(v, 3) for k, v in (r.get("metrics") or {}).items()},
            }
            for r in rows
            if r.get("status") == "ok"
        ],
    }
