"""The reproduction report: Markdown via markdown-it-py, HTML via Jinja2 (autoescaped),
self-contained and well-formed."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure as MplFigure

from bimanual.studies.claims import Claim
from bimanual.studies.report_render import Figure, markdown_to_html, md_cell, render_report_html

VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source",
        "track", "wbr"}


class StrictChecker(HTMLParser):
    """Every non-void element closed in order; collects the URLs the page refers to."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.urls: list[tuple[str, str]] = []
        self.ids: set[str] = set()
        self.doctype = False

    def handle_decl(self, decl: str) -> None:
        self.doctype |= decl.lower() == "doctype html"

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            if a["id"] in self.ids:
                self.errors.append(f"duplicate id {a['id']}")
            self.ids.add(a["id"])
        for key in ("src", "href"):
            if key in a:
                self.urls.append((tag, a[key]))
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.stack.pop()

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
            return
        self.stack.pop()


def check_self_contained(path: Path) -> StrictChecker:
    """Parse ``path`` strictly; every URL is a data: URI, an in-page anchor or an existing
    relative file (no http(s), no absolute paths)."""
    p = StrictChecker()
    p.feed(path.read_text(encoding="utf-8"))
    p.close()
    assert p.doctype, "no <!doctype html>"
    assert not p.errors, p.errors
    assert not p.stack, f"unclosed elements: {p.stack}"
    for tag, url in p.urls:
        if url.startswith("data:"):
            assert re.match(r"data:image/(png|gif|svg\+xml);base64,[A-Za-z0-9+/=]+$", url)
        elif url.startswith("#"):
            assert url[1:] in p.ids, f"anchor {url} has no target"
        else:
            assert not re.match(r"^[a-z]+:|^/", url), f"external or absolute URL: {url}"
            assert (path.parent / url).is_file(), f"<{tag}> refers to missing file {url}"
    return p


def _png(path: Path) -> None:
    fig = MplFigure(figsize=(2, 1))
    fig.subplots().plot(np.arange(3))
    fig.savefig(path, dpi=30)


def test_md_cell_keeps_pipes_and_alignment():
    text = "\n".join(["| claim | value |", "|---|---:|",
                      f"| {md_cell('|E| <= eps and a*b [x]')} | 1.5 |"])
    html = markdown_to_html(text)
    assert html.count("<td") == 2  # the | of |E| did not split the row
    assert "|E| &lt;= eps and a*b [x]" in html
    assert 'style="text-align:right"' in html


def test_raw_html_in_markdown_is_escaped():
    html = markdown_to_html("a <script>alert(1)</script> b")
    assert "<script>" not in html and "&lt;script&gt;" in html


def test_rendered_page_is_self_contained_and_escaped(tmp_path):
    _png(tmp_path / "fig4_x.png")
    (tmp_path / "animations").mkdir()
    _png(tmp_path / "animations" / "strong.gif")  # any file: only linked, never parsed
    claims = [Claim("k1", "V-B", "Attention <b>at</b> the end & |E| small.", True,
                    "share 0.9", "fig4_x.png"),
              Claim("k2", "V-C", "Another claim.", False, "ratio 0.5", "")]
    md = ["## Table II", "", "| a | b |", "|---|---:|", "| x | 1 |", "",
          "## Notes", "", "Some `code` and **bold**."]
    html = render_report_html(tmp_path, claims, [Figure("fig4_x.png", 4, "A figure")], md,
                              ["animations/strong.gif", "animations/missing.gif"])
    out = tmp_path / "report.html"
    out.write_text(html)
    p = check_self_contained(out)
    assert "Attention &lt;b&gt;at&lt;/b&gt; the end &amp; |E| small." in html  # autoescaped
    assert "Fig. 4: A figure" in html
    assert ("a", "animations/strong.gif") in p.urls
    assert not any("missing.gif" in u for _, u in p.urls)
    assert 'class="held"' in html and 'class="not-held"' in html
    assert 'style="text-align:right"' in html


