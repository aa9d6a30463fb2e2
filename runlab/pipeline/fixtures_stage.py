"""The ``fixtures`` stage: AMASS-format locomotion clips plus the synthetic body models."""

from __future__ import annotations

from typing import Any

from rich.console import Group
from rich.table import Table

from runlab.stages import StageContext


def run(ctx: StageContext) -> dict[str, Any]:
    from runlab.pipeline.body_model import resolve_body_model_folder
    from runlab.pipeline.fixtures import run_fixtures_stage

    folder, _ = resolve_body_model_folder(None, ctx.data_root)
    summary = run_fixtures_stage(ctx.data_root, small=bool(ctx.options.get("small")))
    summary["body_models"] = str(folder)
    return summary


def _fmt(value: Any, spec: str = ".2f") -> str:
    if value is None:
        return "-"
    if isinstance(value, list | tuple):
        return "–".join(format(v, spec) for v in value)
    return format(value, spec)


def render(summary: dict[str, Any]):
    table = Table(
        title=f"fixtures: {len(summary.get('clips', []))} clips in {summary.get('out_dir')}"
    )
    for col in ("clip", "fps", "s", "speed m/s", "cadence spm", "duty", "skate cm/s", "pen. mm"):
        table.add_column(col)
    for clip in summary.get("clips", []):
        s = clip.get("stats", clip)
        table.add_row(
            str(clip.get("name", clip.get("path", ""))),
            _fmt(s.get("fps"), ".0f"),
            _fmt(s.get("duration_s"), ".1f"),
            _fmt(s.get("speed_range_m_s")),
            _fmt(s.get("cadence_spm"), ".0f"),
            _fmt(s.get("duty_factor")),
            _fmt(s.get("stance_skate_cm_s")),
            _fmt(s.get("max_penetration_mm"), ".1f"),
        )
    return Group(table, f"body models: {summary.get('body_models')}")
