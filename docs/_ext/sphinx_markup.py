"""A griffe extension that turns the docstrings' Sphinx markup into the site's Markdown.

The docstrings in ``src/`` are written for Sphinx and numpydoc (cross-reference roles such as
``:func:`solve_tracking```, ``.. math::`` directives, ``:math:`` roles). mkdocstrings renders
Markdown, so without this they would reach the page as literal text. The docstrings
themselves are left as they are (they read well in ``help()`` and in an editor); this
rewrites the copy griffe hands to mkdocstrings, once the whole package is loaded:

* a role ``:func:`name```, ``:class:``, ``:data:``, ``:mod:``, ``:meth:``, ``:attr:``,
  ``:obj:``, ``:exc:`` (also ``~a.b.name``, ``.relative.name``, ``title <target>`` and
  ``!name``) becomes an autorefs cross-reference to the object's canonical path, resolved
  as Python would in the docstring's scope (then as an absolute path, then as a unique
  suffix of a path in the package). autorefs links it where the object is rendered on the
  site and leaves it as code where it is not (a private helper, another package);
* ``.. math:: ...`` with its indented continuation becomes a ``$$ ... $$`` display block,
  and ``:math:`x``` becomes ``$x$``: ``pymdownx.arithmatex`` keeps both away from Markdown,
  and ``docs/_ext/hooks.py`` turns them into MathML when the page is written.

Loaded by ``mkdocs.yml`` (``plugins.mkdocstrings.handlers.python.options.extensions``).
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE_RE = re.compile(r":(?:py:)?(?P<role>func|class|data|mod|meth|attr|obj|exc|const):"
                     r"`(?P<body>[^`]+)`")
MATH_ROLE_RE = re.compile(r":math:`(?P<tex>[^`]+)`")
MATH_DIRECTIVE_RE = re.compile(r"^(?P<indent>[ \t]*)\.\. math::[ \t]*(?P<first>.*)$")


def math_blocks(text: str) -> str:
    """``.. math::`` directives (with their indented continuation) as ``$$`` blocks."""
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        m = MATH_DIRECTIVE_RE.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        indent = m["indent"]
        body = [m["first"].strip()] if m["first"].strip() else []
        i += 1
        while i < len(lines):
            line = lines[i]
            if line.strip() and len(line) - len(line.lstrip()) <= len(indent):
                break  # back at the directive's indentation: the block has ended
            body.append(line.strip())
            i += 1
        while body and not body[-1]:
            body.pop()
        if out and out[-1].strip():
            out.append("")
        # one formula per directive; blank lines inside it would end arithmatex's block
        out += [f"{indent}$$", *(f"{indent}{b}" for b in body if b), f"{indent}$$"]
        if i < len(lines) and lines[i].strip():
            out.append("")
    return "\n".join(out)


def math_roles(text: str) -> str:
    return MATH_ROLE_RE.sub(lambda m: f"${m['tex'].strip()}$", text)


class _Resolver:
    """Full canonical paths for role targets, in the scope of one docstring's object."""

    def __init__(self, collection: griffe.ModulesCollection) -> None:
        self.collection = collection
        self._paths: list[str] | None = None

    def _lookup(self, path: str) -> griffe.Object | griffe.Alias | None:
        try:
            return self.collection[path]
        except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
            return None

    def _canonical(self, path: str) -> str | None:
        obj = self._lookup(path)
        if obj is None:
            return None
        try:
            return obj.final_target.path if obj.is_alias else obj.path
        except (griffe.AliasResolutionError, griffe.CyclicAliasError):
            return obj.target_path if obj.is_alias else obj.path

    def _all_paths(self) -> list[str]:
        if self._paths is None:
            paths: list[str] = []

            def walk(obj: griffe.Object) -> None:
                for member in obj.members.values():
                    if member.is_alias:
                        continue
                    paths.append(member.path)
                    walk(member)

            for module in self.collection.members.values():
                paths.append(module.path)
                walk(module)
            self._paths = paths
        return self._paths

    def resolve(self, target: str, scope: griffe.Object) -> str | None:
        if target.startswith("."):  # relative: the nearest enclosing module that has it
            node: griffe.Object | None = scope if scope.is_module else scope.module
            while node is not None:
                found = self._canonical(node.path + target)
                if found:
                    return found
                node = node.parent
            target = target.lstrip(".")
        head, _, rest = target.partition(".")
        try:
            base = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError, KeyError):
            base = None
        if base is not None:
            found = self._canonical(f"{base}.{rest}" if rest else base)
            if found:
                return found
        found = self._canonical(target)
        if found:
            return found
        hits = [p for p in self._all_paths() if p.endswith("." + target)]
        if len(hits) == 1:
            return self._canonical(hits[0])
        return None


