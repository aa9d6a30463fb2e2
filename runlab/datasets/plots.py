"""Velocity histograms of a version as a PNG: vx, vy, ωz and speed, before and after filtering and
mirroring, on the store's fixed bins (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

from runlab.datasets.histograms import Histogram

LABELS = {"vx": "vx (m/s)", "vy": "vy (m/s)", "wz": "ωz (rad/s)", "speed": "speed (m/s)"}
STYLES = {
    "all": {"color": "0.55", "linestyle": "--"},
    "accepted": {"color": "tab:blue"},
    "accepted+mirrored": {"color": "tab:orange"},
}


def histogram_png(by_subset: dict[str, dict[str, Histogram]], path: str | Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    for ax, name in zip(axes.ravel(), LABELS, strict=True):
        notes = []
        for subset, hists in by_subset.items():
            h = hists[name]
            ax.stairs(
                h.counts,
                h.edges,
                label=f"{subset} (n={h.total})",
                linewidth=1.6,
                **STYLES.get(subset, {}),
            )
            if h.underflow or h.overflow:
                notes.append(f"{subset}: {h.underflow} below, {h.overflow} above range")
        ax.set_xlabel(LABELS[name])
        ax.set_ylabel("frames")
        if notes:
            ax.set_title("; ".join(notes), fontsize=7)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
