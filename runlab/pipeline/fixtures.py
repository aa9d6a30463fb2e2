"""AMASS-format fixtures: runlab's own deterministic human locomotion, written as SMPL-H files.

Why: every stage must run on a fresh machine without licensed data, and the motion prior must
still see real gaits. ``generate_fixtures`` turns the clip list in ``assets/fixtures.toml`` into
``<out>/<subject>/<clip>_poses.npz`` files with exactly the keys, dtypes and shapes AMASS ships
(``poses`` (N, 156), ``trans``, ``betas`` (16,), 0-d ``gender`` / ``mocap_framerate``, ``dmpls``),
so the same readers handle fixtures and real AMASS. Files are byte-identical across runs: the
arrays come from seeded generation and the zip entries carry a fixed timestamp.
"""

from __future__ import annotations

import json
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import track

from runlab.config import ConfigError, config_hash, load_toml
from runlab.paths import fixtures_dir
from runlab.pipeline import gait
from runlab.pipeline.body_model import resolve_body_model_folder
from runlab.pipeline.gait_stats import clip_stats
from runlab.pipeline.synthetic_body import synthetic_template_joints

CONFIG_NAME = "fixtures.toml"
MANIFEST = "runlab_fixtures.json"  # marks a folder as generated here (and lists its files)
N_BETAS, N_DMPLS = 16, 8
GENDERS = ("male", "female", "neutral")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class FixtureClip:
    """One generated file and what it was commanded to do."""

    name: str
    subject: str
    gender: str
    path: Path
    fps: float
    n_frames: int
    duration: float
    seed: int
    commanded: dict[str, list[float]]  # min/max of speed, forward, lateral, yaw_rate
    planned: dict[str, float]  # the generator's own contact plan (for cross-checks)

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["path"] = str(self.path)
        return out


def load_config(config: dict | None = None) -> dict:
    """The fixture configuration, checked: subjects, clips and their references."""
    cfg = config if config is not None else load_toml(CONFIG_NAME)
    subjects = {s["name"]: s for s in cfg.get("subjects", [])}
    for s in subjects.values():
        if len(s["betas"]) != N_BETAS:
            raise ConfigError(f"subject {s['name']}: {len(s['betas'])} betas, need {N_BETAS}")
        if s["gender"] not in GENDERS:
            raise ConfigError(f"subject {s['name']}: gender {s['gender']!r} not in {GENDERS}")
    names = [c["name"] for c in cfg.get("clips", [])]
    if len(set(names)) != len(names):
        raise ConfigError("fixtures: clip names must be unique")
    for c in cfg["clips"]:
        if c["subject"] not in subjects:
            raise ConfigError(f"clip {c['name']}: unknown subject {c['subject']!r}")
        if c["fps"] <= 0 or c["duration"] <= 0:
            raise ConfigError(f"clip {c['name']}: fps and duration must be positive")
    unknown = set(cfg["output"]["small"]) - set(names)
    if unknown:
        raise ConfigError(f"fixtures: small set names unknown clips {sorted(unknown)}")
    return cfg


def select_clips(cfg: dict, small: bool) -> list[dict]:
    if not small:
        return list(cfg["clips"])
    wanted = set(cfg["output"]["small"])
    return [c for c in cfg["clips"] if c["name"] in wanted]


def amass_arrays(g: gait.Gait, betas: np.ndarray, gender: str) -> dict[str, np.ndarray]:
    """The exact AMASS SMPL-H ``*_poses.npz`` content, in AMASS's key order."""
    n = g.rotations.shape[0]
    return {
        "trans": np.ascontiguousarray(g.trans, dtype=np.float64),
        "gender": np.array(gender),
        "mocap_framerate": np.array(float(g.fps), dtype=np.float64),
        "betas": np.asarray(betas, dtype=np.float64).reshape(N_BETAS),
        "dmpls": np.zeros((n, N_DMPLS), dtype=np.float64),
        "poses": np.ascontiguousarray(g.rotations.reshape(n, -1), dtype=np.float64),
    }


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Like ``np.savez`` (stored zip of ``.npy`` members) but with fixed timestamps, atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, arr in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=_ZIP_TIME)
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)
    tmp.replace(path)


def _commanded(g: gait.Gait) -> dict[str, list[float]]:
    c = g.command
    cols = {"speed": np.hypot(c[:, 0], c[:, 1]), "forward": c[:, 0], "lateral": c[:, 1]}
    cols["yaw_rate"] = c[:, 2]
    return {k: [round(float(v.min()), 4), round(float(v.max()), 4)] for k, v in cols.items()}


