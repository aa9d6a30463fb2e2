"""Search the balance feedback's gains on a prior: the cross-entropy method over zero-residual
rollouts.

A candidate is a gain vector over the free parameters of ``[search]`` in
``assets/sim/balance.toml``; its score is the mean time to fall of the G1 tracking the CMG from
standing under each search command with that feedback added (``track_references``, the policy's
own physics, randomisation off). Each generation draws a population around the current mean,
keeps the best ``elite`` and refits mean and spread to them; the best candidate seen is kept.

``python -m runlab.sim.balance_search --cmg-run NAME --out gains.toml`` writes the gains in the
layout of ``assets/sim/balance.toml`` and prints the zero-feedback, start and found fall times.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from runlab.cli_types import OneLineParser, positive_int, set_action
from runlab.config import ConfigError
from runlab.models.checkpoint import CheckpointError, Generator
from runlab.sim.balance import (
    FEATURES,
    BalanceGains,
    feedback_residual,
    load_gains,
    parameters,
)
from runlab.sim.config import SimConfig, load_sim_config
from runlab.sim.feasibility import cmg_references, commanded_displacement, track_references


@dataclass(frozen=True)
class SearchConfig:
    free: tuple[str, ...]  # "table.role.feature" names
    initial_std: dict[str, float]  # per feature
    commands: np.ndarray  # (C, 3)
    seconds: float
    draws: int = 4  # randomised robots per candidate and command (0: one nominal robot)
    speed_sigma: float = 0.0  # m/s; > 0 weights each time by how well the speed matched

    @staticmethod
    def from_dict(cfg: dict[str, Any] | None) -> SearchConfig:
        cfg = dict(cfg or {})
        known = {f"{t}.{r}.{f}" for t, r, f in parameters()}
        free = tuple(cfg.get("free", ()))
        bad = [name for name in free if name not in known]
        if bad:
            raise ConfigError(
                f"balance.search.free: unknown gains {bad}; a gain is table.role.feature, "
                f"e.g. stance.ankle_pitch.pitch"
            )
        if not free:
            raise ConfigError("balance.search.free names no gain to search")
        std = {k: float(v) for k, v in dict(cfg.get("initial_std", {})).items()}
        if set(std) - set(FEATURES) or any(v <= 0 for v in std.values()):
            raise ConfigError(
                f"balance.search.initial_std needs positive values per feature, not {std}"
            )
        commands = np.asarray(cfg.get("commands", [[0.5, 0.0, 0.0]]), dtype=np.float64)
        if commands.ndim != 2 or commands.shape[1] != 3 or len(commands) == 0:
            raise ConfigError(
                f"balance.search.commands must be a list of [vx, vy, wz], not {commands}"
            )
        seconds = float(cfg.get("seconds", 10.0))
        if seconds <= 0:
            raise ConfigError(f"balance.search.seconds must be positive, not {seconds}")
        draws = cfg.get("draws", 4)
        if type(draws) is not int or draws < 0:
            raise ConfigError(f"balance.search.draws must be a whole number >= 0, not {draws!r}")
        sigma = cfg.get("speed_sigma", 0.0)
        if type(sigma) not in (int, float) or sigma < 0:
            raise ConfigError(f"balance.search.speed_sigma must be a number >= 0, not {sigma!r}")
        return SearchConfig(free, std, commands, seconds, draws, float(sigma))

    def indices(self) -> np.ndarray:
        names = [f"{t}.{r}.{f}" for t, r, f in parameters()]
        return np.array([names.index(n) for n in self.free])

    def std(self) -> np.ndarray:
        return np.array([self.initial_std.get(n.rsplit(".", 1)[1], 1.0) for n in self.free])


@dataclass
class SearchResult:
    gains: BalanceGains  # the best candidate (one set)
    score: float  # its mean time to fall, s
    start_score: float
    zero_score: float
    per_command: dict[str, list[float]]  # zero / start / found: time to fall per command
    history: list[dict[str, float]] = field(default_factory=list)


def fall_times(
    generator: Generator,
    cfg: SimConfig,
    gains: BalanceGains,
    commands: np.ndarray,
    seconds: float,
    draws: int = 0,
    seed: int = 0,
    speed_sigma: float = 0.0,
) -> np.ndarray:
    """(B, C): mean time to fall of each gain set at each command, from standing (``seconds``
    when it never fell), over ``draws`` randomised robots (the same draws for every set), or one
    nominal robot when ``draws`` is 0.

    With ``speed_sigma`` > 0 each robot's time is weighted by exp(−(e/σ)²), e the distance
    between its mean planar velocity until the fall and the command's (from where the base went
    and where the command would have taken it): a law that stays up by walking backwards scores
    little.

    Nominal rollouts are chaotic: a 1 % change of a gain can turn 20 s into 5 s, so a search on
    them finds lucky trajectories; randomised draws score what holds."""
    b, k = gains.batch, max(1, draws)
    steps = round(seconds / cfg.control_dt) + 1
    sets = BalanceGains(gains.matrix.repeat_interleave(k, dim=0), gains.max_offset_rad)
    out = np.empty((b, len(commands)))
    for c, command in enumerate(np.asarray(commands, dtype=np.float64)):
        cmd = np.tile(command, (b * k, 1))
        refs = cmg_references(generator, cmd, steps, seed=seed)
        res = track_references(
            cfg,
            refs,
            randomize=draws > 0,
            seed=seed,
            residual=feedback_residual(sets, cmd),
            draw_ids=np.tile(np.arange(k), b) if draws > 0 else None,
        )
        t = res.time_to_fall
        if speed_sigma > 0:
            want = commanded_displacement(cmd, t)
            err = np.linalg.norm(res.drift_xy - want, axis=1) / np.maximum(t, cfg.control_dt)
            t = t * np.exp(-((err / speed_sigma) ** 2))
        out[:, c] = t.reshape(b, k).mean(1)
    return out


def search_gains(
    generator: Generator,
    cfg: SimConfig,
    start: BalanceGains,
    search: SearchConfig,
    generations: int,
    population: int = 48,
    elite: int = 8,
    seed: int = 0,
    on_generation: Callable[[dict[str, float]], None] | None = None,
) -> SearchResult:
    """The cross-entropy method from ``start`` over ``search.free`` (see the module docstring)."""
    if not 1 <= elite < population:
        raise ValueError(f"elite must be in [1, population), got {elite} of {population}")
    rng = np.random.default_rng(seed)
    full0 = start.to_vector()[0].numpy().astype(np.float64)
    idx = search.indices()
    spread0 = search.std()
    mean, spread = full0[idx].copy(), spread0.copy()

    def as_gains(values: np.ndarray) -> BalanceGains:
        full = np.tile(full0, (len(values), 1))
        full[:, idx] = values
        return BalanceGains.from_vector(torch.as_tensor(full), start.max_offset_rad)

    def score(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = fall_times(generator, cfg, as_gains(values), search.commands, search.seconds,
                       search.draws, seed, search.speed_sigma)  # fmt: skip
        return t.mean(1), t

    zero = fall_times(generator, cfg, as_gains(np.zeros((1, len(idx)))), search.commands,
                      search.seconds, search.draws, seed, search.speed_sigma)[0]  # fmt: skip
    start_s, start_t = score(mean[None])
    best_value, best_score, best_t = mean.copy(), float(start_s[0]), start_t[0]
    history = []
    for g in range(generations):
        cand = mean + spread * rng.standard_normal((population, len(idx)))
        cand[0] = best_value
        s, t = score(cand)
        order = np.argsort(-s)
        top = cand[order[:elite]]
        mean, spread = top.mean(0), top.std(0) + 0.05 * spread0
        if s[order[0]] > best_score:
            best_value, best_score, best_t = cand[order[0]].copy(), float(s[order[0]]), t[order[0]]
        row = {
            "generation": g,
            "best_s": best_score,
            "elite_mean_s": float(s[order[:elite]].mean()),
            "median_s": float(np.median(s)),
        }
        history.append(row)
        if on_generation:
            on_generation(row)
    return SearchResult(
        gains=as_gains(best_value[None]),
        score=best_score,
        start_score=float(start_s[0]),
        zero_score=float(zero.mean()),
        per_command={
            "zero": zero.tolist(),
            "start": start_t[0].tolist(),
            "found": best_t.tolist(),
        },
        history=history,
    )


def gains_toml(gains: BalanceGains, search: dict[str, Any] | None = None) -> str:
    """Gain set 0 (and the search settings) in the layout of ``assets/sim/balance.toml``."""
    d = gains.to_dict()
    lines = [f"max_offset_rad = {d.pop('max_offset_rad')}"]
    for table in ("stance", "swing", "torso"):
        rows = d.get(table) or {}
        lines.append(f"\n[{table}]")
        for role, feats in rows.items():
            inner = ", ".join(f"{k} = {v}" for k, v in feats.items())
            lines.append(f"{role} = {{ {inner} }}")
    if search:
        lines.append("\n[search]")
        for key, value in search.items():
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)
    return repr(value)


def _write_replacing(path: Path, text: str) -> None:
    """Write beside ``path``, then rename over it: an earlier gains file (perhaps the ``--start``
    one) is never left half-written."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    from rich.table import Table

    from runlab.console import output_console
    from runlab.sim.feasibility_report import add_generator_args, load_generator_arg

    p = OneLineParser(
        prog="python -m runlab.sim.balance_search",
        description="Search the balance feedback's gains on a CMG (cross-entropy method).",
    )
    add_generator_args(p)
    p.add_argument("--search-seed", type=int, default=0,
                   help="seed of the candidates and of the randomised draws")  # fmt: skip
    p.add_argument("--generations", type=positive_int, default=30)
    p.add_argument("--population", type=positive_int, default=48)
    p.add_argument("--elite", type=positive_int, default=8)
    p.add_argument("--set", action=set_action("runlab.sim.config:sim_schema"), default=[],
                   help="sim override, e.g. balance.search.seconds=8")  # fmt: skip
    p.add_argument("--start", help="start from these gains (TOML; default assets/sim/balance.toml)")
    p.add_argument("--out", required=True, help="write the found gains here (TOML)")
    args = p.parse_args(argv)
    console = output_console()
    try:
        cfg = load_sim_config(args.set)
        search = SearchConfig.from_dict(cfg.balance.get("search"))
        start = load_gains(Path(args.start)) if args.start else BalanceGains.from_dict(cfg.balance)
        gen = load_generator_arg(args)

        def show(row: dict[str, float]) -> None:
            console.print(
                f"generation {row['generation'] + 1}/{args.generations}: "
                f"best {row['best_s']:.2f} s, elite {row['elite_mean_s']:.2f} s, "
                f"median {row['median_s']:.2f} s"
            )

        result = search_gains(gen, cfg, start, search, args.generations, args.population,
                              args.elite, args.search_seed, show)  # fmt: skip
    except (ConfigError, FileNotFoundError, ValueError, CheckpointError) as exc:
        print(f"balance_search: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    raw_search = cfg.balance.get("search")
    _write_replacing(out, gains_toml(result.gains, raw_search))
    _write_replacing(
        out.with_suffix(".json"),
        json.dumps(
            {
                "score_s": result.score,
                "start_score_s": result.start_score,
                "zero_score_s": result.zero_score,
                "per_command": result.per_command,
                "commands": search.commands.tolist(),
                "seconds": search.seconds,
                "history": result.history,
            },
            indent=2,
        ),
    )
    how = f"mean of {search.draws} randomised robots" if search.draws else "one nominal robot"
    table = Table(title=f"time to fall from standing, s (of {search.seconds:g}; {how})")
    table.add_column("command")
    for name in ("zero feedback", "start gains", "found gains"):
        table.add_column(name, justify="right")
    for c, command in enumerate(search.commands):
        table.add_row(
            str([float(x) for x in command]),
            *(f"{result.per_command[k][c]:.2f}" for k in ("zero", "start", "found")),
        )
    console.print(table)
    console.print(f"gains written to {out} (history in {out.with_suffix('.json')})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
