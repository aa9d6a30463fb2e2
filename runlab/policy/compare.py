"""Learning curves of policy variants across seeds, at equal environment steps: one table, one plot.

``python -m runlab.policy.compare RUN_DIR [RUN_DIR ...] --out DIR`` reads each train-policy run
(one per seed: ``<run>/<variant>/history.json`` and ``result.json``) and writes ``curves.md``
and ``curves.png``: training episode length and return of the finished episodes and falls per
100 s of simulated time, per variant, mean ± std over seeds at the same iteration, plus the
end-of-training check's survival per command band. ``LABEL=RUN_DIR`` groups runs by label, so
two settings of one variant (exploration, network, ...) compare side by side.
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

BANDS = ((0.0, 0.5), (0.5, 1.25), (1.25, 2.5))  # m/s, the check's commanded vx (closed above)
METRICS = (
    ("mean_episode_length_s", "episode length s (finished episodes)"),
    ("mean_episode_return", "episode return (finished episodes)"),
    ("falls_per_100s", "falls per 100 env-seconds"),
)
ASSIST = ("assist_scale", "training assist scale (sim.assist)")


def metrics(runs: dict[str, list[dict[str, Any]]]) -> tuple[tuple[str, str], ...]:
    """The curves to show: the training assist's scale too when any run used it."""
    assisted = any(
        (r.get("assist_scale") or 0.0) > 0.0
        for entries in runs.values()
        for e in entries
        for r in e["history"]
    )
    return (*METRICS, ASSIST) if assisted else METRICS


def _history(path: Path, control_dt: float) -> list[dict[str, Any]]:
    """A run's history with falls per 100 s of simulated time: finished episodes are mostly
    falls (a 20 s time-out rarely ends inside one iteration), so their share says little."""
    rows = json.loads(path.read_text())["history"]
    previous = 0
    for r in rows:
        seconds = (r["env_steps"] - previous) * control_dt
        previous = r["env_steps"]
        falls = r["episodes_finished"] * (r.get("fall_fraction") or 0.0)
        r["falls_per_100s"] = 100.0 * falls / seconds if seconds > 0 else None
    return rows


def load_runs(
    run_dirs: list[Path], control_dt: float = 0.02, labels: list[str | None] | None = None
) -> dict[str, list[dict[str, Any]]]:
    """variant -> one entry per seed run: its history and end-of-training result. A run with a
    label is grouped as ``variant (label)``: two settings of one variant side by side."""
    out: dict[str, list[dict[str, Any]]] = {}
    for run, label in zip(run_dirs, labels or [None] * len(run_dirs), strict=True):
        for hist in sorted(run.glob("*/history.json")):
            variant = hist.parent.name if label is None else f"{hist.parent.name} ({label})"
            result = hist.parent / "result.json"
            out.setdefault(variant, []).append(
                {
                    "run": str(run),
                    "history": _history(hist, control_dt),
                    "result": json.loads(result.read_text()) if result.is_file() else None,
                }
            )
    if not out:
        raise FileNotFoundError(f"no <variant>/history.json under {[str(r) for r in run_dirs]}")
    return out


def curve(entries: list[dict[str, Any]], key: str, window: int = 20) -> dict[str, np.ndarray]:
    """Per iteration: env steps, and the mean and std over seeds of ``key`` smoothed over
    ``window`` iterations (missing values, iterations with no finished episode, are skipped)."""
    n = min(len(e["history"]) for e in entries)
    values = np.full((len(entries), n), np.nan)
    for i, e in enumerate(entries):
        raw = np.array([np.nan if r.get(key) is None else r[key] for r in e["history"][:n]])
        for t in range(n):
            seg = raw[max(0, t - window + 1) : t + 1]
            values[i, t] = np.nanmean(seg) if np.isfinite(seg).any() else np.nan
    steps = np.array([r["env_steps"] for r in entries[0]["history"][:n]])
    with warnings.catch_warnings():  # iterations where no seed finished an episode stay NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return {
            "env_steps": steps,
            "mean": np.nanmean(values, 0),
            "std": np.nanstd(values, 0),
            "seeds": np.full(n, len(entries)),
        }


