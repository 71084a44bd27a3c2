"""MkDocs hooks of the site (``hooks:`` in ``mkdocs.yml``): mathematics as MathML.

``pymdownx.arithmatex`` (generic mode) leaves every formula of a page — the ``$$`` blocks and
``$...$`` of the API reference, written there by ``docs/_ext/sphinx_markup.py`` from the
docstrings' ``.. math::`` and ``:math:``, and any in the hand-written pages — as
``<span class="arithmatex">\\(...\\)</span>`` or ``<div class="arithmatex">\\[...\\]</div>``.
This hook converts each one to MathML (``latex2mathml``) when the page is built, so the
pages need no JavaScript and no network to show their mathematics: every current browser
renders MathML Core. The TeX source stays in the element's ``<annotation>`` (copy and
paste gives the TeX back). A formula that cannot be converted fails the build, naming it.
"""

from __future__ import annotations

import html
import re
import xml.etree.ElementTree as ET
from typing import Any

from latex2mathml.converter import convert

MATHML = "http://www.w3.org/1998/Math/MathML"
ET.register_namespace("", MATHML)
#: operators whose subscript goes under them in a display formula (``\min_{q \ge 0}``)
LIMITS = {"min", "max", "sup", "inf", "lim", "arg min", "arg max"}


def _bold(text: str) -> str:
    """``text`` in Unicode's mathematical bold letters and digits. MathML Core (what
    Chromium renders) ignores ``mathvariant="bold"``; the bold code points are its way."""
    out = []
    for ch in text:
        if "A" <= ch <= "Z":
            out.append(chr(0x1D400 + ord(ch) - ord("A")))
        elif "a" <= ch <= "z":
            out.append(chr(0x1D41A + ord(ch) - ord("a")))
        elif "0" <= ch <= "9":
            out.append(chr(0x1D7CE + ord(ch) - ord("0")))
        else:
            out.append(ch)
    return "".join(out)


def _core(mathml: str, display: str) -> str:
    """latex2mathml's output made to render in MathML Core: bold as bold code points, bars
    as fences (no relation spacing), and in display formulas the subscript of
    ``min``/``max`` under the operator."""
    root = ET.fromstring(mathml)
    for el in root.iter():
        tag = el.tag.rpartition("}")[2]
        if el.get("mathvariant") == "bold" and el.text:
            el.text = _bold(el.text)
            del el.attrib["mathvariant"]
        if tag == "mo" and (el.text or "").strip() in ("|", "\u2016"):
            el.set("lspace", "0")  # a bar is a fence here (|E| <= eps), not a relation
            el.set("rspace", "0")
        if display == "block" and tag == "msub" and len(el) and (
                el[0].tag.rpartition("}")[2] == "mo" and (el[0].text or "").strip() in LIMITS):
            el.tag = f"{{{MATHML}}}munder"
    return ET.tostring(root, encoding="unicode")

INLINE_RE = re.compile(r'<span class="arithmatex">\\\((?P<tex>.*?)\\\)</span>', re.DOTALL)
BLOCK_RE = re.compile(r'<div class="arithmatex">\\\[(?P<tex>.*?)\\\]</div>', re.DOTALL)


def to_mathml(tex: str, display: str) -> str:
    """One formula (TeX as arithmatex escaped it) as a ``<math>`` element."""
    source = html.unescape(tex).strip()
    try:
        mathml = _core(convert(source, display=display), display)
    except Exception as exc:  # latex2mathml raises several types; the page must name it
        raise ValueError(f"cannot convert the formula {source!r} to MathML: {exc}") from exc
    # keep the TeX as the formula's annotation (MathML's semantics element)
    inner = re.sub(r"^<math[^>]*>|</math>$", "", mathml)
    head = mathml[: mathml.index(">") + 1]
    return (f"{head}<semantics><mrow>{inner}</mrow>"
            f'<annotation encoding="application/x-tex">{html.escape(source)}</annotation>'
            "</semantics></math>")


def on_page_content(html_text: str, page: Any, **kwargs: Any) -> str:
    def block(m: re.Match) -> str:
        return f'<div class="math-display">{to_mathml(m["tex"], "block")}</div>'

    def inline(m: re.Match) -> str:
        return to_mathml(m["tex"], "inline")

    try:
        return INLINE_RE.sub(inline, BLOCK_RE.sub(block, html_text))
    except ValueError as exc:
        raise ValueError(f"{page.file.src_path}: {exc}") from exc
