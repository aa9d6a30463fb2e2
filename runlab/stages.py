"""The pipeline stages as data: what each needs, reads, and runs.

``workflow.py`` turns these into doit tasks (file dependencies, targets, config-change detection),
so a stage whose inputs, configuration and code are unchanged is skipped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from runlab.config import config_hash, load_toml
from runlab.paths import REPO_ROOT

if TYPE_CHECKING:
    import argparse

    ActionClass = type[argparse.Action]  # outside Option, whose field ``type`` shadows the builtin


@dataclass
class StageContext:
    """What a stage run gets: the data root and its command-line options."""

    data_root: Path
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def summaries(self) -> Path:
        return self.data_root / "summaries"

    def summary_path(self, stage: str) -> Path:
        return self.summaries / f"{stage}.json"


@dataclass(frozen=True)
class Option:
    flag: str
    help: str
    type: Callable[[str], Any] | None = str
    default: Any = None
    action: str | ActionClass | None = None  # an argparse action, or its class


@dataclass(frozen=True)
class Stage:
    name: str
    help: str
    run: Callable[[StageContext], dict[str, Any]]
    requires: tuple[str, ...] = ()
    configs: tuple[str, ...] = ()  # files under assets/, compared by their parsed values
    # The option that names another configuration file the stage reads (``--config``), if any.
    config_option: str | None = None
    # What that file is (a key of ``runlab.config_canonical.TYPED_LOADERS``, e.g. ``cmg.toml``),
    # so it is hashed as its typed values with the defaults filled in.
    config_kind: str | None = None
    # Extra source files (relative to the repo) whose change reruns the stage, beyond the import
    # closure of its ``run`` and ``render`` modules, which always counts.
    code: tuple[str, ...] = ()
    options: tuple[Option, ...] = ()
    inputs: Callable[[StageContext], list[Path]] = lambda ctx: []
    render: Callable[[dict[str, Any]], Any] | None = None
    # Stages needed for this run; by default ``requires``. A stage given its own input can drop
    # the stage that would have made the default one.
    needs: Callable[[StageContext], tuple[str, ...]] | None = None
    # Files that may not exist yet when the tasks are planned (another stage of the same run makes
    # them): compared by content when the stage is checked, after its dependencies ran.
    optional_inputs: Callable[[StageContext], list[Path]] = lambda ctx: []

    # Builds the stage's configuration from its options and raises the ``ConfigError`` a bad one
    # would, before any stage of the call runs (so an upstream stage is not rebuilt first).
    preflight: Callable[[StageContext], Any] | None = None

    def required(self, ctx: StageContext) -> tuple[str, ...]:
        return self.needs(ctx) if self.needs else self.requires

    def code_files(self) -> list[Path]:
        """The stage's source files: every ``runlab`` module its entry points import, transitively,
        plus ``code``. Computed, so an edit anywhere on the stage's path reruns it."""
        from runlab.import_closure import import_closure

        entries = {f.__module__ for f in (self.run, self.render) if f is not None}
        entries = {m for m in entries if m.startswith("runlab.")}
        return sorted({*import_closure(*entries), *(REPO_ROOT / c for c in self.code)})

    def dependency_files(self, ctx: StageContext) -> list[str]:
        return sorted({str(p) for p in self.code_files()} | {str(p) for p in self.inputs(ctx)})

    def settings(self, ctx: StageContext) -> dict[str, str]:
        """A hash of each configuration file's values, part of its up-to-date signature.

        Compared as values, not as text, so a comment or the layout of a TOML file does not rerun
        a stage (a 78-minute training run, for train-cmg), while a changed value does; a file with
        a typed loader counts as its typed values with the defaults filled in, so writing a key
        down at its default value does not either. A file that is missing or invalid is recorded
        as such and the stage itself reports it when it runs.
        """
        names = list(self.configs)
        chosen = ctx.options.get(self.config_option) if self.config_option else None
        if chosen and str(chosen) not in names:
            names.append(str(chosen))
        values: dict[str, str] = {}
        for name in names:  # hashed: TOML dates and times are not JSON, which doit's check needs
            try:
                kind = self.config_kind if name == chosen else None
                values[name] = file_hash(name, kind)
            except Exception as exc:  # any fault in the file: the stage reports it when it runs
                values[name] = f"unreadable: {exc}"
        return values


def file_hash(name: str | Path, kind: str | None = None) -> str:
    """The hash of a configuration file's meaning: through its typed loader where it has one
    (``kind``, default the file's own name: ``cmg.toml``, ``policy.toml``), so the defaults are
    filled in; else its parsed values. Raises ``ConfigError`` for a bad file."""
    from runlab.config_canonical import canonical_hash

    kind = str(kind or name)
    if kind == "cmg.toml":
        from runlab.models.config import load_cmg_config

        return canonical_hash(load_cmg_config(str(name)))
    if kind == "policy.toml":
        from runlab.policy.config import load_policy_config

        return canonical_hash(load_policy_config(str(name)))
    return config_hash(load_toml(name))


class RunNotFound(FileNotFoundError):
    """An upstream run that is not there: a user's argument, reported without a traceback."""


class StageFailed(Exception):
    """A stage that could not make its output for a reason one line says (every clip it was
    given failed): reported without a traceback, and nothing is written."""


def find_stage_run(ctx: StageContext, stage: str, given: str | None) -> Path:
    """A run folder of ``stage``: ``given`` (a folder, or a run name under the stage's runs),
    else the ``run_dir`` of the stage's last summary; it must hold a ``run.json``."""
    from runlab.paths import runs_dir

    if given:
        path = Path(given) if Path(given).is_dir() else runs_dir(ctx.data_root, stage) / given
    else:
        summary = ctx.summary_path(stage)
        if not summary.is_file():
            raise RunNotFound(
                f"no {stage} summary at {summary}: run `python workflow.py {stage}` or pass --run"
            )
        path = Path(json.loads(summary.read_text())["run_dir"])
    if not (path / "run.json").is_file():
        raise RunNotFound(f"{path} is not a {stage} run (no run.json)")
    return path


def provenance() -> dict[str, Any]:
    """What a run was made with, stored in every run.json."""
    import platform

    import torch

    import runlab
    from runlab.datasets.store import git_commit

    return {
        "runlab_version": runlab.__version__,
        "git_commit": git_commit(),
        "torch": torch.__version__,
        "python": platform.python_version(),
    }


def write_summary(ctx: StageContext, stage: str, summary: dict[str, Any]) -> Path:
    """Write a stage summary atomically (a half-written summary must never look complete)."""
    path = ctx.summary_path(stage)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True, default=_json_default) + "\n")
    tmp.replace(path)
    return path


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")