def _wide_page(tmp_path: Path) -> Path:
    """A page with the report's structure: 16 claims with long text and evidence, a wide
    section table (the report's widest are 10 columns) and a figure."""
    _png(tmp_path / "fig6_x.png")
    claims = [Claim(f"claim-{i}", "V-C b), Table II", "Without coordination attention and "
                    "paddle movement diverge and the task eventually fails " * 2, i % 3 == 0,
                    "attention per hit grows at 1.429 per return map " * 4,
                    "table2.md" if i % 2 else "fig6_x.png") for i in range(16)]
    md = ["## Table II", "", "| " + " | ".join(f"column {k} header" for k in range(10)) + " |",
          "|" + "---:|" * 10, "| " + " | ".join("12345.678 (0.123)" for _ in range(10)) + " |"]
    general = {c.key: "2 of 3 (held, not held, held)" for c in claims}
    html = render_report_html(tmp_path, claims, [Figure("fig6_x.png", 6, "A figure")], md,
                              general=general, label="calibrated (shipped)")
    out = tmp_path / "report.html"
    out.write_text(html)
    return out


def test_claims_table_is_one_line_per_claim_with_how_general(tmp_path):
    """The top table: claim, verdict, how general, the figure (a table's claims link to its
    section); each cell labelled for the narrow layout; the thresholds' module named as it
    is imported."""
    out = _wide_page(tmp_path)
    html = out.read_text()
    check_self_contained(out)
    head = html[html.index('<table class="claims">'):]
    head = head[:head.index("</thead>")]
    assert re.findall(r"<th>(.*?)</th>", head) == ["#", "claim", "verdict", "how general",
                                                  "figure"]
    assert html.count('data-label="how general">2 of 3 (held, not held, held)<') == 16
    assert 'href="#table-ii">Table II</a>' in html and 'href="#fig-6">Fig. 6</a>' in html
    assert "<code>bimanual.studies.claims</code>" in html and "bimanual.claims<" not in html
    assert "@media (max-width: 640px)" in html


def _chromium() -> str | None:
    import shutil

    return next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser",
                                                         "google-chrome")) if p), None)


