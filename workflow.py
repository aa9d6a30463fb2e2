"""runlab's pipeline: ``python workflow.py <stage> [options]``; no arguments lists the stages.

Built on doit: every stage declares its file dependencies, its targets and its configuration, and
an up-to-date stage is skipped. The stage functions themselves live in the ``runlab`` package.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from doit.cmd_base import ModuleTaskLoader
from doit.doit_cmd import DoitMain
from doit.tools import config_changed
from rich.console import Console
from rich.markup import escape

from runlab.config import ConfigError
from runlab.paths import data_root
from runlab.stage_registry import STAGES, get_stage
from runlab.stages import RunNotFound, Stage, StageContext, write_summary

console = Console()

_SHARED_MENAGERIE = Path(__file__).resolve().parent.parent / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and _SHARED_MENAGERIE.is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_SHARED_MENAGERIE)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="workflow.py", description=__doc__)
    parser.add_argument("--data", help="data root (default: $RUNLAB_DATA or ./data)")
    sub = parser.add_subparsers(dest="stage")
    for stage in STAGES:
        p = sub.add_parser(stage.name, help=stage.help, description=stage.help)
        p.add_argument("--data", dest="stage_data", help="data root")
        p.add_argument("--force", action="store_true", help="run even if up to date")
        for opt in stage.options:
            kwargs: dict[str, Any] = {"help": opt.help, "default": opt.default}
            if opt.action:
                kwargs["action"] = opt.action
            if opt.action != "store_true":
                kwargs["type"] = opt.type
            p.add_argument(opt.flag, **kwargs)
    return parser


def _task(
    stage: Stage, ctx: StageContext, ran: dict[str, bool], force: bool = False
) -> dict[str, Any]:
    # Options that do not change what a stage makes: where its summary goes, forcing a run, and
    # resuming (an exact resume ends where an uninterrupted run does).
    options = {k: v for k, v in ctx.options.items() if k not in ("json", "force", "resume")}

    def action() -> bool:
        ran[stage.name] = True
        try:
            summary = stage.run(ctx)
        except ConfigError as exc:  # a setting, not a bug: the message, not a traceback
            console.print(f"[red]{stage.name}: configuration error: {escape(str(exc))}[/red]")
            return False
        except RunNotFound as exc:
            console.print(f"[red]{stage.name}: {escape(str(exc))}[/red]")
            return False
        summary.setdefault("stage", stage.name)
        write_summary(ctx, stage.name, summary)
        return True

    return {
        "basename": stage.name,
        "actions": [action],
        "file_dep": stage.dependency_files(ctx),
        "targets": [str(ctx.summary_path(stage.name))],
        "uptodate": [
            *([False] if force else []),
            config_changed(
                {"options": options, "data": str(ctx.data_root), "settings": stage.settings(ctx)}
            ),
            *(_file_unchanged(path) for path in stage.optional_inputs(ctx)),
        ],
        "task_dep": list(stage.required(ctx)),
        "verbosity": 2,
    }


def _digest(path: Path) -> str | None:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def _file_unchanged(path: Path):
    """doit up-to-date check of a file that may be missing, evaluated after the dependencies ran."""
    key = f"sha256:{path}"

    def check(task, values) -> bool:
        task.value_savers.append(lambda: {key: _digest(path)})
        return values.get(key) == _digest(path)

    return check


def _run(stage: Stage, ctx: StageContext, force: bool) -> int:
    ran: dict[str, bool] = {}
    tasks = {}
    for other in STAGES:
        defaults = {o.flag.lstrip("-").replace("-", "_"): o.default for o in other.options}
        other_ctx = ctx if other.name == stage.name else StageContext(ctx.data_root, defaults)
        forced = force and other.name == stage.name
        tasks[f"task_{other.name.replace('-', '_')}"] = lambda s=other, c=other_ctx, f=forced: (
            _task(s, c, ran, f)
        )
    ctx.data_root.mkdir(parents=True, exist_ok=True)
    db = ctx.data_root / ".doit.db"
    loader = ModuleTaskLoader(tasks)
    args = ["run", "--db-file", str(db), "--backend", "json"]
    if force and stage.name == "all":  # `all --force` reruns the chain; any other stage only itself
        args.append("--always-execute")
    rc = DoitMain(loader, config_filenames=()).run([*args, stage.name])
    if rc != 0:
        console.print(f"[red]stage {stage.name} failed[/red]")
        return rc
    summary_file = ctx.summary_path(stage.name)
    summary = json.loads(summary_file.read_text())
    if not ran.get(stage.name):
        console.print(f"[dim]{stage.name}: up to date (summary from {summary_file})[/dim]")
    if stage.render is not None:
        console.print(stage.render(summary))
    out = ctx.options.get("json")
    if out:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
        console.print(f"summary written to {out}")
    return 0


def _list_stages() -> None:
    print("runlab stages (python workflow.py <stage> --help for options)")
    width = max(len(s.name) for s in STAGES)
    for stage in STAGES:
        print(f"  {stage.name:<{width}}  {stage.help}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if not args.stage:
        _list_stages()
        return 0
    stage = get_stage(args.stage)
    options = {
        k: v for k, v in vars(args).items() if k not in ("stage", "data", "stage_data", "force")
    }
    root = data_root(args.stage_data or args.data).resolve()
    return _run(stage, StageContext(root, options), args.force)


if __name__ == "__main__":
    sys.exit(main())
