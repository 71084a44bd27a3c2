"""The package's import graph: no cycle, and every import points down the layers.

Every ``import`` and ``from ... import`` statement of every module under ``src/bimanual`` is
read from its ``ast`` (lazy imports inside functions and ``TYPE_CHECKING`` blocks included,
and the submodules of a package front's :func:`bimanual._lazy.lazy_names` table)
and resolved to the module file it names: ``from pkg import name`` names ``pkg`` and, when it
is a module, ``pkg.name`` (so ``from . import sibling`` also names the package: it reads the
sibling from the package's namespace; a compiled module imports its siblings' functions by
name, ``from .kernel import factor``). A cycle or an import of a higher layer fails, with the
file and line."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: The layers, bottom first: a module may import its own layer and the ones below, never a
#: higher one (a module belongs to the layer of its longest matching prefix).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("private leaf helpers", ("bimanual._tables", "bimanual._log", "bimanual._gc",
                              "bimanual._version", "bimanual._preload", "bimanual._jit",
                              "bimanual._lazy")),
    ("errors, codes, safe I/O", ("bimanual._errors", "bimanual._codes", "bimanual._safeio",
                                 "bimanual._progress")),
    ("configuration", ("bimanual._schema", "bimanual.config")),
    ("results", ("bimanual.results",)),
    ("model", ("bimanual.model",)),
    ("attention", ("bimanual.attention",)),
    ("rally", ("bimanual.rally", "bimanual.scenarios")),
    ("io, figures, envs", ("bimanual.io", "bimanual.figures", "bimanual.envs")),
    ("studies, sweeps, bench", ("bimanual.studies", "bimanual.sweeps", "bimanual.bench")),
    ("cli and the package's front", ("bimanual.cli", "bimanual")),
)
#: modules that import nothing of the package
LEAVES = ("bimanual._tables", "bimanual._log", "bimanual._gc", "bimanual._version",
          "bimanual._preload", "bimanual._jit", "bimanual._lazy")


def _name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_name(f): f for f in sorted((SRC / "bimanual").rglob("*.py"))}


def _resolve(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str) -> dict[str, int]:
    """The package modules ``module`` imports, each with the line of its first import."""
    path = MODULES[module]
    base = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: dict[str, int] = {}
    tree = ast.parse(path.read_text(encoding="utf-8"))
    tables = {t.id: node.value for node in tree.body if isinstance(node, ast.Assign)
              for t in node.targets if isinstance(t, ast.Name)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id == "lazy_names" and len(node.args) == 2):
            # names imported on first use (bimanual._lazy): the submodules of the table
            table = node.args[1]
            table = tables.get(table.id, table) if isinstance(table, ast.Name) else table
            assert isinstance(table, ast.Dict), f"{module}: lazy_names needs a dict literal"
            targets = [f"{base}.{v.value}" for v in table.values
                       if isinstance(v, ast.Constant)]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = base
                for _ in range(node.level - 1):
                    pkg = pkg.rpartition(".")[0]
                mod = f"{pkg}.{node.module}" if node.module else pkg
            else:
                mod = node.module or ""
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for target in targets:
            found = _resolve(target)
            if found is not None and found != module:
                out.setdefault(found, node.lineno)
    return out


GRAPH = {m: _imports(m) for m in MODULES}


def layer(module: str) -> int:
    best: tuple[int, int] | None = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and (best is None
                                                                 or len(p) > best[1]):
                best = (i, len(p))
    assert best is not None, f"{module} is in no layer of LAYERS: add it"
    return best[0]


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), and self-loops."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    return found


def test_every_module_is_in_a_layer():
    for m in MODULES:
        layer(m)


def test_no_import_cycle():
    cycles = _cycles()
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_imports_point_down_the_layers():
    bad = [f"{MODULES[m].relative_to(SRC)}:{line} imports {t} "
           f"({LAYERS[layer(m)][0]} -> {LAYERS[layer(t)][0]})"
           for m, edges in GRAPH.items() for t, line in edges.items() if layer(t) > layer(m)]
    assert not bad, "\n".join(bad)


def test_leaves_import_nothing_of_the_package():
    for leaf in LEAVES:
        assert not GRAPH[leaf], f"{leaf} imports {sorted(GRAPH[leaf])}"


@pytest.mark.parametrize("source, expected", [
    ("from . import solver\n", {"bimanual.attention", "bimanual.attention.solver"}),
    ("from .kernel import factor\n", {"bimanual.attention.kernel"}),
    ("from .. import attention\n", {"bimanual", "bimanual.attention"}),
    ("from . import solver, Status\n", {"bimanual.attention", "bimanual.attention.solver"}),
    ("def f():\n    from ..results import Status\n", {"bimanual.results"}),
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..config import RallyConfig\n",
     {"bimanual.config"}),
    ("import bimanual._codes as c\n", {"bimanual._codes"}),
    ("_AT = {'f': 'kernel'}\n__getattr__, __dir__ = lazy_names(__name__, _AT)\n",
     {"bimanual.attention.kernel"}),
])
def test_the_walk_sees_lazy_type_checking_and_package_imports(tmp_path, monkeypatch, source,
                                                             expected):
    """The checks above can fail: the walk finds each kind of import."""
    fake = SRC / "bimanual" / "attention" / "_probe_for_test.py"
    monkeypatch.setitem(MODULES, "bimanual.attention._probe_for_test", fake)
    monkeypatch.setattr(Path, "read_text", lambda self, encoding=None: source
                        if self == fake else Path.read_bytes(self).decode(encoding or "utf-8"))
    assert set(_imports("bimanual.attention._probe_for_test")) == expected


def test_a_cycle_is_found(monkeypatch):
    import sys

    fake = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}
    monkeypatch.setattr(sys.modules[__name__], "GRAPH", fake)
    assert _cycles() == [["a", "b", "c"]]
