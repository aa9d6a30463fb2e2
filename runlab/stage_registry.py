"""Every stage runlab has, in pipeline order. Imports are lazy so listing stages is instant."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from runlab.cli_types import OneOf, int_list, positive_int, set_action
from runlab.stages import Option, Stage, StageContext


def _lazy(target: str) -> Callable[..., Any]:
    module, _, name = target.partition(":")

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = name
    call.__module__ = module  # the stage's entry module: its import closure is the stage's code
    return call


def _source_files(ctx: StageContext) -> list[Path]:
    """The user's source files, or the fixtures stage's summary (a target doit knows about)."""
    source = ctx.options.get("source")
    if not source:
        return [ctx.summary_path("fixtures")]
    root = Path(source)
    extra = [Path(ctx.options["bvh_map"])] if ctx.options.get("bvh_map") else []
    if root.is_file():
        return [root, *extra]
    return sorted(p for p in root.rglob("*") if p.is_file()) + extra


def _run_inputs(stage: str, option: str) -> Callable[[StageContext], list[Path]]:
    """A stage reading a run of ``stage``: the given run's ``run.json`` (``--<option>``), else
    the upstream stage's summary."""

    def inputs(ctx: StageContext) -> list[Path]:
        from runlab.stages import RunNotFound, find_stage_run

        given = ctx.options.get(option)
        if not given:
            return [ctx.summary_path(stage)]
        try:
            return [find_stage_run(ctx, stage, given) / "run.json"]
        except RunNotFound:  # the stage itself reports it, naming what it looked for
            return []

    return inputs


def _store_or_summary(stage: str) -> Callable[[StageContext], list[Path]]:
    """A given ``--store``: its version logs (a new version reruns the stage); else the summary
    of ``stage``, which changes whenever that stage changed the default store."""

    def inputs(ctx: StageContext) -> list[Path]:
        given = ctx.options.get("store")
        if not given:
            return [ctx.summary_path(stage)]
        return sorted(p for p in Path(given).glob("*/_delta_log/*.json") if p.is_file())

    return inputs


def _unless_given(stage: str, option: str) -> Callable[[StageContext], tuple[str, ...]]:
    """A given run is read as it is; only the default one needs ``stage`` to be up to date."""
    return lambda ctx: () if ctx.options.get(option) else (stage,)


BACKENDS = OneOf("local", "process", "ray")


def _retarget_config(ctx: StageContext) -> Any:
    """The config with its overrides, and a store a commit can be written to: both before any
    stage of the call runs."""
    from runlab.datasets.store_config import load_store_config
    from runlab.datasets.writable import check_store_writable
    from runlab.paths import store_dir
    from runlab.pipeline.retarget.config import load_retarget_config

    config = load_retarget_config(overrides=ctx.options.get("set"))
    if ctx.options.get("bvh_map"):
        from runlab.pipeline.sources.formats.bvh_rig import load_mapping

        load_mapping(ctx.options["bvh_map"])  # a bad mapping file: one line, before any work
    store = Path(ctx.options.get("store") or store_dir(ctx.data_root))
    check_store_writable(store, load_store_config().batches.min_free_mb)
    return config


def _curate_config(ctx: StageContext) -> Any:
    from runlab.pipeline.curate.config import load_curate_config

    return load_curate_config(ctx.options.get("set"))


def _review_config(ctx: StageContext) -> Any:
    from runlab.review.config import load_review_config

    return load_review_config(ctx.options.get("set"))


def _cmg_config(ctx: StageContext) -> Any:
    from runlab.models.config import load_cmg_config

    return load_cmg_config(ctx.options.get("config") or "cmg.toml", ctx.options.get("set") or [])


def _unless_run_given(check: Callable[[StageContext], Any]) -> Callable[[StageContext], Any]:
    """A stage evaluating a given run uses that run's config: only the default one is known now."""
    return lambda ctx: None if ctx.options.get("run") else check(ctx)


JSON = Option("--json", "write the stage summary (counts, metrics, output locations) to this file")