def _planned(g: gait.Gait) -> dict[str, float]:
    return {
        "contact_left": round(float(g.contact[:, 0].mean()), 4),
        "contact_right": round(float(g.contact[:, 1].mean()), 4),
        "flight": round(float((~g.contact.any(axis=1)).mean()), 4),
        "run_fraction": round(float(g.run.mean()), 4),
    }


def generate_clip(cfg: dict, clip: dict, out_dir: Path) -> FixtureClip:
    """Synthesise one clip and write it; deterministic in the clip's seed."""
    subject = next(s for s in cfg["subjects"] if s["name"] == clip["subject"])
    betas = np.asarray(subject["betas"], dtype=np.float64)
    # The synthetic body model's own skeleton (its template carries a per-gender shape), so the
    # files are exact for the body model that later stages measure them with.
    rest = synthetic_template_joints("smplh", subject["gender"], betas)
    style = gait.Style.draw(np.random.default_rng(int(clip["seed"])), cfg["style"])
    schedule = gait.Schedule.from_config(clip)
    g = gait.synthesize(rest, schedule, float(clip["fps"]), float(clip["duration"]), cfg, style)
    path = out_dir / subject["name"] / f"{clip['name']}_poses.npz"
    write_npz(path, amass_arrays(g, betas, subject["gender"]))
    return FixtureClip(
        name=clip["name"],
        subject=subject["name"],
        gender=subject["gender"],
        path=path,
        fps=float(clip["fps"]),
        n_frames=int(g.rotations.shape[0]),
        duration=float(clip["duration"]),
        seed=int(clip["seed"]),
        commanded=_commanded(g),
        planned=_planned(g),
    )


def _remove_stale(out_dir: Path, keep: set[Path]) -> None:
    """Delete files this generator wrote before and no longer writes (never anything else)."""
    manifest = out_dir / MANIFEST
    if not manifest.is_file():
        return
    for rel in json.loads(manifest.read_text()).get("files", []):
        old = out_dir / rel
        if old not in keep and old.is_file() and old.name.endswith("_poses.npz"):
            old.unlink()


def generate_fixtures(
    out_dir: Path, config: dict | None = None, *, small: bool = False
) -> list[FixtureClip]:
    """Write the fixture clips under ``out_dir/<subject>/`` and return their metadata.

    ``small`` selects the short test subset named in ``[output].small``.
    """
    out_dir = Path(out_dir)
    cfg = load_config(config)
    clips = select_clips(cfg, small)
    out_dir.mkdir(parents=True, exist_ok=True)
    done = [
        generate_clip(cfg, c, out_dir)
        for c in track(clips, description="fixtures", disable=small, transient=True)
    ]
    _remove_stale(out_dir, {c.path for c in done})
    manifest = {
        "config_hash": config_hash(cfg),
        "small": small,
        "files": [c.path.relative_to(out_dir).as_posix() for c in done],
    }
    (out_dir / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    return done


def run_fixtures_stage(data_root: Path, *, small: bool = False) -> dict[str, Any]:
    """The ``fixtures`` stage: generate, then measure every file through the synthetic body
    model (generated under the data root if missing); a JSON-serialisable summary."""
    cfg = load_config()
    out_dir = fixtures_dir(Path(data_root)) / cfg["output"]["dataset"]
    t0 = time.perf_counter()
    clips = generate_fixtures(out_dir, cfg, small=small)
    t1 = time.perf_counter()
    models, _ = resolve_body_model_folder(None, Path(data_root))
    rows = []
    for c in clips:
        row = c.to_json()
        row["file"] = c.path.relative_to(out_dir).as_posix()
        row["stats"] = clip_stats(c.path, cfg, body_model_folder=models)
        rows.append(row)
    t2 = time.perf_counter()
    return {
        "stage": "fixtures",
        "dataset": cfg["output"]["dataset"],
        "out_dir": str(out_dir),
        "small": small,
        "config_hash": config_hash(cfg),
        "n_clips": len(rows),
        "body_models": str(models),
        "generate_s": round(t1 - t0, 3),
        "measure_s": round(t2 - t1, 3),
        "totals": _totals(rows),
        "clips": rows,
    }


def _totals(rows: list[dict]) -> dict[str, Any]:
    """Worst-case contact quality over all clips."""
    skate = [r["stats"]["stance_skate_cm_s"] for r in rows]
    skate = [s for s in skate if s is not None]
    return {
        "max_stance_skate_cm_s": max(skate) if skate else None,
        "max_penetration_mm": max((r["stats"]["max_penetration_mm"] for r in rows), default=None),
        "frames": sum(r["n_frames"] for r in rows),
    }
