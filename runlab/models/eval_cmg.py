"""Evaluation of trained generators on the test split, per docs/metrics.md.

``evaluate_generator`` computes every generator metric for one checkpoint; ``evaluate_run`` does
it for every (kind, seed) of a ``train-cmg`` run, aggregates mean ± std over seeds and writes the
JSON, the Markdown table and the plots.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from runlab.joints import NUM_JOINTS
from runlab.models.checkpoint import Generator
from runlab.models.config import CMGConfig
from runlab.models.data import Split
from runlab.models.gait_metrics import (
    GaitStats,
    foot_track,
    gait_stats,
    source_duty,
    transition_speed,
)
from runlab.models.metrics import (
    FeatureScale,
    command_cell,
    fd_with_floor,
    l_rec,
    window_features,
)
from runlab.models.realism import clip_rollouts, command_matched_frames, fd_by_motion, frame_fd
from runlab.models.rollout import rollout
from runlab.models.selection import judge_from_standing, validation_commands
from runlab.models.stability import (
    BOUND_TOL,
    SpeedReference,
    divergence_causes,
    drift,
    frozen,
    grid,
    speed_reference,
)
from runlab.models.stance import StanceModel
from runlab.robot import G1

GAIT_START_S = 10.0


@dataclass(frozen=True)
class Reference:
    """What every generator is compared against; computed once per split."""

    split: Split
    scale: FeatureScale  # window-feature z-scoring (training split)
    speed: SpeedReference
    gait: dict[str, Any]
    stance: StanceModel | None  # None: no contact labels, the band rule is used


def _windows(cfg: CMGConfig) -> tuple[int, int]:
    return int(cfg.eval.window_s * cfg.fps), int(cfg.eval.window_stride_s * cfg.fps)


def build_reference(split: Split, cfg: CMGConfig, g1: G1) -> Reference:
    win, stride = _windows(cfg)
    feats = np.concatenate(
        [window_features(c.joint_pos, cfg.fps, win, stride) for c in split.train.clips]
    )
    scale = FeatureScale.fit(feats, NUM_JOINTS)
    speed = speed_reference(split.train, int(cfg.eval.freeze_window_s * cfg.fps))
    labelled = [(c.joint_pos, c.contact) for c in split.train.clips if c.contact is not None]
    stance = (
        StanceModel.fit(
            [foot_track(joint_pos, g1, cfg.fps) for joint_pos, _ in labelled],
            [contact for _, contact in labelled],
            cfg.fps,
        )
        if labelled
        else None
    )
    return Reference(split, scale, speed, reference_gait(split, cfg, g1, stance), stance)


def reference_gait(
    split: Split, cfg: CMGConfig, g1: G1, stance: StanceModel | None = None, span_s: float = 4.0
) -> dict[str, Any]:
    """Gait of the data in steady 4 s windows, binned to the vx grid; with world duty if known."""
    n, step = int(span_s * cfg.fps), int(span_s * cfg.fps / 2)
    rows: list[tuple[float, GaitStats, float | None]] = []
    errors: dict[str, list[float]] = {"train": [], "held_out": []}
    held_out = {c.clip_id for c in (*split.val.clips, *split.test.clips)}
    for clip in (*split.train.clips, *split.val.clips, *split.test.clips):
        for s in range(0, clip.frames - n + 1, step):
            c = clip.command[s : s + n]
            if c[:, 0].std() > 0.1 or np.abs(c[:, 1]).max() > 0.1 or np.abs(c[:, 2]).max() > 0.15:
                continue
            vx = float(c[:, 0].mean())
            st = gait_stats(
                clip.joint_pos[s : s + n], vx, g1, cfg.fps, cfg.eval.contact_band, stance
            )
            wd = source_duty(clip.contact[s : s + n]) if clip.contact is not None else None
            rows.append((vx, st, wd))
            if wd is not None and vx >= 0.3:
                errors["held_out" if clip.clip_id in held_out else "train"].append(st.duty - wd)
    grid_vx = np.asarray(cfg.eval.grid_vx)
    out: dict[str, Any] = {"vx": grid_vx.tolist(), "windows": len(rows)}
    for key in ("cadence", "duty", "anti_phase", "implied_speed", "source_duty"):
        vals = []
        for v in grid_vx:
            sel = [r for r in rows if abs(r[0] - v) <= 0.125]
            xs = [r[2] if key == "source_duty" else getattr(r[1], key) for r in sel]
            finite = [x for x in xs if x is not None and np.isfinite(x)]
            vals.append(float(np.mean(finite)) if finite else float("nan"))
        out[key] = vals
    out["stance_estimator"] = "logistic (fit on train contacts)" if stance else "band rule"
    out["duty_error"] = {
        k: {
            "bias": float(np.mean(v)) if v else float("nan"),
            "mae": float(np.mean(np.abs(v))) if v else float("nan"),
            "windows": len(v),
        }
        for k, v in errors.items()
    }
    out["transition_speed"] = transition_speed(grid_vx, np.asarray(out["duty"]))
    out["transition_speed_source"] = transition_speed(grid_vx, np.asarray(out["source_duty"]))
    return out


def fd_metrics(gen: Generator, ref: Reference, cfg: CMGConfig, seed: int) -> dict[str, Any]:
    test, drop = ref.split.test, round(cfg.eval.drop_s * cfg.fps)
    samples = cfg.eval.baseline_samples if gen.model.stochastic else 1
    trajs = clip_rollouts(gen, test, samples, seed)
    win, stride = _windows(cfg)
    frame = frame_fd(gen, test, trajs, cfg, seed)
    data = frame_fd(gen, test, command_matched_frames(ref.split.train, test, seed), cfg, seed)
    r_feats, r_whalf = [], []
    for clip in test.clips:
        f = window_features(clip.joint_pos[drop:], cfg.fps, win, stride)
        r_feats.append(f)
        r_whalf.append((np.arange(len(f)) // 2) % 2)
    g_feats = [window_features(t[drop:, :NUM_JOINTS], cfg.fps, win, stride) for t in trajs]
    rf, wh = ref.scale(np.concatenate(r_feats)), np.concatenate(r_whalf)
    gf = ref.scale(np.concatenate(g_feats))
    window = fd_with_floor(gf, rf[wh == 0], rf[wh == 1], cfg.eval.fd_n, seed)
    return {
        "fd_frame": {
            **frame.as_dict(),
            "generated_pool": sum(len(t) - drop for t in trajs),
            "reference_pool": sum(c.frames - drop for c in test.clips),
            "rollouts": len(trajs),
            "by_motion": fd_by_motion(gen, test, trajs, cfg, seed),
            "training_data": data.as_dict(),
        },
        "fd_win": {**window.as_dict(), "generated_pool": len(gf), "reference_pool": len(rf)},
    }


def lrec_metrics(gen: Generator, ref: Reference, cfg: CMGConfig, seed: int) -> dict[str, Any]:
    ec = cfg.eval
    h_max = max(ec.horizons)
    starts, cmds, truth, cells = [], [], [], []
    for clip in ref.split.test.clips:
        for s in range(0, clip.frames - h_max, ec.lrec_stride):
            starts.append(clip.motion[s])
            cmds.append(clip.command[s : s + h_max])
            truth.append(clip.joint_pos[s : s + h_max + 1])
            cells.append(
                command_cell(
                    clip.command[s : s + h_max].mean(0), ec.grid_vx, ec.grid_vy, ec.grid_wz
                )
            )
    if not starts:
        return {"segments": 0, **{f"h{h}": float("nan") for h in ec.horizons}}
    traj = rollout(gen, np.asarray(starts), np.asarray(cmds), seed=seed)
    truth_a = np.asarray(truth)
    errors = {h: ((traj[:, h, :NUM_JOINTS] - truth_a[:, h]) ** 2).mean(1) for h in ec.horizons}
    judged = {command_cell(c, ec.grid_vx, ec.grid_vy, ec.grid_wz) for c in grid(ec)}
    keep = [i for i, c in enumerate(cells) if c in judged]  # segments in the grid's cells
    errors = {h: e[keep] for h, e in errors.items()}
    cells = [cells[i] for i in keep]
    return {**l_rec(errors, cells, ec.lrec_min_segments, len(judged)), "unit": "rad^2"}


def stability_metrics(
    gen: Generator, ref: Reference, cfg: CMGConfig, g1: G1, seed: int
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    ec = cfg.eval
    commands = grid(cfg.eval)
    rng = np.random.default_rng(seed)
    test_frames = ref.split.test.motion()
    picks = rng.choice(len(test_frames), ec.stability_test_starts, replace=False)
    starts = [gen.standing.numpy().astype(np.float64)] + [test_frames[i] for i in picks]
    kinds = ["standing"] + ["test"] * len(picks)
    steps = int(ec.stability_s * cfg.fps)
    b_start = np.repeat(np.asarray(starts), len(commands), axis=0)
    b_cmd = np.tile(commands, (len(starts), 1))
    traj = rollout(gen, b_start, np.repeat(b_cmd[:, None, :], steps, axis=1), seed=seed)
    norm = gen.normalizer
    z = (traj - norm.mean.numpy()) / norm.std.numpy()
    causes = divergence_causes(traj, z, g1.lower, g1.upper, ec)
    del z
    div = causes["non_finite"] | causes["z_score"] | causes["joint_limit"]
    frz, judged = frozen(traj, b_cmd, ref.speed, cfg.fps, ec)
    start_kind = np.repeat(np.asarray(kinds), len(commands))
    q_test = test_frames[:, : len(g1.lower)]
    out: dict[str, Any] = {
        "rollouts": len(traj),
        "seconds": ec.stability_s,
        "commands": len(commands),
        "data_at_joint_bound": float(
            ((q_test <= g1.lower + BOUND_TOL) | (q_test >= g1.upper - BOUND_TOL)).any(1).mean()
        ),
    }
    for kind in ("standing", "test"):
        sel = start_kind == kind
        js = sel & judged
        out[kind] = {
            "rollouts": int(sel.sum()),
            "divergence_rate": float(div[sel].mean()),
            "freeze_rate": float(frz[js].mean()) if js.any() else float("nan"),
            "freeze_judged": int(js.sum()),
            "divergence_causes": {
                k: float(causes[k][sel].mean()) for k in ("non_finite", "z_score", "joint_limit")
            },
            "limit_breach_joints": {
                g1.joint_names[j]: int(n)
                for j, n in enumerate(causes["limit_joints"][sel].sum(0))
                if n
            },
            "at_joint_bound": float(causes["at_bound"][sel].mean()),
            "diverged_commands": b_cmd[sel & div].round(3).tolist(),
            "frozen_commands": b_cmd[js & frz].round(3).tolist(),
        }
    out["drift"] = drift(traj, ~div, ref.scale, cfg.fps, ec, ec.fd_n, seed)
    if ec.off_grid_commands > 0:
        out["off_grid"] = off_grid_stability(gen, ref, cfg, g1, seed)
    straight = np.flatnonzero((start_kind == "standing") & (b_cmd[:, 1] == 0) & (b_cmd[:, 2] == 0))
    return out, {
        "gait_traj": traj[straight],
        "gait_vx": b_cmd[straight, 0],
        "gait_ok": ~div[straight],
    }


def off_grid_stability(
    gen: Generator, ref: Reference, cfg: CMGConfig, g1: G1, seed: int
) -> dict[str, Any]:
    """60 s from standing under random commands from the command box, between and beside the
    grid's: a generator whose checkpoint was selected on the grid is checked on commands it was
    not selected on."""
    ec, box = cfg.eval, cfg.normalization
    low, high = np.asarray(box.command_box_min), np.asarray(box.command_box_max)
    commands = validation_commands(ec.off_grid_commands, low, high, ec.off_grid_seed)
    steps = int(ec.stability_s * cfg.fps)
    div, frz, judged = judge_from_standing(
        gen, commands, steps, ref.speed, g1.lower, g1.upper, cfg, seed
    )
    js = judged & ~div
    return {
        "rollouts": len(commands),
        "seed": ec.off_grid_seed,
        "divergence_rate": float(div.mean()),
        "freeze_rate": float(frz[js].mean()) if js.any() else float("nan"),
        "freeze_judged": int(js.sum()),
        "diverged_commands": commands[div].round(3).tolist(),
        "frozen_commands": commands[js & frz].round(3).tolist(),
    }


def gait_metrics(
    arrays: dict[str, np.ndarray], cfg: CMGConfig, g1: G1, stance: StanceModel | None = None
) -> dict[str, Any]:
    first = int(GAIT_START_S * cfg.fps)
    rows: dict[str, list[float]] = {
        k: [] for k in ("cadence", "duty", "anti_phase", "implied_speed", "step_length")
    }
    for traj, vx, ok in zip(arrays["gait_traj"], arrays["gait_vx"], arrays["gait_ok"], strict=True):
        st = (
            gait_stats(
                traj[first:, :NUM_JOINTS], float(vx), g1, cfg.fps, cfg.eval.contact_band, stance
            )
            if ok
            else None
        )
        for k in rows:
            rows[k].append(float(getattr(st, k)) if st is not None else float("nan"))
    vx = arrays["gait_vx"].astype(float)
    cad = np.asarray(rows["cadence"])
    moving = (vx >= 0.5) & np.isfinite(cad)
    slope = float(np.polyfit(vx[moving], cad[moving], 1)[0]) if moving.sum() >= 2 else float("nan")
    imp = np.asarray(rows["implied_speed"])
    err = np.abs(imp - vx)[vx >= 0.5]
    return {
        "vx": vx.tolist(),
        **rows,
        "cadence_slope_spm_per_m_s": slope,
        "transition_speed": transition_speed(vx, np.asarray(rows["duty"])),
        "implied_speed_mae": float(np.nanmean(err)) if np.isfinite(err).any() else float("nan"),
        "anti_phase_mean": float(np.nanmean(rows["anti_phase"]))
        if np.isfinite(rows["anti_phase"]).any()
        else float("nan"),
    }


def ramp(gen: Generator, cfg: CMGConfig, seed: int) -> dict[str, np.ndarray]:
    """A 0 → peak → 0 m/s triangle of ``ramp_s`` seconds from standing (the joint strip plot)."""
    n = int(cfg.eval.ramp_s * cfg.fps)
    vx = cfg.eval.ramp_peak * (1 - np.abs(np.linspace(-1, 1, n)))
    cmd = np.zeros((1, n, 3))
    cmd[0, :, 0] = vx
    traj = rollout(gen, gen.standing.numpy()[None].astype(np.float64), cmd, seed=seed)[0]
    return {"t": np.arange(n + 1) / cfg.fps, "vx": np.r_[vx, vx[-1]], "q": traj[:, :NUM_JOINTS]}


def evaluate_generator(
    gen: Generator, ref: Reference, cfg: CMGConfig, g1: G1, seed: int = 0
) -> tuple[dict[str, Any], dict[str, Any]]:
    """All metrics of one generator (JSON-able) and the arrays the plots need."""
    out = fd_metrics(gen, ref, cfg, seed)
    out["l_rec"] = lrec_metrics(gen, ref, cfg, seed)
    stab, arrays = stability_metrics(gen, ref, cfg, g1, seed)
    out["stability"] = stab
    out["gait"] = gait_metrics(arrays, cfg, g1, ref.stance)
    return out, {"ramp": ramp(gen, cfg, seed)}
