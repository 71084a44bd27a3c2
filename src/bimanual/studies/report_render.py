"""Rendering of the reproduction report (``REPORT.md`` and ``report.html``).

The Markdown is rendered with markdown-it-py (CommonMark with GitHub tables, so column
alignment such as ``---:`` is kept and a ``|`` escaped as ``\\|`` stays inside its cell);
raw HTML inside the Markdown is not passed through. The HTML page comes from the Jinja2
template ``bimanual/studies/templates/report.html.j2`` with autoescaping on, so text from the claims
is always escaped. Figures are embedded as ``data:`` URIs, so ``report.html`` needs nothing
but the animations beside it (linked by relative path, and only when they exist).
"""

from __future__ import annotations

import base64
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Figure", "md_cell", "markdown_to_html", "render_report_html", "verdict"]

_MD_SPECIAL = re.compile(r"([\\|*\[\]<>])")
#: the report section that stands behind a claim whose "figure" is a table file
SECTION_OF = {"table2.md": "table-ii", "robustness.md": "robustness-to-initial-conditions"}


@dataclass(frozen=True)
class Figure:
    """One figure of the report: its file (relative to the output folder) and caption.

    ``number`` is the figure's number ("Fig. N: ..."), the same in the PNG's title, the
    Markdown and the HTML page.
    """

    file: str
    number: int
    title: str

    @property
    def caption(self) -> str:
        return f"Fig. {self.number}: {self.title}"

    @property
    def id(self) -> str:
        return f"fig-{self.number}"


def md_cell(text: object) -> str:
    """Escape ``text`` for a Markdown table cell (``|``, ``*``, brackets, ``<``, ``\\``)."""
    return _MD_SPECIAL.sub(r"\\\1", " ".join(str(text).split()))


def _parser():
    from markdown_it import MarkdownIt

    return MarkdownIt("commonmark", {"html": False, "typographer": False}).enable("table")


def markdown_to_html(text: str) -> str:
    """Render Markdown (CommonMark + tables) to an HTML fragment; raw HTML is escaped."""
    return _parser().render(text)


def verdict(held: object) -> tuple[str, str]:
    """``(label, css class)`` of a claim's verdict: held / not held / undecided (``None``)."""
    if held is None or held == "undecided":
        return "undecided", "undecided"
    if held is True or held == "held":
        return "held", "held"
    return "not held", "not-held"


def _slug(title: str, seen: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-") or "section"
    slug, k = base, 2
    while slug in seen:
        slug, k = f"{base}-{k}", k + 1
    seen.add(slug)
    return slug


def _sections(markdown_lines: Sequence[str]) -> list[dict]:
    """Split Markdown at its ``## `` headings into sections with an id for the contents."""
    from markupsafe import Markup

    chunks: list[tuple[str, list[str]]] = []
    for line in markdown_lines:
        if line.startswith("## ") or not chunks:
            chunks.append((line[3:].strip() if line.startswith("## ") else "", []))
        chunks[-1][1].append(line)
    seen: set[str] = {"claims", "figures", "animations"}
    out = []
    for title, lines in chunks:
        body = "\n".join(lines).strip()
        if not body:
            continue
        out.append({"id": _slug(title, seen), "title": title or "notes",
                    "html": Markup(markdown_to_html(body))})
    return out


def _data_uri(path: Path) -> str:
    mime = {".png": "image/png", ".gif": "image/gif", ".svg": "image/svg+xml"}.get(
        path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode()}"


def render_report_html(out: Path, claims: Sequence, figures: Sequence[Figure],
                       markdown_lines: Sequence[str], animations: Sequence[str] = (),
                       title: str = "bimanual: reproduction report",
                       general: Mapping[str, str] | None = None,
                       label: str = "shipped") -> str:
    """The HTML page of the report.

    Parameters
    ----------
    out : Path
        Output folder; figure files are read from it and embedded.
    claims : sequence of :class:`bimanual.studies.claims.Claim`
        Shown in the claims table (text autoescaped): one row per claim with its verdict,
        how general it is (``general[claim.key]``, text) and the figure behind it; the
        evidence is in the sections.
    figures : sequence of :class:`Figure`
        Embedded in order; a missing file is left out.
    markdown_lines : sequence of str
        The report's other sections in Markdown (``## `` headings start a section).
    animations : sequence of str
        GIF files relative to ``out`` to show and link (only those that exist are used).
    general : mapping, optional
        The "how general" text of each claim, by key.
    label : str
        The name of the scenario set the verdicts are for.
    """
    from jinja2 import Environment, PackageLoader, select_autoescape

    env = Environment(loader=PackageLoader("bimanual.studies", "templates"),
                      autoescape=select_autoescape(["html", "j2"], default=True),
                      trim_blocks=False, lstrip_blocks=False)
    by_file = {f.file: f for f in figures}
    sections = _sections(markdown_lines)
    ids = {sec["id"]: sec["title"] for sec in sections}
    rows = []
    for c in claims:
        word, css = verdict(c.held)
        fig = by_file.get(c.figure)
        section = SECTION_OF.get(c.figure)
        if fig is not None:
            target, link = fig.id, f"Fig. {fig.number}"
        elif section in ids:  # a table stands behind the claim: link its section
            target, link = section, ids[section]
        else:
            target, link = "", ""
        rows.append({"text": c.text, "section": c.section, "verdict": word, "css": css,
                     "evidence": c.evidence, "figure": c.figure,
                     "general": (general or {}).get(c.key, "not computed"),
                     "figure_id": target, "figure_label": link,
                     "figure_file": c.figure if (c.figure and not target
                                                 and (out / c.figure).is_file()) else ""})
    figs = [{"id": f.id, "caption": f.caption, "file": f.file, "src": _data_uri(out / f.file)}
            for f in figures if (out / f.file).is_file()]
    anims = [{"file": a, "name": Path(a).stem} for a in animations if (out / a).is_file()]
    held = sum(verdict(c.held)[0] == "held" for c in claims)
    return env.get_template("report.html.j2").render(
        title=title, held=held, claims=rows, sections=sections, label=label,
        figures=figs, animations=anims,
        animations_note="Not written in this run (--no-animations); run bimanual reproduce "
                        "without it to get one GIF per scenario in animations/.")