STAGES: tuple[Stage, ...] = (
    Stage(
        name="fixtures",
        help="generate the AMASS-format locomotion fixtures and the synthetic body models",
        run=_lazy("runlab.pipeline.fixtures.stage:run"),
        configs=("fixtures.toml", "body/synthetic_skeleton.toml"),
        options=(
            JSON,
            Option(
                "--small",
                "the small test set instead of the default set",
                None,
                False,
                "store_true",
            ),
        ),
        render=_lazy("runlab.pipeline.fixtures.stage:render"),
    ),
    Stage(
        name="retarget",
        preflight=_retarget_config,
        help="retarget human clips (default: the fixtures) to the G1 into the clip store",
        run=_lazy("runlab.pipeline.retarget.stage:run"),
        requires=("fixtures",),
        configs=("retarget/g1.toml", "retarget/targets.toml", "robot/g1.toml"),
        options=(
            JSON,
            Option("--source", "folder (or file) of clips in any supported format"),
            Option("--body-models", "folder with SMPL-H / SMPL-X model files (default: synthetic)"),
            Option(
                "--bvh-map",
                "TOML naming the body joints of a BVH rig runlab does not recognise (README)",
            ),
            Option("--workers", "parallel worker processes (at least 1)", positive_int, 1),
            Option("--backend", "local, process or ray", BACKENDS, "process"),
            Option("--ray-address", "Ray cluster address (default: start a local instance)"),
            Option("--store", "clip store folder (default: <data>/store)"),
            Option(
                "--retry-failed",
                "retarget clips the store holds as failed",
                None,
                False,
                "store_true",
            ),
            Option(
                "--commit-every",
                "commit every N clips (default: [batches] clips of assets/store.toml)",
                positive_int,
            ),
            Option(
                "--set",
                "override a retarget config value, e.g. --set ik.max_iterations=4",
                str,
                None,
                set_action("runlab.pipeline.retarget.config:retarget_schema"),
            ),
        ),
        inputs=_source_files,
        needs=lambda ctx: () if ctx.options.get("source") else ("fixtures",),
        render=_lazy("runlab.pipeline.retarget.stage:render"),
    ),
    Stage(
        name="curate",
        preflight=_curate_config,
        help="classify, filter and mirror the retargeted clips; smooth command labels; histograms",
        run=_lazy("runlab.pipeline.curate.stage:run"),
        requires=("retarget",),
        needs=_unless_given("retarget", "store"),  # a given store is read as it is
        configs=(
            "curate.toml",
            "store.toml",
            "robot/g1.toml",
            "sim/g1.toml",  # the feasibility check runs the policy simulator
            "sim/randomization.toml",
        ),
        options=(
            JSON,
            Option("--store", "clip store folder (default: <data>/store)"),
            Option(
                "--set",
                "override a curate config value, e.g. --set reject.max_speed_m_s=3.5",
                str,
                None,
                set_action("runlab.pipeline.curate.config:curate_schema"),
            ),
        ),
        # The retarget summary changes whenever retargeting changed the store.
        inputs=_store_or_summary("retarget"),
        render=_lazy("runlab.pipeline.curate.stage:render"),
    ),
    Stage(
        name="train-cmg",
        preflight=_cmg_config,
        help="train the conditional motion generator and its CVAE baseline (all seeds)",
        run=_lazy("runlab.models.train_cmg_stage:run"),
        requires=("curate",),
        needs=_unless_given("curate", "store"),  # a given store is read as it is
        configs=("cmg.toml", "store.toml"),
        config_option="config",
        config_kind="cmg.toml",
        options=(
            JSON,
            Option("--store", "clip store folder (default: <data>/store)"),
            Option("--store-version", "store version (number, negative from latest, or tag)"),
            Option("--config", "CMG config under assets/ or a path", str, "cmg.toml"),
            Option(
                "--set",
                "override a CMG config value, e.g. --set train.epochs=4",
                str,
                None,
                set_action("runlab.models.config:cmg_schema"),
            ),
            Option("--seeds", "comma-separated seeds (default: the config's)", int_list),
            Option("--run-name", "run folder name (default: v<store version>-<config hash>)"),
            Option(
                "--resume",
                "continue each generator from its last checkpoint",
                None,
                False,
                "store_true",
            ),
        ),
        # Trains on the curated version (accepted clips and their mirrors).
        inputs=_store_or_summary("curate"),
        render=_lazy("runlab.models.train_cmg_stage:render"),
    ),
    Stage(
        name="eval-cmg",
        preflight=_unless_run_given(_cmg_config),
        help="evaluate the trained generators (FD, L_rec, stability, gait) with plots and tables",
        run=_lazy("runlab.models.eval_cmg_stage:run"),
        requires=("train-cmg",),
        # No CMG config of its own: the run's run.json (an input) holds the config it trained
        # with, so editing cmg.toml reruns train-cmg, not the evaluation of a given run. The
        # simulator's gains and randomisation count: the feasibility section runs them.
        config_option="config",
        config_kind="cmg.toml",
        configs=("sim/g1.toml", "sim/randomization.toml"),
        options=(
            JSON,
            Option("--run", "train-cmg run folder or name (default: the last train-cmg run)"),
            Option("--store-version", "store version (default: the one the run trained on)"),
            Option(
                "--config",
                "take the [eval] section from this config (default: the run's own)",
                str,
                None,
            ),
            Option(
                "--set",
                "override an eval value, e.g. --set eval.stability_s=30",
                str,
                None,
                set_action("runlab.models.config:cmg_schema"),
            ),
            Option("--seeds", "comma-separated seeds to evaluate (default: all trained)", int_list),
        ),
        inputs=_run_inputs("train-cmg", "run"),
        needs=_unless_given("train-cmg", "run"),
        render=_lazy("runlab.models.eval_cmg_stage:render"),
    ),
    Stage(
        name="train-policy",
        preflight=_lazy("runlab.policy.train_stage:resolve"),
        help="train the residual policy variants (rsl_rl PPO, LSTM, MuJoCo) on the frozen CMG",
        run=_lazy("runlab.policy.train_stage:run"),
        requires=("train-cmg",),
        configs=("policy.toml", "sim/g1.toml", "sim/rewards.toml", "sim/randomization.toml"),
        config_option="config",
        config_kind="policy.toml",
        options=(
            JSON,
            Option("--cmg-run", "train-cmg run folder or name (default: the last train-cmg run)"),
            Option("--config", "policy config under assets/ (default: policy.toml)"),
            Option("--variants", "comma-separated variants (default: the config's run_variants)"),
            Option(
                "--set",
                "override a value, e.g. --set train.iterations=20 or --set sim.episode.length_s=10",
                str,
                None,
                set_action("runlab.policy.train_stage:train_policy_schema"),
            ),
            Option("--run-name", "run folder name (default: <cmg run>-<config hashes>)"),
            Option(
                "--resume",
                "continue each variant from its last checkpoint (exact resume)",
                None,
                False,
                "store_true",
            ),
        ),
        inputs=_run_inputs("train-cmg", "cmg_run"),
        needs=_unless_given("train-cmg", "cmg_run"),
        render=_lazy("runlab.policy.train_stage:render"),
    ),
    Stage(
        name="eval-policy",
        help="evaluate the policy variants (E_qpos, E_qvel, E_vel, FD, survival) with MCAP logs",
        run=_lazy("runlab.policy.eval_stage:run"),
        requires=("train-policy",),  # its config is the run's, read from run.json
        options=(
            JSON,
            Option("--run", "train-policy run folder or name (default: the last one)"),
            Option("--variants", "comma-separated variants to evaluate (default: all trained)"),
            Option("--store", "clip store folder (default: <data>/store)"),
            Option(
                "--set",
                "override an eval value, e.g. --set eval.episodes_per_schedule=8",
                str,
                None,
                set_action("runlab.policy.config:policy_schema"),
            ),
        ),
        inputs=_run_inputs("train-policy", "run"),
        needs=_unless_given("train-policy", "run"),
        render=_lazy("runlab.policy.eval_stage:render"),
    ),
    Stage(
        name="review",
        preflight=_review_config,
        help="Rerun recordings (.rrd, headless) of the store version, its clips and CMG sweeps",
        run=_lazy("runlab.review.review_stage:run"),
        requires=("curate",),
        needs=_unless_given("curate", "store"),  # a given store is read as it is
        configs=("review.toml", "robot/g1.toml", "retarget/g1.toml"),
        options=(
            JSON,
            Option("--store", "clip store folder (default: <data>/store)"),
            Option("--store-version", "store version (number, negative from latest, or tag)"),
            Option(
                "--clip",
                "clip id to record (repeatable; 'all' for every clip; default: the first N)",
                str,
                None,
                "append",
            ),
            Option("--cmg-run", "train-cmg run folder or name (default: the newest run)"),
            Option(
                "--policy-eval",
                "eval-policy run folder whose MCAP episodes to record (default: the last one)",
            ),
            Option(
                "--set",
                "override a review config value, e.g. --set clips.count=10",
                str,
                None,
                set_action("runlab.review.config:review_schema"),
            ),
            Option("--out", "output folder (default: <data>/runs/review/v<store version>)"),
            Option(
                "--spawn", "open the recordings in the native viewer", None, False, "store_true"
            ),
            Option("--serve", "serve the web viewer on the recordings", None, False, "store_true"),
        ),
        # The curate summary changes whenever the store does; a new CMG run changes its own.
        inputs=_store_or_summary("curate"),
        optional_inputs=lambda ctx: [
            ctx.summary_path("train-cmg"),
            ctx.summary_path("eval-policy"),
        ],
        render=_lazy("runlab.review.review_stage:render"),
    ),
)


def _run_all(ctx: StageContext) -> dict:
    """Collect what every stage made (they ran first, as this stage's dependencies)."""
    import json

    stages = {}
    for stage in STAGES:
        if stage.name == "all":
            continue
        path = ctx.summary_path(stage.name)
        stages[stage.name] = json.loads(path.read_text()) if path.is_file() else None
    return {"stage": "all", "stages": stages}


STAGES = (
    *STAGES,
    Stage(
        name="all",
        help="every stage above on the embedded default data, then one summary",
        run=_run_all,
        requires=tuple(s.name for s in STAGES),
        options=(
            JSON,
            Option(
                "--profile",
                "option set of every stage from assets/profiles.toml: small (minutes) or full",
                str,
                "full",
            ),
        ),
        inputs=lambda ctx: [ctx.summary_path(s.name) for s in STAGES if s.name != "all"],
        render=_lazy("runlab.all_stage:render"),
    ),
)


def get_stage(name: str) -> Stage:
    for stage in STAGES:
        if stage.name == name:
            return stage
    raise KeyError(name)
