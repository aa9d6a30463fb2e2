"""``runlab`` (or ``python -m runlab``): the clip store from the command line.

Every command prints for a person by default and, with ``--json``, one JSON document on stdout for
a script. Errors go to stderr with exit status 2; a failed integrity check exits with 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from runlab.cli_types import OneLineParser, positive_float, positive_int
from runlab.console import output_console
from runlab.paths import data_root, store_dir


def _add_locations(parser: argparse.ArgumentParser, default: Any) -> None:
    parser.add_argument(
        "--data", default=default, help="data root (default: $RUNLAB_DATA or ./data)"
    )
    parser.add_argument(
        "--store", default=default, help="clip store folder (default: <data>/store)"
    )


def _parser() -> argparse.ArgumentParser:
    common = OneLineParser(add_help=False)
    common.add_argument(
        "--json",
        action="store_true",
        default=argparse.SUPPRESS,
        help="print one JSON document instead of tables",
    )
    # --data and --store go before or after the command (`runlab --data X store versions` or
    # `runlab store versions --data X`), as workflow.py takes --data before or after the stage:
    # given after, they override; not given, they leave the top-level value alone.
    _add_locations(common, argparse.SUPPRESS)
    parser = OneLineParser(prog="runlab", description=__doc__)
    parser.add_argument(
        "--json",
        action="store_true",
        default=argparse.SUPPRESS,
        help="print one JSON document instead of tables",
    )
    _add_locations(parser, None)
    top = parser.add_subparsers(dest="group", required=True)
    store = top.add_parser(
        "store", parents=[common], help="inspect, tag, diff, verify and export the clip store"
    )
    sub = store.add_subparsers(dest="command", required=True)

    sub.add_parser("versions", parents=[common], help="every version with its lineage")
    p = sub.add_parser("show", parents=[common], help="counts, classes, quality of a version")
    p.add_argument("version", nargs="?", help="number, tag or 'latest' (default)")
    p = sub.add_parser("diff", parents=[common], help="clips added, removed and changed")
    p.add_argument("a")
    p.add_argument("b")
    p = sub.add_parser("histogram", parents=[common], help="velocity histograms of a version")
    p.add_argument("version", nargs="?")
    p.add_argument("--png", help="also write the four histograms as a PNG")
    p.add_argument(
        "--subset",
        default="accepted+mirrored",
        help="all | accepted | accepted+mirrored (text output; the PNG shows all)",
    )
    p = sub.add_parser("tag", parents=[common], help="name a version")
    p.add_argument("version")
    p.add_argument("name")
    p.add_argument("--force", action="store_true", help="move an existing tag")
    p.add_argument("--note", help="a note stored with the tag")
    p = sub.add_parser("untag", parents=[common], help="delete a tag (the history keeps it)")
    p.add_argument("name")
    sub.add_parser("tags", parents=[common], help="every tag event")
    p = sub.add_parser("export", parents=[common], help="write clips as robot motion files")
    p.add_argument("version", nargs="?")
    p.add_argument("--format", required=True, choices=("csv", "mjlab-npz"))
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--clip", action="append", help="only this clip (repeatable)")
    p.add_argument("--all", action="store_true", help="rejected clips too")
    p.add_argument("--no-mirrors", action="store_true", help="leave out mirrored copies")
    p.add_argument("--fps", type=positive_float, help="resample to this rate (LAFAN1 CSV is 30 Hz)")
    p = sub.add_parser("verify", parents=[common], help="re-hash the data files of versions")
    p.add_argument("versions", nargs="*", help="default: every version")
    p = sub.add_parser(
        "clean", parents=[common], help="delete data files no commit references (killed writers)"
    )
    p.add_argument("--dry-run", action="store_true", help="list them, delete nothing")
    p = sub.add_parser(
        "sampler",
        parents=[common],
        help="speed-balanced sampling of training windows: weights and histograms",
    )
    p.add_argument("version", nargs="?")
    p.add_argument("--window", type=positive_int, default=16, help="frames per window")
    p.add_argument("--stride", type=positive_int, default=1)
    p.add_argument("--split", default="train", help="train | val | test | all")
    p.add_argument(
        "--draws", type=positive_int, default=200_000, help="samples drawn for the report"
    )
    p.add_argument("--seed", type=int, default=0)
    p = sub.add_parser("hash", parents=[common], help="content hash of a version's frames")
    p.add_argument("version", nargs="?")
    p.add_argument("--recompute", action="store_true", help="recompute it from the frames")
    return parser


def _store(args: argparse.Namespace):
    from runlab.datasets.store import ClipStore

    root = Path(args.store) if args.store else store_dir(data_root(args.data))
    return ClipStore(root)


def _histogram(store, args) -> dict[str, Any]:
    from runlab.datasets.plots import histogram_png
    from runlab.datasets.queries import all_histograms

    v = store.resolve(args.version)
    hists = all_histograms(store, v)
    if args.subset not in hists:
        raise ValueError(f"unknown subset {args.subset!r}; known: {', '.join(hists)}")
    out: dict[str, Any] = {
        "version": v,
        "subset": args.subset,
        "histograms": {k: h.as_dict() for k, h in hists[args.subset].items()},
        "subsets": {s: {k: h.as_dict() for k, h in hs.items()} for s, hs in hists.items()},
    }
    if args.png:
        counts = store.version_info(v).metadata.get("store_counts") or {}
        title = (
            f"{store.root} version {v}: {counts.get('accepted', '?')} accepted clips "
            f"(incl. {counts.get('mirrored', 0)} mirrored copies)"
        )
        out["png"] = str(histogram_png(hists, args.png, title))
    return out


def _run(args: argparse.Namespace) -> tuple[Any, Any, int]:
    """(data for --json, renderable for people, exit status) of one command."""
    from runlab.datasets import cli_render as render
    from runlab.datasets import diff, queries, summary

    store = _store(args)
    cmd = args.command
    if cmd == "versions":
        tags = store.tags()
        rows = [summary.version_row(store, info, tags) for info in store.versions()]
        return rows, render.versions(rows, str(store.root)), 0
    if cmd == "show":
        s = summary.version_summary(store, args.version)
        return s, render.show(s), 0
    if cmd == "diff":
        d = diff.diff_versions(store, args.a, args.b)
        return d, render.diff(d), 0
    if cmd == "histogram":
        h = _histogram(store, args)
        return h, render.histogram(h), 0
    if cmd == "tag":
        e = store.tag(args.version, args.name, force=args.force, note=args.note)
        return e.__dict__, f"tag {e.name} → version {e.version}", 0
    if cmd == "untag":
        e = store.untag(args.name)
        return e.__dict__, f"tag {e.name} deleted", 0
    if cmd == "tags":
        events = [e.__dict__ for e in store.tag_history()]
        lines = [f"{e['created_at']}  {e['name']} → {e['version']}" for e in events]
        return {"current": store.tags(), "history": events}, "\n".join(lines) or "no tags", 0
    if cmd == "export":
        from runlab.pipeline.sources.export import export_clips

        m = export_clips(
            store,
            args.out,
            args.format,
            args.version,
            clip_ids=args.clip,
            accepted_only=not args.all,
            include_mirrors=not args.no_mirrors,
            fps=args.fps,
        )
        return m, f"exported {len(m['clips'])} clips of version {m['version']} to {args.out}", 0
    if cmd == "verify":
        v = queries.verify(store, args.versions or None).as_dict()
        return v, render.verify(v), 0 if v["ok"] else 1
    if cmd == "clean":
        c = queries.clean(store, args.dry_run)
        verb = "would delete" if c["dry_run"] else "deleted"
        text = f"{verb} {c['files']} untracked file(s), {c['bytes'] / 2**20:.1f} MiB"
        return c, text, 0
    if cmd == "sampler":
        from runlab.datasets.sampler import sampler_for
        from runlab.datasets.torch_dataset import WindowDataset

        split = None if args.split == "all" else args.split
        ds = WindowDataset.from_store(
            store, args.version, args.window, stride=args.stride, split=split
        )
        if len(ds) == 0:
            raise ValueError(f"no {args.window}-frame windows in split {args.split!r}")
        r = sampler_for(ds, seed=args.seed).report(n_draws=args.draws)
        data = {
            "version": ds.arrays.version,
            "windows": len(ds),
            "split": args.split,
            **r.as_dict(),
        }
        return data, render.sampler(data), 0
    if cmd == "hash":
        if args.recompute:
            report = queries.content_hash(store, args.version, recompute=True)
            data = {
                "version": report.version,
                "recorded": report.recorded,
                "recomputed": report.recomputed,
                "clips": report.clips_checked,
                "mismatched_clips": report.mismatched_clips,
                "ok": report.ok,
            }
            verdict = "ok" if report.ok else "MISMATCH"
            text = f"version {report.version}: {report.recomputed} ({verdict})"
            return data, text, 0 if report.ok else 1
        v = store.resolve(args.version)
        recorded = queries.content_hash(store, v)
        return {"version": v, "content_hash": recorded}, f"version {v}: {recorded}", 0
    raise ValueError(f"unknown command {cmd!r}")


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    as_json = getattr(args, "json", False)
    from runlab.config import ConfigError
    from runlab.datasets.errors import StoreError
    from runlab.datasets.stats import StatsError

    try:
        data, human, status = _run(args)
    except (StoreError, StatsError, ConfigError, ValueError, FileNotFoundError) as exc:
        if as_json:
            print(json.dumps({"error": str(exc), "type": type(exc).__name__}))
        else:
            output_console(stderr=True).print(f"[red]error:[/red] {exc}", highlight=False)
        return 2
    if as_json:
        print(json.dumps(data, indent=2, sort_keys=True, default=str))
    else:
        output_console().print(human)
    return status


if __name__ == "__main__":
    sys.exit(main())
