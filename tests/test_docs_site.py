"""The documentation site's build code (``docs/_ext``): the docstrings' Sphinx markup becomes
links and formulas, formulas become MathML that MathML Core renders, and the site check
catches what would reach the reader raw. (``mkdocs build --strict`` in ``.ci/run`` builds
the whole site; these check the converters on the package's own docstrings, quickly.)"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

griffe = pytest.importorskip("griffe", reason="the docs extra is not installed")
pytest.importorskip("latex2mathml", reason="the docs extra is not installed")

EXT = Path(__file__).resolve().parents[1] / "docs" / "_ext"
SRC = Path(__file__).resolve().parents[1] / "src"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_ext_{name}", EXT / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def markup():
    return _load("sphinx_markup")


@pytest.fixture(scope="module")
def package(markup):
    loader = griffe.GriffeLoader(search_paths=[str(SRC)], docstring_parser="numpy",
                                 extensions=griffe.load_extensions(markup.SphinxMarkup()))
    return loader.load("bimanual"), loader


def _docstrings(obj):
    if obj.docstring is not None:
        yield obj.path, obj.docstring.value
    for member in obj.members.values():
        if not member.is_alias:
            yield from _docstrings(member)


def test_no_role_or_directive_is_left(package):
    pkg, _ = package
    texts = dict(_docstrings(pkg))
    assert len(texts) > 300
    for path, text in texts.items():
        assert ".. math::" not in text, path
        assert not re.search(r":(func|class|data|mod|meth|attr|math):`", text), path


def test_math_directive_becomes_a_display_block(package):
    pkg, loader = package
    doc = loader.modules_collection["bimanual.attention.problems.solve_tracking"].docstring.value
    block = doc.split("$$")[1]
    assert r"\min_{\mathbf q_p \ge 0}" in block and r"\text{s.t.}" in block
    assert "Returns\n-------" in doc  # the numpydoc sections are left as they were


def test_roles_resolve_to_canonical_paths(markup, package):
    pkg, loader = package
    resolver = markup._Resolver(loader.modules_collection)
    scope = loader.modules_collection["bimanual.attention.batch"]
    # a name imported into the module, a relative path, an absolute path through an alias
    assert resolver.resolve("Status", scope) == "bimanual.results.status.Status"
    assert resolver.resolve(".solver", scope) == "bimanual.attention.solver"
    assert (resolver.resolve("bimanual.solve_tracking", scope)
            == "bimanual.attention.problems.solve_tracking")
    assert resolver.resolve("numpy.linalg.solve", scope) is None  # not ours: plain code
    text = markup.cross_references("see :func:`~bimanual.solve_tracking` and :class:`!Foo`",
                                   scope, resolver)
    assert ('<autoref identifier="bimanual.attention.problems.solve_tracking" optional>'
            "`solve_tracking`</autoref>") in text
    assert text.endswith("and `Foo`")


def test_item_types_stay_plain(markup):
    doc = ("Run.\n\nParameters\n----------\nclaims : sequence of :class:`~a.Claim`\n"
           "    Each :class:`~a.Claim` is checked.\n\nNotes\n-----\n:func:`f` too.")
    out = markup.plain_item_types(doc)
    assert "claims : sequence of Claim\n" in out  # the type column shows code, not links
    assert "    Each :class:`~a.Claim` is checked." in out  # the description keeps its link
    assert out.endswith(":func:`f` too.")


def test_mathml_is_mathml_core():
    hooks = _load("hooks")
    out = hooks.to_mathml(r"\min_{\mathbf q \ge 0} \mathbf q^\top \mathbf q + |E|", "block")
    assert out.startswith("<math") and 'display="block"' in out
    assert "<munder>" in out and "mathvariant" not in out  # limits under min; bold letters
    assert "\U0001d42a" in out  # MATHEMATICAL BOLD SMALL Q
    assert 'encoding="application/x-tex"' in out  # the TeX kept as the annotation
    html = ('<p><span class="arithmatex">\\(x_1\\)</span></p>'
            '<div class="arithmatex">\\[a &lt; b\\]</div>')
    page = type("Page", (), {"file": type("File", (), {"src_path": "x.md"})()})()
    done = hooks.on_page_content(html, page)
    assert "arithmatex" not in done and done.count("<math") == 2 and "&lt;" in done


def test_site_check_catches_raw_markup(tmp_path, capsys):
    check = _load("check_site")
    (tmp_path / "reference").mkdir()
    (tmp_path / "reference" / "index.html").write_text(
        '<p>x <math display="block"></math> '
        '<a class="autorefs autorefs-internal" href="#a">a</a></p>')
    assert check.main([str(tmp_path)]) == 0
    (tmp_path / "page.html").write_text("<p>Call :func:`solve` here.</p>\n.. math:: x")
    assert check.main([str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "page.html:1: raw ':func:`'" in out and "2 problems" in out
