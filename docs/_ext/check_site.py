"""Check a built site for markup that reached the reader raw.

    python docs/_ext/check_site.py SITE_DIR

Fails (exit 1, one line per finding and a count) when any page or the search index holds a
Sphinx cross-reference role (``:func:``, ``:class:``, ``:data:``, ``:mod:``, ``:meth:``,
``:attr:``, ``:obj:``, ``:exc:``, ``:math:``), a ``.. math::`` directive, a formula that
arithmatex marked but the MathML hook did not convert, or a cross-reference shown as
escaped text; and when the API reference has no
formula or no cross-reference link at all (the converters did not run). Prints how many
formulas and links the site has, and how many cross-references stayed plain code because
their target is not on the site (a private helper, another package).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

RAW = [re.compile(r":(?:py:)?(?:func|class|data|mod|meth|attr|obj|exc|math):`"),
       re.compile(r"\.\. math::"),
       re.compile(r'class="arithmatex"'),
       re.compile(r"&lt;/?autoref")]


def check(site: Path) -> tuple[list[str], dict[str, int]]:
    findings: list[str] = []
    counts = {"formulas": 0, "links": 0, "unlinked": 0}
    files = sorted(site.rglob("*.html")) + sorted(site.rglob("search_index.json"))
    if not files:
        return [f"{site}: no pages (is this a built site?)"], counts
    for path in files:
        text = path.read_text(encoding="utf-8", errors="replace")
        for pattern in RAW:
            for m in pattern.finditer(text):
                line = text.count("\n", 0, m.start()) + 1
                snippet = text[max(0, m.start() - 40):m.end() + 40].replace("\n", " ")
                findings.append(f"{path.relative_to(site)}:{line}: raw {m.group(0)!r}: "
                                f"...{snippet}...")
        if "reference" in path.parts and path.suffix == ".html":
            counts["formulas"] += text.count("<math ")
            counts["links"] += len(re.findall(r'<a class="autorefs autorefs-internal"', text))
            counts["unlinked"] += len(re.findall(r'<span title="[\w.]+"><code>', text))
    if counts["formulas"] == 0:
        findings.append("the API reference has no formula: the math conversion did not run")
    if counts["links"] == 0:
        findings.append("the API reference has no cross-reference link: the role conversion "
                        "did not run")
    return findings, counts


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not Path(args[0]).is_dir():
        print("usage: python docs/_ext/check_site.py SITE_DIR (a built site)", file=sys.stderr)
        return 2
    findings, counts = check(Path(args[0]))
    for f in findings:
        print(f)
    print(f"check_site: {len(findings)} problems; API reference: {counts['formulas']} "
          f"formulas, {counts['links']} cross-reference links, {counts['unlinked']} "
          "references left as code (target not on the site)")
    return 1 if findings else 0


if __name__ == "__main__":
    raise SystemExit(main())
