"""The pipeline stages as data: what each needs, reads, and runs.

``workflow.py`` turns these into doit tasks (file dependencies, targets, config-change detection),
so a stage whose inputs, configuration and code are unchanged is skipped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from runlab.config import ConfigError, config_hash, load_toml
from runlab.paths import REPO_ROOT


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
    action: str | None = None


@dataclass(frozen=True)
class Stage:
    name: str
    help: str
    run: Callable[[StageContext], dict[str, Any]]
    requires: tuple[str, ...] = ()
    configs: tuple[str, ...] = ()  # files under assets/, compared by their parsed values
    # The option that names another configuration file the stage reads (``--config``), if any.
    config_option: str | None = None
    code: tuple[str, ...] = ()  # source files (relative to the repo) whose change reruns the stage
    options: tuple[Option, ...] = ()
    inputs: Callable[[StageContext], list[Path]] = lambda ctx: []
    render: Callable[[dict[str, Any]], Any] | None = None
    # Stages needed for this run; by default ``requires``. A stage given its own input can drop
    # the stage that would have made the default one.
    needs: Callable[[StageContext], tuple[str, ...]] | None = None
    # Files that may not exist yet when the tasks are planned (another stage of the same run makes
    # them): compared by content when the stage is checked, after its dependencies ran.
    optional_inputs: Callable[[StageContext], list[Path]] = lambda ctx: []

    def required(self, ctx: StageContext) -> tuple[str, ...]:
        return self.needs(ctx) if self.needs else self.requires

    def dependency_files(self, ctx: StageContext) -> list[str]:
        files = [REPO_ROOT / c for c in self.code]
        return sorted({str(p) for p in files} | {str(p) for p in self.inputs(ctx)})

    def settings(self, ctx: StageContext) -> dict[str, str]:
        """A hash of each configuration file's parsed values, part of its up-to-date signature.

        Compared as values, not as text, so a comment or the layout of a TOML file does not rerun
        a stage (a 78-minute training run, for train-cmg), while a changed value does. A file that
        is missing or invalid is recorded as such and the stage itself reports it when it runs.
        """
        names = list(self.configs)
        chosen = ctx.options.get(self.config_option) if self.config_option else None
        if chosen and str(chosen) not in names:
            names.append(str(chosen))
        values: dict[str, str] = {}
        for name in names:  # hashed: TOML dates and times are not JSON, which doit's check needs
            try:
                values[name] = config_hash(load_toml(name))
            except ConfigError as exc:
                values[name] = f"unreadable: {exc}"
        return values


class RunNotFound(FileNotFoundError):
    """An upstream run that is not there: a user's argument, reported without a traceback."""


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
