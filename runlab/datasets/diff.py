"""What changed between two store versions, clip by clip, and why (in words and as data)."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

from runlab.datasets.store import ClipStore

# Columns whose change is reported; frames_sha256 stands for "the frames changed".
IGNORED = {"clip_id", "scale_fit", "joint_names", "q_throughput_fps"}
METADATA_KEYS = ("stage", "config_hash", "runlab_version", "git_commit", "content_hash", "source")


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def flat_config(config: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(config, dict):
        return {prefix: config}
    out: dict[str, Any] = {}
    for k, v in config.items():
        out.update(flat_config(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def config_changes(a: Any, b: Any) -> dict[str, list[Any]]:
    fa, fb = flat_config(a or {}), flat_config(b or {})
    return {
        k: [fa.get(k), fb.get(k)]
        for k in sorted(set(fa) | set(fb))
        if not _same(fa.get(k), fb.get(k))
    }


def diff_versions(store: ClipStore, a: int | str, b: int | str) -> dict[str, Any]:
    va, vb = store.resolve(a), store.resolve(b)
    ia, ib = store.version_info(va), store.version_info(vb)
    rows_a = {r["clip_id"]: r for r in store.clips(va).to_pylist()}
    rows_b = {r["clip_id"]: r for r in store.clips(vb).to_pylist()}
    added = sorted(set(rows_b) - set(rows_a))
    removed = sorted(set(rows_a) - set(rows_b))
    changed = []
    reasons: Counter[str] = Counter()
    for cid in sorted(set(rows_a) & set(rows_b)):
        ra, rb = rows_a[cid], rows_b[cid]
        fields = {
            k: [ra.get(k), rb.get(k)]
            for k in sorted(set(ra) | set(rb))
            if k not in IGNORED and not _same(ra.get(k), rb.get(k))
        }
        if fields:
            if "frames_sha256" in fields:
                fields["frames"] = fields.pop("frames_sha256")
            reasons.update(fields.keys())
            changed.append({"clip_id": cid, "fields": fields})
    meta = {
        k: [ia.metadata.get(k), ib.metadata.get(k)]
        for k in METADATA_KEYS
        if ia.metadata.get(k) != ib.metadata.get(k)
    }
    cfg = config_changes(ia.metadata.get("config"), ib.metadata.get("config"))
    result = {
        "a": va,
        "b": vb,
        "metadata": meta,
        "config_changes": cfg,
        "added": added,
        "removed": removed,
        "changed": changed,
        "unchanged": len(set(rows_a) & set(rows_b)) - len(changed),
        "change_counts": dict(sorted(reasons.items())),
        "counts": {"a": ia.metadata.get("store_counts"), "b": ib.metadata.get("store_counts")},
    }
    result["explanation"] = explain(result, rows_a, rows_b, ib.metadata)
    return result


def _mirrors(ids: list[str], rows: dict[str, dict[str, Any]]) -> int:
    return sum(bool(rows[c].get("mirror")) for c in ids)


def explain(d: dict[str, Any], rows_a: dict, rows_b: dict, meta_b: dict[str, Any]) -> list[str]:
    """The diff in sentences a person can act on."""
    a, b = d["a"], d["b"]
    lines = []
    if d["metadata"] or d["config_changes"]:
        stage = meta_b.get("stage", "?")
        base = meta_b.get("base_version")
        lines.append(
            f"version {b} was written by stage {stage!r}"
            + (f" on top of version {base}" if base is not None else "")
        )
    for key, (x, y) in d["metadata"].items():
        if key in ("config_hash", "content_hash", "git_commit"):
            x, y = (str(x)[:12] if x else x), (str(y)[:12] if y else y)
        lines.append(f"{key}: {x} → {y}")
    for key, (x, y) in list(d["config_changes"].items())[:20]:
        lines.append(f"setting {key}: {x} → {y}")
    if d["added"]:
        m = _mirrors(d["added"], rows_b)
        lines.append(f"+{len(d['added'])} clips added" + (f" ({m} mirrored copies)" if m else ""))
    if d["removed"]:
        m = _mirrors(d["removed"], rows_a)
        lines.append(
            f"-{len(d['removed'])} clips removed" + (f" ({m} mirrored copies)" if m else "")
        )
    if d["changed"]:
        parts = ", ".join(f"{k} {n}" for k, n in d["change_counts"].items())
        lines.append(f"~{len(d['changed'])} clips changed ({parts})")
    for item in d["changed"]:
        acc = item["fields"].get("accepted")
        if acc and acc[0] and not acc[1]:
            reasons = "; ".join(rows_b[item["clip_id"]].get("reject_reasons") or [])
            lines.append(f"  newly rejected {item['clip_id']}: {reasons}")
        elif acc and acc[1] and not acc[0]:
            lines.append(f"  newly accepted {item['clip_id']}")
    if not (d["added"] or d["removed"] or d["changed"]):
        lines.append(f"versions {a} and {b} hold the same clips")
    return lines