def _measure_in_chromium(url: str, width: int, expression: str, height: int = 900):
    """Evaluate ``expression`` in headless Chromium with the page ``url`` laid out on a
    ``width`` px screen (a phone's below 800 px), over the DevTools protocol on a pipe (fd 3
    in, fd 4 out): ``--window-size`` cannot go below 500 px in headless mode, device
    emulation can."""
    import json as _json
    import os
    import subprocess
    import time

    r_in, w_in = os.pipe()
    r_out, w_out = os.pipe()

    def fds() -> None:  # the child's fd 3 reads our commands, fd 4 writes the answers
        a, b = os.dup2(r_in, 100), os.dup2(w_out, 101)
        os.dup2(a, 3)
        os.dup2(b, 4)

    proc = subprocess.Popen([_chromium(), "--headless", "--no-sandbox", "--disable-gpu",
                             "--disable-background-networking", "--remote-debugging-pipe",
                             "about:blank"], close_fds=False, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=fds)
    os.close(r_in)
    os.close(w_out)
    send, recv = os.fdopen(w_in, "wb"), os.fdopen(r_out, "rb")
    state = {"id": 0, "buf": b""}

    def call(method: str, session: str | None = None, **params):
        state["id"] += 1
        msg = {"id": state["id"], "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        send.write(_json.dumps(msg).encode() + b"\0")
        send.flush()
        while True:
            while b"\0" not in state["buf"]:
                chunk = recv.read1(1 << 20)
                assert chunk, "Chromium closed the DevTools pipe"
                state["buf"] += chunk
            raw, state["buf"] = state["buf"].split(b"\0", 1)
            answer = _json.loads(raw)
            if answer.get("id") == state["id"]:
                assert "error" not in answer, answer["error"]
                return answer["result"]

    try:
        target = call("Target.createTarget", url="about:blank")["targetId"]
        sid = call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        call("Emulation.setDeviceMetricsOverride", sid, width=width, height=height,
             deviceScaleFactor=1, mobile=width < 800)
        call("Page.navigate", sid, url=url)
        for _ in range(200):
            ready = call("Runtime.evaluate", sid, expression="document.readyState",
                         returnByValue=True)["result"]["value"]
            if ready == "complete":
                break
            time.sleep(0.05)
        return call("Runtime.evaluate", sid, expression=expression,
                    returnByValue=True)["result"]["value"]
    finally:
        try:
            call("Browser.close")
        except (AssertionError, OSError):
            proc.kill()
        proc.wait(timeout=60)


@pytest.mark.skipif(_chromium() is None, reason="no headless Chromium installed")
@pytest.mark.parametrize("width", [390, 1400])
def test_page_fits_the_screen_in_chromium(tmp_path, width):
    """Laid out by headless Chromium on a phone's 390 px and a desktop's 1400 px screen: the
    page is no wider than the screen (wide section tables scroll inside their own box), the
    claims table fits in it, and on the phone each claim is a block, not a table row."""
    page = _wide_page(tmp_path)
    inner, scroll, right, display = _measure_in_chromium(
        page.as_uri(), width,
        "[window.innerWidth, document.documentElement.scrollWidth, Math.ceil(document."
        "querySelector('table.claims').getBoundingClientRect().right), getComputedStyle("
        "document.querySelector('table.claims tbody tr')).display]")
    assert inner == width
    assert scroll <= width, f"page {scroll} px wide on a {width} px screen"
    assert right <= width, f"claims table ends at {right} px on a {width} px screen"
    assert display == ("block" if width < 640 else "table-row")


def test_checker_rejects_external_and_broken(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text('<!doctype html><html><body><img src="https://example.org/x.png">'
                   "</body></html>")
    with pytest.raises(AssertionError):
        check_self_contained(bad)
    bad.write_text("<!doctype html><html><body><p><b>x</p></b></body></html>")
    with pytest.raises(AssertionError):
        check_self_contained(bad)


# ---------------------------------------------------------------- the real report


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    """``reproduce`` without the robustness study; animations replaced by a tiny GIF writer
    (the real animation is tested in test_rally_plots.py), so the GIF links are exercised."""
    from PIL import Image

    import bimanual.figures.animation as animation
    from bimanual.studies.reproduce import reproduce

    def tiny_gif(result, path, **kw):
        Image.new("P", (8, 8)).save(path, format="GIF")
        return str(path)

    import bimanual.studies.coupling as coupling

    full_study = coupling.run_study

    def small_study(configs, *args, **kw):  # the coupling section's wiring on two scenarios
        # and two strengths (the study itself is tested in test_coupling.py)
        kw.update(strengths=(0.0, 0.5), idles=("passive",))
        return full_study([c for c in configs if c.name in ("strong-coordination",
                                                              "high-asymmetry")], **kw)

    out = tmp_path_factory.mktemp("rep")
    mp = pytest.MonkeyPatch()
    mp.setattr(animation, "animate_rally", tiny_gif)
    mp.setattr(coupling, "run_study", small_study)
    try:
        summary = reproduce(out, animations=True, robustness_count=0)
    finally:
        mp.undo()
    return out, summary


def test_report_html_is_self_contained_and_well_formed(report_dir):
    out, summary = report_dir
    page = out / "report.html"
    p = check_self_contained(page)
    gifs = sorted(u for t, u in p.urls if t == "img" and u.endswith(".gif"))
    assert gifs == sorted(f for f in summary.files if f.endswith(".gif"))
    assert len(gifs) == 7
    pngs = [u for t, u in p.urls if t == "img" and u.startswith("data:image/png")]
    assert len(pngs) == sum(f.endswith(".png") for f in summary.files)


def test_report_titles_and_tables(report_dir):
    out, summary = report_dir
    html = (out / "report.html").read_text()
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", html)
    figs = [c for c in captions if c.startswith("Fig.")]
    assert figs and all(re.match(r"Fig\. \d+: \S", c) for c in figs)
    numbers = [int(re.match(r"Fig\. (\d+)", c).group(1)) for c in figs]
    assert numbers == sorted(numbers) and len(set(numbers)) == len(numbers)
    # Table II keeps its right-aligned number columns; every row has the header's cells
    table = html[html.index('id="table-ii"'):]
    table = table[:table.index("</table>")]
    assert 'style="text-align:right"' in table
    rows = re.findall(r"<tr>(.*?)</tr>", table, flags=re.S)
    cells = {len(re.findall(r"<t[hd][ >]", r)) for r in rows}
    assert cells == {7}
    # one verdict per claim, escaped text
    verdicts = re.findall(r'<td class="(held|not-held|undecided)"', html)
    assert len(verdicts) == len(summary.claims)
    md = (out / "REPORT.md").read_text()
    assert "## Animations" in md and "(animations/strong-coordination.gif)" in md
    assert all(f"![Fig. {n}: " in md for n in numbers)
