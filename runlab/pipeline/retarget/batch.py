"""Retarget a folder of clips into the clip store: discover, skip what is done, run, commit.

A clip whose input sha256, retarget-config hash and (for AMASS) body-model files are already in
the latest store version is not retargeted again; a clip stored as failed is tried again with
``retry_failed``. Failures are stored as rows with their reason; the rest of the run goes on.
A failure never replaces a clip the latest version holds good (it is reported, the row stays),
and a run in which every clip fails commits nothing: ``BatchFailed``.

Results are committed in batches (``[batches]`` of ``assets/store.toml``: every N clips or M
seconds), so a crash, a kill or a full disk loses at most the batch in flight, and the next run
skips what was committed. Ctrl-C commits what is done and raises ``RetargetInterrupted``.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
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
from runlab.datasets.store_config import load_store_config
from runlab.datasets.writable import check_store_writable
from runlab.pipeline.retarget.backends import make_backend
from runlab.pipeline.retarget.clip_job import (
    ClipJob,
    ClipOutcome,
    clip_id_for,
    lost_outcome,
    process_clip,
)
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
    retry_failed: bool = False,
    commit_every: int | None = None,
    bvh_map: Any = None,
) -> dict[str, Any]:
    """Retarget (or import) every motion file under ``source`` into the store; ``bvh_map`` (a
    ``bvh_rig.RigMapping``) names the joints of BVH files whose rig is not recognised."""
    source = Path(source)
    if not source.exists():
        raise FileNotFoundError(f"retarget source {source} does not exist")
    batches = load_store_config().batches
    every = int(commit_every or batches.clips)
    check_store_writable(Path(store_root), batches.min_free_mb)  # before any IK work
    root = source if source.is_dir() else source.parent
    store = ClipStore(store_root)
    found = discover(source)
    done = _done_clips(store)
    cfg_hash = config_hash(config.raw)
    model_label = None
    if body_models is not None and any(kind == "amass" for _, kind in found.jobs):
        from runlab.pipeline.sources.body_model import body_model_fingerprint

        label = "synthetic" if body_models_synthetic else str(body_models)
        model_label = f"{label}#{body_model_fingerprint(body_models)[:16]}"
    jobs, up_to_date = [], []
    ids = [clip_id_for(path, root) for path, _ in found.jobs]
    for (path, kind), cid in zip(found.jobs, ids, strict=True):
        if ids.count(cid) > 1:  # e.g. walk.csv next to walk.npz: keep both, told apart
            cid = f"{cid}_{path.suffix.lstrip('.').lower()}"
        sha = file_sha256(path)
        models = model_label if kind == "amass" else None
        if kind == "bvh" and bvh_map is not None:
            models = bvh_map.key
        known = done.get(cid)
        if known and known.inputs == (sha, cfg_hash, models) and (known.ok or not retry_failed):
            up_to_date.append(cid)
            continue
        jobs.append(ClipJob(path, cid, sha, kind, config.raw, body_models, body_models_synthetic,
                            models, bvh_map if kind == "bvh" else None))  # fmt: skip
    if jobs:
        from runlab.pipeline.retarget.ik import check_ik_config

        check_ik_config(config)
    batch = _Batches(store, done, cfg_hash, source, every, batches.seconds)
    interrupted = False
    try:
        for outcome in _run_jobs(jobs, workers, backend, ray_address, progress):
            batch.add(outcome)
    except KeyboardInterrupt:
        interrupted = True
    batch.flush()
    if interrupted:
        raise RetargetInterrupted(
            f"interrupted: {batch.committed_ok} clips retargeted and committed (store version "
            f"{batch.version}), {len(jobs) - len(batch.seen)} not done; run the same command "
            "again to continue with the rest"
        )
    _fail_if_all_failed(batch.attempted)
    summary = _summary(source, store, batch.version, found, up_to_date, batch.stored,
                       batch.skipped, workers, backend, body_models,
                       body_models_synthetic)  # fmt: skip
    summary["counts"]["kept_good"] = len(batch.kept)
    summary["counts"]["commits"] = batch.commits
    summary["kept_good"] = [{"clip_id": o.clip_id, "error": o.error} for o in batch.kept]
    return summary


class RetargetInterrupted(RuntimeError):
    """Ctrl-C during a run: what was done is committed; the message says how much."""


class _Batches:
    """Outcomes as they arrive, committed every ``every`` clips or ``seconds`` seconds.

    Failed outcomes wait until the run has a success, so a run in which every clip fails commits
    nothing; a failure never replaces a clip the latest version holds good."""

    def __init__(self, store, done, cfg_hash, source, every: int, seconds: float):
        self.store, self.done, self.cfg_hash, self.source = store, done, cfg_hash, source
        self.every, self.seconds = every, seconds
        self.pending: list[ClipOutcome] = []
        self.stored: list[ClipOutcome] = []
        self.kept: list[ClipOutcome] = []
        self.skipped: list[tuple[str, str | None]] = []
        self.attempted: list[ClipOutcome] = []
        self.seen: set[str] = set()
        self.version = store.latest_version()
        self.commits = 0
        self.last = time.monotonic()

    @property
    def committed_ok(self) -> int:
        return sum(o.error is None for o in self.stored)

    def add(self, outcome: ClipOutcome) -> None:
        self.seen.add(outcome.clip_id)
        if outcome.error and outcome.error.startswith("skipped"):
            self.skipped.append((outcome.clip_id, outcome.error))
            return
        self.attempted.append(outcome)
        self.pending.append(outcome)
        if len(self.pending) >= self.every or time.monotonic() - self.last >= self.seconds:
            self.flush()

    def flush(self) -> None:
        with _no_interrupts():
            self._flush()

    def _flush(self) -> None:
        if not any(o.error is None for o in self.attempted):
            return  # only failures so far: nothing is committed
        batch, self.pending = self.pending, []
        self.last = time.monotonic()
        kept = [o for o in batch if o.error and self.done.get(o.clip_id, _NONE).ok]
        kept_ids = {o.clip_id for o in kept}
        stored = [o for o in batch if o.clip_id not in kept_ids]
        self.kept += kept
        if not stored:
            return
        try:
            self.version = _commit(self.store, stored, self.done, self.cfg_hash, self.source,
                                   self.commits)  # fmt: skip
        except Exception as exc:
            raise CommitFailed(
                f"committing {len(stored)} clips to {self.store.root} failed: "
                f"{type(exc).__name__}: {' '.join(str(exc).split())}; the "
                f"{self.committed_ok} clips committed before are kept (store version "
                f"{self.version}); free space or fix the store and run again to continue"
            ) from exc
        self.stored += stored
        self.commits += 1


@contextmanager
def _no_interrupts() -> Iterator[None]:
    """Ctrl-C while a batch is being committed waits for the commit to finish."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class CommitFailed(RuntimeError):
    """A batch could not be committed (disk full, store removed): earlier batches stay."""


