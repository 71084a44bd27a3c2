"""The names the documentation cites exist in the code.

``docs/paper-mapping.md`` maps every equation to the function that implements it, and the
other pages and the docstrings name functions, constants and modules too. When the code is
rebuilt those names rot silently (the site builds either way: a backticked name is plain
code, and an unresolved Sphinx role becomes plain code as well). These tests resolve every
such name statically, from the ``ast`` of ``src/bimanual`` (no import, so no optional extra
is needed and nothing is compiled):

* a backticked dotted name in ``docs/**/*.md`` whose first part is ``bimanual``, a module
  or a class of the package (``method._solve_range``, ``lq.riccati_factor``,
  ``RallyConfig.workspace_limit``), and a backticked private name (``_newton``);
* the target of every ``:func:``, ``:class:``, ``:data:``, ``:mod:``, ``:meth:`` and
  ``:attr:`` role in the package's docstrings that points into the package.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
DOCS = ROOT / "docs"
#: a backticked token that ends like one of these is a file name, not a code name
FILE_SUFFIXES = {"md", "py", "json", "jsonl", "toml", "png", "svg", "gif", "mp4", "parquet",
                 "arrow", "csv", "html", "txt", "yml", "yaml", "npz", "cff", "log"}
ROLE = re.compile(r":(?:func|class|data|mod|meth|attr|obj):`!?~?([^`<>]+?)`")
TOKEN = re.compile(r"`([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)`")


class Package:
    """Every module of ``src/bimanual`` with its top-level names, class members and imports."""

    def __init__(self, src: Path) -> None:
        self.defs: dict[str, set[str]] = {}  # module -> names defined there
        self.imports: dict[str, dict[str, tuple[str, str | None]]] = {}  # name -> (mod, name)
        self.members: dict[str, set[str]] = {}  # "module.Class" -> member names
        self.docstrings: dict[str, list[str]] = {}  # module -> its docstrings
        for path in sorted((src / "bimanual").rglob("*.py")):
            rel = path.relative_to(src).with_suffix("")
            parts = list(rel.parts)
            is_pkg = parts[-1] == "__init__"
            if is_pkg:
                parts = parts[:-1]
            self._read(".".join(parts), is_pkg, ast.parse(path.read_text(encoding="utf-8")))
        self.basenames = {m.rsplit(".", 1)[-1] for m in self.defs}
        self.classes = {c.rsplit(".", 1)[-1]: c for c in self.members}

    def _read(self, module: str, is_pkg: bool, tree: ast.Module) -> None:
        defs: set[str] = set()
        imports: dict[str, tuple[str, str | None]] = {}
        docs: list[str] = []
        package = module if is_pkg else module.rpartition(".")[0]

        def targets(node: ast.AST) -> list[str]:
            if isinstance(node, ast.Name):
                return [node.id]
            if isinstance(node, (ast.Tuple, ast.List)):
                return [n for e in node.elts for n in targets(e)]
            return []

        def top(body: list[ast.stmt]) -> None:
            for node in body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    defs.add(node.name)
                elif isinstance(node, ast.ClassDef):
                    defs.add(node.name)
                    self.members[f"{module}.{node.name}"] = cls(node)
                elif isinstance(node, ast.Assign):
                    for t in node.targets:
                        defs.update(targets(t))
                    if targets(node.targets[0]) == ["_LAZY"] and isinstance(node.value,
                                                                           ast.Dict):
                        # names a package's __getattr__ imports on first use
                        for key, value in zip(node.value.keys, node.value.values,
                                              strict=True):
                            if isinstance(key, ast.Constant) and isinstance(value,
                                                                            ast.Constant):
                                imports[key.value] = (f"{package}.{value.value}", key.value)
                elif isinstance(node, ast.AnnAssign):
                    defs.update(targets(node.target))
                elif isinstance(node, ast.ImportFrom):
                    base = node.module or ""
                    if node.level:
                        up = package.split(".")[: len(package.split(".")) - node.level + 1]
                        base = ".".join(up + ([base] if base else []))
                    for alias in node.names:
                        imports[alias.asname or alias.name] = (base, alias.name)
                elif isinstance(node, ast.Import):
                    for alias in node.names:
                        if alias.asname:
                            imports[alias.asname] = (alias.name, None)
                elif isinstance(node, (ast.If, ast.Try)):
                    top(node.body)
                    top(node.orelse)
                    for handler in getattr(node, "handlers", []):
                        top(handler.body)
                    top(getattr(node, "finalbody", []))

        def cls(node: ast.ClassDef) -> set[str]:
            names: set[str] = set()
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    names.add(item.name)
                    for sub in ast.walk(item):  # instance attributes: self.name = ...
                        if (isinstance(sub, ast.Attribute) and isinstance(sub.ctx, ast.Store)
                                and isinstance(sub.value, ast.Name) and sub.value.id == "self"):
                            names.add(sub.attr)
                elif isinstance(item, ast.Assign):
                    for t in item.targets:
                        names.update(targets(t))
                elif isinstance(item, ast.AnnAssign):
                    names.update(targets(item.target))
            return names

        top(tree.body)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef,
                                 ast.ClassDef)):
                doc = ast.get_docstring(node, clean=False)
                if doc:
                    docs.append(doc)
        self.defs[module] = defs
        self.imports[module] = imports
        self.docstrings[module] = docs

    def resolve(self, parts: list[str], depth: int = 0) -> bool:
        """Whether the absolute dotted path ``parts`` names a module, a module-level name or
        a class member of the package (following re-exports)."""
        if depth > 10 or not parts or parts[0] != "bimanual":
            return False
        for i in range(len(parts), 0, -1):
            module = ".".join(parts[:i])
            if module in self.defs:
                break
        else:
            return False
        rest = parts[i:]
        if not rest:
            return True
        head = rest[0]
        if head in self.defs[module]:
            if len(rest) == 1:
                return True
            members = self.members.get(f"{module}.{head}")
            return members is not None and len(rest) == 2 and rest[1] in members
        if head in self.imports[module]:
            src, name = self.imports[module][head]
            target = src.split(".") + ([name] if name else [])
            return self.resolve(target + rest[1:], depth + 1)
        return False

    def resolve_short(self, token: str, scope: str | None = None) -> bool | None:
        """``token`` resolved as written in a page or a docstring: absolute
        (``bimanual.…``), relative to the module ``scope`` (``.kernel.factor``, a name of
        that module), or starting at a module or class of the package (``lq.lq_solve``,
        ``RallyConfig.estimate``). None when the token does not point into the package."""
        parts = token.split(".")
        if token.startswith("."):
            node = scope or ""
            while node:  # the nearest enclosing package that has it
                if self.resolve(node.split(".") + token.lstrip(".").split(".")):
                    return True
                node = node.rpartition(".")[0]
            return False
        if parts[0] == "bimanual":
            return self.resolve(parts)
        if scope is not None and self.resolve(scope.split(".") + parts):
            return True
        head = parts[0]
        if head not in self.basenames and head not in self.classes:
            if head.startswith("_") and len(parts) == 1:  # a private name: defined somewhere
                return any(head in d for d in self.defs.values()) or any(
                    head in m for m in self.members.values())
            return None
        candidates = [m for m in self.defs if m.rsplit(".", 1)[-1] == head]
        if head in self.classes:
            candidates.append(self.classes[head])
        return any(self.resolve(c.split(".") + parts[1:]) for c in candidates)


@pytest.fixture(scope="module")
def package() -> Package:
    return Package(SRC)


def stale_doc_names(package: Package, text: str) -> list[str]:
    """The backticked code names of a Markdown ``text`` that do not resolve."""
    out = []
    for tok in TOKEN.findall(text):
        if tok.rsplit(".", 1)[-1].lower() in FILE_SUFFIXES and "." in tok:
            continue
        if package.resolve_short(tok) is False:
            out.append(tok)
    return out


def stale_roles(package: Package, module: str, text: str) -> list[str]:
    """The role targets of a docstring ``text`` of ``module`` that point into the package
    but do not resolve."""
    out = []
    for target in ROLE.findall(text):
        target = target.strip()
        if target.split(".")[0] in {"numpy", "np", "scipy", "numba", "pandas", "pyarrow",
                                    "gymnasium", "dask", "matplotlib", "dataclasses",
                                    "warnings", "typing", "collections", "pathlib", "casadi"}:
            continue
        if package.resolve_short(target, scope=module) is False:
            out.append(target)
    return out


def test_the_resolver_tells_live_names_from_dead_ones(package):
    # the names the rebuilt method removed are reported; the ones it has are not
    page = ("`bimanual.attention.method._estimate`, `method._assemble`, "
            "`bimanual.attention._kernel.error_terms`, `_solve_constrained`, "
            "`bimanual.attention.kernel.factor`, `method._solve_range`, `lq.riccati_factor`, "
            "`RallyConfig.workspace_limit`, `bimanual.solve_tracking`, `_newton`, "
            "`reading.estimate`, `q_p`, `examples/task.json`, `claims.json`")
    assert stale_doc_names(package, page) == [
        "bimanual.attention.method._estimate", "method._assemble",
        "bimanual.attention._kernel.error_terms", "_solve_constrained"]
    doc = (":func:`.kernel.factor`, :data:`._codes.RICCATI_THRESHOLD`, :func:`objective`, "
           ":func:`bimanual.attention._kernel.error_terms`, :func:`numpy.linalg.solve`, "
           ":func:`_estimate`")
    assert stale_roles(package, "bimanual.attention.method", doc) == [
        "bimanual.attention._kernel.error_terms", "_estimate"]


def test_every_name_the_docs_cite_exists(package):
    stale = []
    for md in sorted(DOCS.rglob("*.md")):
        for number, line in enumerate(md.read_text(encoding="utf-8").splitlines(), 1):
            stale += [f"{md.relative_to(ROOT)}:{number}: {tok}"
                      for tok in stale_doc_names(package, line)]
    assert not stale, "names that no longer exist:\n" + "\n".join(stale)


def test_every_docstring_role_into_the_package_resolves(package):
    stale = []
    for module, docs in package.docstrings.items():
        for doc in docs:
            stale += [f"{module}: {t}" for t in stale_roles(package, module, doc)]
    assert not stale, "roles naming nothing:\n" + "\n".join(stale)
