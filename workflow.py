"""runlab's pipeline: ``python workflow.py <stage> [options]``; no arguments lists the stages.

Built on doit: every stage declares its file dependencies, its targets and its configuration, and
an up-to-date stage is skipped. The stage functions themselves live in the ``runlab`` package.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from doit.cmd_base import ModuleTaskLoader
from doit.doit_cmd import DoitMain
from doit.exceptions import BaseFail, TaskFailed
from doit.reporter import ConsoleReporter
from doit.tools import config_changed

from runlab.cli_types import OneLineParser
from runlab.config import ConfigError
from runlab.console import output_console
from runlab.datasets.errors import StoreError
from runlab.paths import data_root
from runlab.stage_registry import STAGES, get_stage
from runlab.stages import Stage, StageContext, StageFailed, write_summary

console = output_console()


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="workflow.py", description=__doc__)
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
    stage: Stage,
    ctx: StageContext,
    ran: dict[str, bool],
    force: bool = False,
    rejected: set[str] | None = None,
) -> dict[str, Any]:
    # Options that do not change what a stage makes: where its summary goes, forcing a run, and
    # resuming (an exact resume ends where an uninterrupted run does).
    options = {k: v for k, v in ctx.options.items() if k not in ("json", "force", "resume")}

    def action() -> bool:
        ran[stage.name] = True
        try:
            summary = stage.run(ctx)
        # the call's fault (a setting, a missing run or store, a version it lacks), not a bug
        except (ConfigError, FileNotFoundError, StageFailed, StoreError) as exc:
            _reject(stage.name, exc)
            if rejected is not None:
                rejected.add(stage.name)
            return False
        summary.setdefault("stage", stage.name)
        summary["run_options"] = options  # what an upstream run of this stage repeats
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


def _reject(stage: str, exc: Exception) -> None:
    """Report a call the stage refused (a setting, a missing run or input): one line on stderr."""
    kind = "configuration error: " if isinstance(exc, ConfigError) else ""
    message = " ".join(str(exc).split())
    print(f"{stage}: {kind}{message}", file=sys.stderr)


class _Reporter(ConsoleReporter):
    """doit's console reporter with failures as one line on stderr.

    A stage that refused its call already said why (``_reject``), so doit's ``TaskFailed``
    report is dropped; a failure doit found itself (a dependency it cannot check, a stage that
    raised) is its message, with the traceback only for a stage that raised.
    """

    def add_failure(self, task: Any, fail: BaseFail) -> None:
        if isinstance(fail, TaskFailed) or not fail.report:
            return
        text = fail.get_msg().strip()
        sys.stderr.write(f"{task.name}: {text if fail.traceback else ' '.join(text.split())}\n")

    def complete_run(self) -> None:
        for message in self.runtime_errors:
            sys.stderr.write(" ".join(message.split()) + "\n")


def _saved_state(db: Path) -> dict[str, Any]:
    """doit's saved state (the json backend): task name -> what its last success recorded."""
    try:
        return json.loads(db.read_text()) if db.is_file() else {}
    except ValueError:
        return {}


def _keep_state(db: Path, before: dict[str, Any], rejected: set[str]) -> None:
    """Put back what ``before`` recorded for the stages that refused this call.

    doit forgets a failed task's last success, so a mistyped call (``--run nope``, a bad
    ``--set``) would make the next correct one redo hours of training. A refused call made
    nothing, so that success still holds. Written whole and then renamed: a half-written state
    would lose every stage's.
    """
    state = _saved_state(db)
    for name in rejected:
        if name in before:
            state[name] = before[name]
        else:
            state.pop(name, None)
    tmp = db.with_name(db.name + ".tmp")
    tmp.write_text(json.dumps(state))
    tmp.replace(db)


def _profile(ctx: StageContext) -> dict[str, dict[str, Any]]:
    """The other stages' options under ``--profile`` (the ``all`` stage), keyed by option dest."""
    from runlab.profiles import profile_options

    name = ctx.options.get("profile")
    if not name:
        return {}
    flags = {s.name: {o.flag.lstrip("-") for o in s.options} for s in STAGES}
    chosen = profile_options(name, flags)
    for stage, options in chosen.items():  # the sets checked now, before any stage runs
        set_option = next((o for o in get_stage(stage).options if o.flag == "--set"), None)
        check = getattr(set_option.action, "check", None) if set_option else None
        if check is not None and options.get("set"):
            check(list(options["set"]))
    return {
        stage: {k.replace("-", "_"): v for k, v in options.items()}
        for stage, options in chosen.items()
    }


def _last_options(ctx: StageContext, stage: Stage, known: set[str]) -> dict[str, Any]:
    """The options of ``stage``'s last successful run in this data root, from its summary.

    A stage run on its own brings its upstream stages up to date with these, not with their
    defaults: after ``retarget --source DIR``, ``curate`` checks retarget against DIR and never
    pulls the fixtures into the user's store. ``all`` runs the default chain and ignores them.
    """
    path = ctx.summary_path(stage.name)
    try:
        recorded = json.loads(path.read_text()).get("run_options") or {}
    except (OSError, ValueError):
        return {}
    return {k: v for k, v in recorded.items() if k in known}


def _run(stage: Stage, ctx: StageContext, force: bool) -> int:
    try:
        profile = _profile(ctx)
    except ConfigError as exc:
        print(f"{stage.name}: {exc}", file=sys.stderr)
        return 2
    if stage.name == "all":
        source = _last_options(ctx, get_stage("retarget"), {"source"}).get("source")
        if source:
            print(
                f"all: the store in {ctx.data_root} was made from {source}; `all` runs the "
                "embedded default chain and would add the fixtures to it: use another --data, "
                "or run the stages you want by name",
                file=sys.stderr,
            )
            return 2
    ran: dict[str, bool] = {}
    rejected: set[str] = set()
    tasks: dict[str, Any] = {"DOIT_CONFIG": {"reporter": _Reporter}}
    contexts: dict[str, StageContext] = {}
    for other in STAGES:
        defaults = {o.flag.lstrip("-").replace("-", "_"): o.default for o in other.options}
        if stage.name != "all":  # upstream of one stage: as its data was made (a user's source)
            defaults.update(_last_options(ctx, other, set(defaults)))
        defaults.update(profile.get(other.name, {}))
        other_ctx = ctx if other.name == stage.name else StageContext(ctx.data_root, defaults)
        contexts[other.name] = other_ctx
        forced = force and other.name == stage.name
        tasks[f"task_{other.name.replace('-', '_')}"] = lambda s=other, c=other_ctx, f=forced: (
            _task(s, c, ran, f, rejected)
        )
    try:  # every stage of the call that can be checked now: before any of them runs
        for other in STAGES:
            checked = stage.name == "all" or other.name == stage.name
            if checked and other.preflight is not None:
                other.preflight(contexts[other.name])
    except ConfigError as exc:
        print(f"{stage.name}: configuration error: {exc}", file=sys.stderr)
        return 2
    except StoreError as exc:  # a store that cannot be written: before any work
        print(f"{stage.name}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    ctx.data_root.mkdir(parents=True, exist_ok=True)
    db = ctx.data_root / ".doit.db"
    loader = ModuleTaskLoader(tasks)
    args = ["run", "--db-file", str(db), "--backend", "json"]
    if force and stage.name == "all":  # `all --force` reruns the chain; any other stage only itself
        args.append("--always-execute")
    before = _saved_state(db)
    rc = DoitMain(loader, config_filenames=()).run([*args, stage.name])
    if rejected:
        _keep_state(db, before, rejected)
    if rc != 0:  # the failing stage (or doit) said why on stderr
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