def band_survival(result: dict[str, Any] | None) -> list[float | None]:
    """End-of-training check survival per commanded-speed band."""
    if result is None:
        return [None] * len(BANDS)
    eps = result["trained"]["episodes_by_command"]
    out: list[float | None] = []
    for i, (lo, hi) in enumerate(BANDS):
        last = i == len(BANDS) - 1
        sel = [e for e in eps if lo <= e["vx"] < hi or (last and e["vx"] == hi)]
        out.append(None if not sel else float(np.mean([not e["fell"] for e in sel])))
    return out


def _pm(values: list[float | None], fmt: str = ".2f") -> str:
    v = np.array([np.nan if x is None else x for x in values], float)
    if not np.isfinite(v).any():
        return "n/a"
    return f"{np.nanmean(v):{fmt}} ± {np.nanstd(v):{fmt}}"


def markdown(runs: dict[str, list[dict[str, Any]]], points: int = 5) -> str:
    lines = ["# Learning curves at equal environment steps", ""]
    for key, label in metrics(runs):
        curves = {v: curve(e, key) for v, e in runs.items()}
        n = min(len(c["env_steps"]) for c in curves.values())
        idx = np.unique(np.linspace(n // points, n - 1, points).round().astype(int))
        steps = curves[next(iter(curves))]["env_steps"]
        lines += [
            f"## {label} (training, mean ± std over seeds, 20-iteration moving mean)",
            "",
            "| variant | seeds | " + " | ".join(f"{steps[i]:,}" for i in idx) + " |",
            "|---|---|" + "---|" * len(idx),
        ]
        for v, c in curves.items():
            cells = [f"{c['mean'][i]:.2f} ± {c['std'][i]:.2f}" for i in idx]
            lines.append(f"| {v} | {int(c['seeds'][0])} | " + " | ".join(cells) + " |")
        lines.append("")
    head = " | ".join(  # half-open bands, the last one closed
        f"vx [{lo:g}, {hi:g}{']' if i == len(BANDS) - 1 else ')'}"
        for i, (lo, hi) in enumerate(BANDS)
    )
    lines += [
        "## End-of-training check (randomisation off, fixed commands): survival",
        "",
        f"| variant | seeds | all | {head} | return |",
        "|---|---|---|" + "---|" * len(BANDS) + "---|",
    ]
    for v, entries in runs.items():
        res = [e["result"] for e in entries]
        bands = [band_survival(r) for r in res]
        done = [r for r in res if r]
        lines.append(
            f"| {v} | {len(done)} | {_pm([r['trained']['survival'] for r in done])} | "
            + " | ".join(_pm([b[i] for b in bands]) for i in range(len(BANDS)))
            + f" | {_pm([r['trained']['mean_return'] for r in done], '.1f')} |"
        )
    return "\n".join(lines) + "\n"


def plot(runs: dict[str, list[dict[str, Any]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = metrics(runs)
    fig, axes = plt.subplots(1, len(shown), figsize=(5 * len(shown), 3.6))
    for ax, (key, label) in zip(axes, shown, strict=True):
        for v, entries in runs.items():
            c = curve(entries, key)
            ax.plot(c["env_steps"], c["mean"], label=f"{v} (N = {len(entries)})")
            ax.fill_between(c["env_steps"], c["mean"] - c["std"], c["mean"] + c["std"], alpha=0.2)
        ax.set_xlabel("environment steps")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        ax.set_title(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m runlab.policy.compare", description=__doc__)
    p.add_argument(
        "runs",
        nargs="+",
        help="train-policy run folders (one per seed); LABEL=DIR groups a run under its label",
    )
    p.add_argument("--out", required=True, help="folder for curves.md and curves.png")
    args = p.parse_args(argv)
    parts = [r.split("=", 1) if "=" in r else [None, r] for r in args.runs]
    runs = load_runs([Path(d) for _, d in parts], labels=[lab for lab, _ in parts])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "curves.md").write_text(markdown(runs))
    plot(runs, out / "curves.png")
    print((out / "curves.md").read_text())
    print(f"plot: {out / 'curves.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
