"""The ``runlab`` source files a module needs, found by following its imports transitively.

A stage's code dependencies are this closure of its entry modules, so an edit anywhere on the
path a stage runs (a limit deep in the IK, a reader, a helper) reruns it, and a file the stage
never imports does not. Imports inside functions count as well as top-level ones: the stages
import lazily to keep startup fast.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

from runlab.paths import REPO_ROOT

PACKAGE = "runlab"


def module_file(module: str) -> Path | None:
    """The file of a ``runlab`` module (a package's ``__init__.py``), or None if there is none."""
    parts = module.split(".")
    if parts[0] != PACKAGE:
        return None
    base = REPO_ROOT.joinpath(*parts)
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _package_of(module: str, path: Path) -> str:
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


@cache
def _imports(module: str, mtime_ns: int) -> tuple[str, ...]:
    """The ``runlab`` modules one module imports directly (``mtime_ns`` keys the cache)."""
    path = module_file(module)
    assert path is not None
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                anchor = _package_of(module, path).split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.add(base)
            # ``from runlab.x import y`` may name a module y as well as an attribute.
            found.update(f"{base}.{alias.name}" for alias in node.names)
    out: set[str] = set()
    for name in found:
        parts = name.split(".")
        # every enclosing package's __init__ runs on import as well
        for i in range(1, len(parts) + 1):
            prefix = ".".join(parts[:i])
            if module_file(prefix) is not None:
                out.add(prefix)
    out.discard(module)
    return tuple(sorted(out))


def import_closure(*modules: str) -> list[Path]:
    """Every ``runlab`` source file reached from ``modules``, themselves included, sorted."""
    seen: set[str] = set()
    todo = [m for m in modules]
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        path = module_file(module)
        if path is None:
            raise ModuleNotFoundError(
                f"{module} is not a runlab module (no file under {REPO_ROOT})"
            )
        seen.add(module)
        todo.extend(_imports(module, path.stat().st_mtime_ns))
    return sorted({p for m in seen if (p := module_file(m)) is not None})
