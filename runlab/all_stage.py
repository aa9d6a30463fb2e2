"""The ``all`` stage's one-screen summary: store version, headline metrics, where things are."""

from __future__ import annotations

from typing import Any

from rich.console import Group
from rich.table import Table
from rich.text import Text


def _get(d: dict | None, *keys: str, default: Any = None) -> Any:
    for key in keys:
        if not isinstance(d, dict) or key not in d:
            return default
        d = d[key]
    return d


def render(summary: dict[str, Any]) -> Group:
    """The table, then where the Rerun recordings are and how to open them (the last lines)."""
    return Group(_table(summary), *_where_to_look(summary))


def _where_to_look(summary: dict[str, Any]) -> list[Text]:
    rv = summary.get("stages", {}).get("review")
    recordings = [r["path"] for r in (_get(rv, "recordings", default=[]) or [])]
    if not recordings:
        return [Text("no Rerun recordings were made (see the review row)")]
    first = next((p for p in recordings if p.endswith("store.rrd")), recordings[0])
    return [
        Text(f"Rerun recordings ({len(recordings)}): {_get(rv, 'out')}"),
        Text(f"  open them in the native viewer:  rerun {_get(rv, 'out')}/*.rrd"),
        Text(f"  or one in a browser:             rerun --web-viewer {first}"),
    ]


def _table(summary: dict[str, Any]) -> Table:
    s = summary.get("stages", {})
    table = Table(title="runlab: the whole chain on the default data", show_header=True)
    table.add_column("stage")
    table.add_column("result", overflow="fold")
    table.add_column("where", overflow="fold")
    fx = s.get("fixtures")
    table.add_row(
        "fixtures", f"{len(_get(fx, 'clips', default=[]))} clips", str(_get(fx, "out_dir"))
    )
    rt = s.get("retarget")
    checks = _get(rt, "targets", default=[])
    ok = sum(c["ok"] for c in checks)
    table.add_row(
        "retarget",
        f"v{_get(rt, 'store_version')}: {_get(rt, 'counts', 'retargeted')} retargeted, "
        f"{_get(rt, 'counts', 'failed')} failed; {ok}/{len(checks)} quality targets met",
        str(_get(rt, "store")),
    )
    cu = s.get("curate")
    table.add_row(
        "curate",
        f"v{_get(cu, 'store_version')}: {_get(cu, 'counts', 'accepted')} accepted, "
        f"{_get(cu, 'counts', 'rejected')} rejected, {_get(cu, 'counts', 'mirrored')} mirrored",
        str(_get(cu, "histogram_png")),
    )
    tr = s.get("train-cmg")
    seconds = _get(tr, "seconds", default=0) or 0
    table.add_row("train-cmg", f"store v{_get(tr, 'store_version')}, {seconds:.0f} s",
                  str(_get(tr, "run_dir")))  # fmt: skip
    ev = s.get("eval-cmg")
    ev_checks = _get(ev, "checks", default=[])
    table.add_row(
        "eval-cmg",
        "; ".join(f"{c['name']}: {'ok' if c['ok'] else 'NOT MET'}" for c in ev_checks) or "-",
        str(_get(ev, "report")),
    )
    tp = s.get("train-policy")
    variants = _get(tp, "variants", default=[]) or []
    table.add_row(
        "train-policy",
        "; ".join(
            f"{v['variant']}: return {v['untrained']['mean_return']:.1f} → "
            f"{v['trained']['mean_return']:.1f}, time to fall "
            f"{v['untrained']['mean_length_s']:.1f} → {v['trained']['mean_length_s']:.1f} s"
            for v in variants
        )
        or "-",
        str(_get(tp, "run_dir")),
    )
    ep = s.get("eval-policy")
    rows = [r for r in (_get(ep, "table", default=[]) or []) if not r["randomization"]]
    table.add_row(
        "eval-policy",
        "; ".join(
            f"{r['variant']}: survival {r['survival']:.2f}, E_vel {r['E_vel']:.2f} m/s"
            for r in rows
        )
        or "-",
        str(_get(ep, "report")),
    )
    rv = s.get("review")
    table.add_row("review", f"{len(_get(rv, 'recordings', default=[]) or [])} recordings",
                  str(_get(rv, "out")))  # fmt: skip
    return table
