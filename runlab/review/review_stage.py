"""The ``review`` stage: Rerun recordings of a store version, its clips and the latest CMG.

Writes ``.rrd`` files headless under ``<data>/runs/review/v<store version>/`` (or ``--out``):
``store.rrd``, ``clips/<clip id>.rrd`` and, when a train-cmg run exists, ``cmg.rrd``; each is
``rollouts/<variant>/<episode>.rrd`` for policy episodes read back from the latest eval-policy
MCAP files; each is checked with ``rerun rrd verify``. ``--spawn`` opens them in the native
viewer, ``--serve`` hosts the web viewer on them until interrupted.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from rich.console import Group
from rich.table import Table

from runlab.paths import runs_dir, store_dir
from runlab.stages import StageContext


def _clip_path(out: Path, clip_id: str) -> Path:
    parts = [p for p in clip_id.replace("\\", "/").split("/") if p not in ("", ".", "..")]
    return out.joinpath("clips", *parts).with_suffix(".rrd")


def _clear(out: Path) -> None:
    """Remove the recordings of an earlier run in ``out`` (only files this stage writes)."""
    shutil.rmtree(out / "clips", ignore_errors=True)
    shutil.rmtree(out / "rollouts", ignore_errors=True)
    for name in ("store.rrd", "cmg.rrd", "run.json"):
        (out / name).unlink(missing_ok=True)


def _clip_recordings(ctx: StageContext, store, version: int, out: Path, g1, geometry, config):
    from runlab.review.clip import record_clip
    from runlab.review.clip_data import pick_clip_ids, read_clip
    from runlab.review.human import HumanSourceError, recompute_human

    cfg = config.section("clips")
    done = []
    for clip_id in pick_clip_ids(store, version, ctx.options.get("clip"), int(cfg["count"])):
        clip = read_clip(store, version, clip_id)
        overlay, notes = None, []
        if cfg["human"]:
            try:
                overlay = recompute_human(clip.row, ctx.data_root, g1)
            except HumanSourceError as exc:
                notes.append(f"no human overlay: {exc}")
        done.append(
            record_clip(_clip_path(out, clip_id), clip, geometry, g1, config, overlay, notes)
            | {"view": "clip"}
        )
    return done


def _cmg_recording(ctx: StageContext, store, version: int, out: Path, g1, geometry, config):
    import numpy as np

    from runlab.review.clip_data import ReviewError
    from runlab.review.cmg_sweep import CMGSweep, generate_sweep, load_cmg_run, store_windows
    from runlab.review.cmg_view import record_cmg

    try:
        gen, info = load_cmg_run(ctx.options.get("cmg_run"), runs_dir(ctx.data_root, "train-cmg"))
    except ReviewError as exc:
        return None, f"no CMG sweep: {exc}"
    fps, ramp, grid = generate_sweep(gen, config, g1.joint_names)
    tol = np.asarray(config.section("cmg")["data_tolerance"], dtype=np.float64)
    commands = np.array([lane.command[0] for lane in grid])
    data = store_windows(store, version, commands, grid[0].n_frames, tol) if grid else []
    notes = []
    if info.get("store_version") not in (None, version):
        notes.append(
            f"the generator trained on store version {info['store_version']}; the data "
            f"beside it is from version {version}"
        )
    sweep = CMGSweep(fps, ramp, grid, tuple(data), info)
    return record_cmg(out / "cmg.rrd", sweep, geometry, g1, config, notes) | {"view": "cmg"}, None


def policy_eval_dir(ctx: StageContext) -> Path | None:
    """``--policy-eval`` (a folder), else the run of the last eval-policy summary, else None."""
    given = ctx.options.get("policy_eval")
    if given:
        return Path(given)
    summary = ctx.summary_path("eval-policy")
    if not summary.is_file():
        return None
    return Path(json.loads(summary.read_text())["run_dir"])


def _rollout_recordings(ctx: StageContext, out: Path, g1, geometry, config):
    from runlab.review.rollout_view import load_rollouts, record_rollout

    folder = policy_eval_dir(ctx)
    if folder is None or not folder.is_dir():
        return [], "policy rollouts: no eval-policy run yet (python workflow.py eval-policy)"
    section = config.section("rollouts")
    wanted, episodes = set(section["schedules"]), int(section["episodes"])

    def picked(path: Path) -> bool:
        schedule, _, index = path.stem.rpartition("-")
        return schedule in wanted and index.isdigit() and int(index) < episodes

    files = sorted(p for p in folder.glob("*/mcap/*/*.mcap") if picked(p))
    if not files:
        return [], f"policy rollouts: no MCAP episodes of {sorted(wanted)} under {folder}"
    from runlab.sim.mcap_log import EpisodeFileError

    done, bad = [], []
    for path in files:
        try:
            (rollout,) = load_rollouts(path)
        except EpisodeFileError as exc:  # one unreadable episode must not stop the others
            bad.append(str(exc))
            continue
        variant, setting = path.parts[-4], path.parts[-2]
        target = out / "rollouts" / variant / f"{setting}-{path.stem}.rrd"
        target.parent.mkdir(parents=True, exist_ok=True)
        done.append(
            record_rollout(target, rollout, geometry, g1, config)
            | {"view": "rollout", "mcap": str(path)}
        )
    return done, ("policy rollouts skipped: " + "; ".join(bad)) if bad else None


def run(ctx: StageContext) -> dict[str, Any]:
    import runlab
    from runlab.datasets.store import ClipStore
    from runlab.review.config import load_review_config
    from runlab.review.robot_model import geometry_from_config
    from runlab.review.store_view import record_store
    from runlab.review.verify import verify_rrd
    from runlab.robot import load_g1

    started = time.perf_counter()
    opts = ctx.options
    config = load_review_config(opts.get("set"))
    store = ClipStore(Path(opts.get("store") or store_dir(ctx.data_root)))
    version = store.resolve(opts.get("store_version"))
    out = (
        Path(opts["out"]) if opts.get("out") else runs_dir(ctx.data_root, "review") / f"v{version}"
    )
    _clear(out)
    g1 = load_g1()
    geometry = geometry_from_config(g1.mj_model, config)
    notes: list[str] = []
    recordings = [record_store(out / "store.rrd", store, version, config) | {"view": "store"}]
    recordings += _clip_recordings(ctx, store, version, out, g1, geometry, config)
    cmg, note = _cmg_recording(ctx, store, version, out, g1, geometry, config)
    if cmg:
        recordings.append(cmg)
    if note:
        notes.append(note)
    rollouts, note = _rollout_recordings(ctx, out, g1, geometry, config)
    recordings += rollouts
    if note:
        notes.append(note)
    for rec in recordings:
        verify_rrd(rec["path"])
        rec["verified"] = True
        rec["bytes"] = Path(rec["path"]).stat().st_size
    summary = {
        "store": str(store.root),
        "store_version": version,
        "out": str(out),
        "config_hash": config.hash,
        "recordings": recordings,
        "notes": notes,
        "runlab_version": runlab.__version__,
        "seconds": round(time.perf_counter() - started, 1),
    }
    (out / "run.json").write_text(
        json.dumps({"stage": "review", **summary}, indent=2, sort_keys=True, default=str)
    )
    _open(opts, [Path(r["path"]) for r in recordings], config, summary)
    return summary


def _open(opts: dict[str, Any], paths: list[Path], config, summary: dict[str, Any]) -> None:
    from runlab.review.viewer import serve_web, spawn_native

    if opts.get("spawn"):
        spawn_native(paths)
        summary["spawned"] = True
    if opts.get("serve"):
        v = config.section("viewer")
        viewer = serve_web(paths, int(v["web_port"]), int(v["grpc_port"]), str(v["bind"]))
        summary["served"] = viewer.url
        print(f"web viewer: {viewer.url}  (Ctrl-C to stop)", flush=True)
        try:
            while viewer.process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            viewer.stop()


def render(summary: dict[str, Any]):
    head = Table(title=f"review → {summary['out']}", show_header=False)
    head.add_row("store version", str(summary["store_version"]))
    head.add_row("seconds", str(summary.get("seconds")))
    table = Table(title="recordings")
    for col in ("view", "file", "MB", "verified"):
        table.add_column(col)
    out = Path(summary["out"])
    for r in summary["recordings"]:
        path = Path(r["path"])
        name = str(path.relative_to(out)) if path.is_relative_to(out) else str(path)
        table.add_row(
            r["view"],
            name,
            f"{r.get('bytes', 0) / 1e6:.1f}",
            "[green]yes" if r.get("verified") else "[red]no",
        )
    parts: list[Any] = [head, table]
    for r in summary["recordings"]:
        for n in r.get("notes") or []:
            parts.append(f"[dim]{r['view']} {r.get('clip_id', '')}: {n}[/dim]")
    for n in summary.get("notes") or []:
        parts.append(f"[yellow]note:[/yellow] {n}")
    if summary.get("served"):
        parts.append(f"served at {summary['served']}")
    return Group(*parts)