#: numpydoc sections whose items start with ``name : type`` (or a type alone) on a line of
#: the section's own indentation
ITEM_SECTIONS = {"parameters", "other parameters", "returns", "yields", "receives", "raises",
                 "warns", "warnings", "attributes", "methods"}


def _title(body: str) -> str:
    """What a role shows: its explicit title, or its target (the last part with ``~``)."""
    explicit = re.fullmatch(r"(?P<title>.+?)\s*<(?P<target>[^<>]+)>", body.strip())
    if explicit:
        return explicit["title"]
    target = body.strip().lstrip("!")
    return target.lstrip("~").rsplit(".", 1)[-1] if target.startswith("~") else target.lstrip(".")


def plain_item_types(text: str) -> str:
    """Roles on the item lines of numpydoc sections (``claims : sequence of :class:`Claim```)
    as their plain titles: mkdocstrings shows an item's type as code, where a link cannot
    go."""
    lines = text.split("\n")
    section_indent: int | None = None
    for i, line in enumerate(lines):
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line.strip().lower() in ITEM_SECTIONS and re.fullmatch(r"\s*-{3,}\s*", nxt):
            section_indent = len(line) - len(line.lstrip())
            continue
        if re.fullmatch(r"\s*-{3,}\s*", line):
            continue
        if line.strip() and nxt.strip() and re.fullmatch(r"\s*-{3,}\s*", nxt):
            section_indent = None  # another section begins
            continue
        if (section_indent is not None and line.strip()
                and len(line) - len(line.lstrip()) == section_indent):
            lines[i] = ROLE_RE.sub(lambda m: _title(m["body"]), line)
    return "\n".join(lines)


def cross_references(text: str, scope: griffe.Object, resolver: _Resolver) -> str:
    def replace(m: re.Match) -> str:
        body = m["body"].strip()
        explicit = re.fullmatch(r"(?P<title>.+?)\s*<(?P<target>[^<>]+)>", body)
        if explicit:
            title, target = explicit["title"], explicit["target"].strip()
        else:
            target = body
            title = None
        no_link = target.startswith("!")
        target = target.lstrip("!")
        short = target.startswith("~")
        target = target.lstrip("~")
        if title is None:
            title = target.rsplit(".", 1)[-1] if short else target.lstrip(".")
        code = f"`{title}`" if not explicit else title
        if no_link:
            return code
        path = resolver.resolve(target, scope)
        if path is None:
            return code
        return f'<autoref identifier="{html.escape(path)}" optional>{code}</autoref>'

    return ROLE_RE.sub(replace, text)


def convert(text: str, scope: griffe.Object, resolver: _Resolver) -> str:
    """The whole conversion of one docstring."""
    return cross_references(plain_item_types(math_roles(math_blocks(text))), scope, resolver)


class SphinxMarkup(griffe.Extension):
    """Rewrite every docstring of a loaded package (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader,
                   **kwargs: Any) -> None:
        resolver = _Resolver(loader.modules_collection)

        def walk(obj: griffe.Object) -> None:
            if obj.docstring is not None and obj.docstring.value:
                obj.docstring.value = convert(obj.docstring.value, obj, resolver)
            for member in obj.members.values():
                if not member.is_alias:
                    walk(member)

        walk(pkg)
