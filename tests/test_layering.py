"""runlab's packages form layers: a module imports only from its own layer or lower ones, and the
modules' top-level imports have no cycles.

Layers, lowest first: the base modules (``runlab/*.py`` that are not orchestration), ``datasets``,
``models``, ``sim``, ``pipeline`` (curation judges clips in the policy simulator), ``policy``,
``review``. Orchestration may import anything and nothing below may import it: ``stages``,
``stage_registry``, ``cli``, ``all_stage``, ``__main__``, and every stage's entry module
(``*_stage.py``, ``*/stage.py``), which wires its layer to the rest of the run.

Imports inside functions and under ``if TYPE_CHECKING:`` count for the layers; cycles are among
the imports a module runs when it is imported (its top-level ones, ``TYPE_CHECKING`` left out).
Parsed, not imported, like ``runlab.import_closure``.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

from runlab.paths import REPO_ROOT

PACKAGE = REPO_ROOT / "runlab"
LAYERS = ("base", "datasets", "models", "sim", "pipeline", "policy", "review")
ORCHESTRATION = {
    "runlab.stages",
    "runlab.stage_registry",
    "runlab.cli",
    "runlab.all_stage",
    "runlab.__main__",
}


@dataclass(frozen=True)
class Import:
    source: str  # importing module
    target: str  # imported runlab module
    path: Path
    line: int
    text: str
    runs_on_import: bool  # top level, outside ``if TYPE_CHECKING:``

    def where(self) -> str:
        return f"{self.path.relative_to(REPO_ROOT)}:{self.line}: {self.text}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO_ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_orchestration(module: str) -> bool:
    last = module.rpartition(".")[2]
    return module in ORCHESTRATION or last == "stage" or last.endswith("_stage")


def layer(module: str) -> int | None:
    """The module's layer (its index in ``LAYERS``), None for orchestration."""
    if _is_orchestration(module):
        return None
    parts = module.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 and parts[1] in LAYERS[1:] else 0


def _resolve(name: str) -> str | None:
    """The runlab module ``name`` is or lies in (``runlab.x.Y`` -> ``runlab.x``)."""
    parts = name.split(".")
    while parts:
        if (candidate := ".".join(parts)) in MODULES:
            return candidate
        parts.pop()
    return None


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _targets(module: str, path: Path, node: ast.Import | ast.ImportFrom) -> set[str]:
    if isinstance(node, ast.Import):
        names = [alias.name for alias in node.names]
    else:
        if node.level:  # relative: resolve against this module's package
            package = module if path.name == "__init__.py" else module.rpartition(".")[0]
            anchor = package.split(".")
            anchor = anchor[: len(anchor) - node.level + 1]
            base = ".".join(anchor + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        # ``from runlab.x import y`` imports the module ``runlab.x.y`` where there is one, else
        # the name y of ``runlab.x``
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names]
    return {t for n in names if n.startswith("runlab") and (t := _resolve(n)) not in (None, module)}


def imports(module: str) -> list[Import]:
    path = MODULES[module]
    tree = ast.parse(path.read_text(), filename=str(path))
    lines = path.read_text().splitlines()
    found: list[Import] = []

    def visit(node: ast.AST, runs: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import | ast.ImportFrom):
                text = lines[child.lineno - 1].strip()
                for target in sorted(_targets(module, path, child)):
                    found.append(Import(module, target, path, child.lineno, text, runs))
                continue
            inner = runs and not isinstance(
                child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda
            )
            if isinstance(child, ast.If) and _is_type_checking(child):
                for sub in child.body:
                    visit(ast.Module(body=[sub], type_ignores=[]), False)
                for sub in child.orelse:
                    visit(ast.Module(body=[sub], type_ignores=[]), runs)
                continue
            visit(child, inner)

    visit(tree, True)
    return found


ALL_IMPORTS = [imp for module in MODULES for imp in imports(module)]


def test_no_imports_from_a_higher_layer():
    bad = []
    for imp in ALL_IMPORTS:
        source, target = layer(imp.source), layer(imp.target)
        if source is None:
            continue  # orchestration imports anything
        if target is None or target > source:
            to = "orchestration" if target is None else LAYERS[target]
            bad.append(f"{imp.where()}  ({LAYERS[source]} imports {to}: {imp.target})")
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)


def _cycles(edges: dict[str, dict[str, Import]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, {}))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, {})))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def test_no_import_cycles():
    edges: dict[str, dict[str, Import]] = {}
    for imp in ALL_IMPORTS:
        if imp.runs_on_import:
            edges.setdefault(imp.source, {}).setdefault(imp.target, imp)
    cycles = _cycles(edges)
    report = []
    for component in cycles:
        members = set(component)
        report.append("cycle among " + ", ".join(component) + ":")
        report += [
            f"  {imp.where()}"
            for source in component
            for target, imp in sorted(edges.get(source, {}).items())
            if target in members
        ]
    assert not cycles, "import cycles:\n" + "\n".join(report)


def test_the_checker_classifies_modules_and_sees_lazy_imports():
    assert layer("runlab.config") == 0
    assert layer("runlab.datasets.store") == LAYERS.index("datasets")
    assert layer("runlab.pipeline.curate.run") == LAYERS.index("pipeline")
    assert layer("runlab.pipeline.curate.stage") is None
    assert layer("runlab.models.train_cmg_stage") is None
    assert layer("runlab.stages") is None
    assert any(not i.runs_on_import for i in ALL_IMPORTS)  # imports inside functions count
    assert {i.source for i in ALL_IMPORTS} >= {"runlab.stages", "runlab.datasets.store"}