def _commit(store, stored: list[ClipOutcome], done, cfg_hash, source, index: int) -> int:
    from runlab.datasets.schema import FRAMES_SCHEMA

    frames = [frames_table(o.clip_id, o.frames, o.fps) for o in stored if o.frames is not None]
    frames_tbl = pa.concat_tables(frames) if frames else FRAMES_SCHEMA.empty_table()
    return store.commit(
        frames_tbl,
        clips_table([o.row for o in stored]),
        replaced_clip_ids=[o.clip_id for o in stored if o.clip_id in done],
        metadata={
            "stage": "retarget",
            "config_hash": cfg_hash,
            "source": str(source),
            "batch": index,
            "input_sha256": {o.clip_id: o.row["source_sha256"] for o in stored},
            "counts": {
                "processed": len(stored),
                "ok": sum(o.error is None for o in stored),
                "failed": sum(o.error is not None for o in stored),
            },
        },
    )


class BatchFailed(RuntimeError):
    """Every clip of a batch failed: nothing is committed."""


@dataclass(frozen=True)
class Done:
    """What the latest store version holds for a clip."""

    sha256: str
    config_hash: str
    status: str
    body_model: str | None = None  # "<folder or synthetic>#<fingerprint>" for AMASS clips

    @property
    def inputs(self) -> tuple[str, str, str | None]:
        return self.sha256, self.config_hash, self.body_model

    @property
    def ok(self) -> bool:
        return self.status == "ok"


_NONE = Done("", "", "")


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
        table["body_model"].to_pylist(),
        table["mirror"].to_pylist(),
        strict=True,
    )
    return {i: Done(s, c, st, b) for i, s, c, st, b, m in rows if not m}


def _run_jobs(jobs, workers, backend, ray_address, progress) -> Iterator[ClipOutcome]:
    """Outcomes as they finish (the caller commits them in batches)."""
    if not jobs:
        return
    runner = make_backend(backend, workers, ray_address)
    columns = (TextColumn("[bold]retarget"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TextColumn("{task.description}"))  # fmt: skip
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task("", total=len(jobs))
        for outcome in runner.map_unordered(process_clip, jobs, lost_outcome):
            status = "[red]failed" if outcome.error else "ok"
            bar.update(task, advance=1, description=f"{outcome.clip_id} {status}")
            yield outcome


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


def looks_like(outcome: ClipOutcome) -> str | None:
    """The motion class curation would give the clip (stand, walk, run, mixed or other), from
    its stored root trajectory and foot contacts: which clips of a source look like locomotion."""
    if outcome.frames is None:
        return None
    from runlab.pipeline.curate.commands import raw_command, smooth_command
    from runlab.pipeline.curate.config import load_curate_config
    from runlab.pipeline.curate.gait import Posture, classify
    from runlab.robot import load_g1

    cfg = load_curate_config()
    f = outcome.frames
    command, _ = smooth_command(
        raw_command(f["root_pos"], f["root_quat"], outcome.fps), outcome.fps, cfg.command
    )
    speed = np.hypot(command[:, 0], command[:, 1])
    posture = Posture.of(f["root_pos"], f["joint_pos"], load_g1())
    gait = classify(speed, f["contact"], outcome.fps, cfg.classify, posture, command[:, 2])
    return gait.motion_class


def _summary(source, store, version, found, up_to_date, stored, skipped, workers, backend,
             body_models, synthetic) -> dict[str, Any]:  # fmt: skip
    rows = [o.row for o in stored]
    classes = {o.clip_id: looks_like(o) for o in stored if o.error is None}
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
                "looks_like": classes.get(r["clip_id"]),
                "scale_fit": r.get("scale_fit"),
                "repairs": r.get("repairs"),
                "source_skeleton": r.get("source_skeleton"),
                **{k: round(v, 3) for k, v in (r.get("metrics") or {}).items()},
            }
            for r in rows
            if r.get("status") == "ok"
        ],
    }
