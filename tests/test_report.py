"""Tests of the report: figures render, the HTML is self-contained and displays in a browser.

The browser test renders report.html in headless Chromium with every network request sent
to a dead proxy and reads back the DOM after an inline script has marked each image with
whether it decoded (naturalWidth > 0). It is skipped only when Chromium is not installed
(CI installs the Debian package ``chromium``).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from offline_page import (  # the system Chromium
    images_shown,
    needs_chromium,
    offline_dom,
    table_widths,
)

from pneutrack.reproduce import reproduce


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    reproduce(
        out, scenarios=["fig8a", "fig10a"], controllers=["p", "proposed"], duration=1.5,
        jobs=1, extras=False, svg=True,
    )  # fmt: skip
    return out


def test_importing_the_package_and_report_does_not_load_matplotlib() -> None:
    code = (
        "import sys, pneutrack, pneutrack.metrics, pneutrack.reproduce, pneutrack.report, "
        "pneutrack.report.claims, pneutrack.report.html, pneutrack.report.markdown; "
        "print('matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_figures_are_png_and_svg(tree: Path) -> None:
    for stem in [
        tree / "fig8a" / "overlay",
        tree / "fig8a" / "p" / "figure",
        tree / "figures" / "decoupling",
    ]:
        png = stem.with_suffix(".png").read_bytes()
        svg = stem.with_suffix(".svg").read_text(encoding="utf-8")
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
        assert "<svg" in svg[:2000]


def test_svg_is_written_on_request_and_a_stale_one_removed(tmp_path: Path) -> None:
    """PNG always (the reports embed it); SVG only with svg=True, and a later PNG-only save
    removes the SVG of an earlier one, so no figure on disk disagrees with its data."""
    from matplotlib.figure import Figure

    from pneutrack.report import figures as fg

    fig = Figure()
    fig.subplots().plot([0.0, 1.0], [0.0, 1.0])
    stem = tmp_path / "figure"
    assert set(fg.save(fig, stem, svg=True)) == {"png", "svg"}
    assert stem.with_suffix(".svg").is_file()
    assert set(fg.save(fig, stem)) == {"png"}
    assert stem.with_suffix(".png").is_file() and not stem.with_suffix(".svg").exists()


def test_html_is_self_contained(tree: Path) -> None:
    html = (tree / "report.html").read_text(encoding="utf-8")
    assert '<meta name="viewport"' in html
    assert "Content-Security-Policy" in html and "default-src 'none'" in html
    # Every image is an inline data: URI; every link an in-page anchor or a run's own figure
    # in the tree (a link, never fetched: the page needs none of them).
    srcs = re.findall(r"""src\s*=\s*["']([^"']*)["']""", html)
    assert srcs and all(r.startswith("data:image/png;base64,") for r in srcs)
    hrefs = re.findall(r"""href\s*=\s*["']([^"']*)["']""", html)
    runs = {str(p.relative_to(tree)) for p in tree.glob("*/*/figure.png")}
    assert {h for h in hrefs if not h.startswith("#")} == runs
    assert not re.search(r"https?://", html)
    assert "url(" not in html and "@import" not in html
    assert html.count("<img ") == len(list(tree.glob("*/overlay.png"))) + 3


def test_the_table_of_contents_resolves_and_the_page_stays_small(tree: Path) -> None:
    html = (tree / "report.html").read_text(encoding="utf-8")
    ids = set(re.findall(r"""\bid\s*=\s*["']([^"']+)["']""", html))
    toc = re.search(r'<nav id="toc">(.*?)</nav>', html, re.S)
    assert toc is not None
    anchors = re.findall(r'href="#([^"]+)"', toc.group(1))
    assert len(anchors) >= 6 and set(anchors) <= ids
    assert {"claims", "metrics", "figures", "sc-fig8a", "sc-fig10a"} <= set(anchors)
    assert "pneutrack " in html.split("<nav", 1)[0]  # provenance above the contents
    # Palette PNGs and linked per-run figures: this 2-scenario tree in a small fraction of
    # the 2 MB that the whole reproduction must stay under (measured there separately).
    assert (tree / "report.html").stat().st_size < 600_000


def test_markdown_summary_has_tables_in_mm_and_n(tree: Path) -> None:
    md = (tree / "summary.md").read_text(encoding="utf-8")
    assert "RMS e_x [mm]" in md and "RMS e_f [N]" in md
    assert "## The paper's claims" in md


def test_the_terminal_summary_fits_100_columns(tmp_path: Path) -> None:
    """The metrics table is split into stacked tables, each led by the key columns, and the
    claims are wrapped."""
    from pneutrack.report.markdown import text_summary

    summary = reproduce(tmp_path / "t", scenarios=["fig10a"], controllers=["p", "proposed"],
                        duration=0.6, jobs=1, extras=False)  # fmt: skip
    text = text_summary(summary)
    assert max(map(len, text.splitlines())) <= 100
    assert text.count("RMS e_x [mm]") == 1 and "saturated u_a/u_b [%]" in text
    assert text.count("scenario  controller") >= 2  # every block has the key columns


def test_every_markdown_table_renders_as_a_table(tree: Path) -> None:
    """Parsed by markdown-it-py (GFM tables): every table of summary.md is one, and each row
    has as many cells as its header (an unescaped | in max|e_x| split the cells)."""
    from markdown_it import MarkdownIt

    md = (tree / "summary.md").read_text(encoding="utf-8")
    tokens = MarkdownIt("commonmark").enable("table").parse(md)
    separators = sum(1 for ln in md.splitlines() if ln.startswith("|---"))
    tables = [i for i, t in enumerate(tokens) if t.type == "table_open"]
    assert len(tables) == separators >= 2
    for i in tables:
        cells: list[int] = []
        for t in tokens[i:]:
            if t.type == "tr_open":
                cells.append(0)
            elif t.type in ("th_open", "td_open"):
                cells[-1] += 1
            elif t.type == "table_close":
                break
        assert len(cells) >= 2 and len(set(cells)) == 1, cells
    html = MarkdownIt("commonmark").enable("table").render(md)
    assert "max|e_x| [mm]</th>" in html


@needs_chromium
def test_report_displays_every_figure_offline_in_chromium(tree: Path, tmp_path: Path) -> None:
    html = tree / "report.html"
    dom = offline_dom(html, tmp_path / "profile")
    expected = (html.read_text(encoding="utf-8")).count("<img ")
    assert images_shown(dom) == (expected, expected) and expected > 0
    assert 'data-loaded="0"' not in dom


def test_report_numbers_match_metrics(tree: Path) -> None:
    from pneutrack.results import read_json

    summary = read_json(tree / "metrics.json")
    m = next(
        r for r in summary["runs"] if r["scenario"] == "fig10a" and r["controller"] == "proposed"
    )
    md = (tree / "summary.md").read_text(encoding="utf-8")
    assert f"{1e3 * m['whole']['e_x']['rms']:.3f}" in md
    assert np.isfinite(m["whole"]["e_f"]["rms"])


def test_the_classical_margins_match_python_control() -> None:
    """Read off a sampled loop as the robustness figure marks them, against
    control.margin on L(s) = 4 / (s + 1)^3 (GM 6.02 dB at sqrt(3), PM 27.1 deg)."""
    import control

    from pneutrack.report.figures import classical_margins

    L = control.tf([4.0], [1.0, 3.0, 3.0, 1.0])
    w = np.logspace(-2, 2, 4000)
    gm_db, w180, pm, wc = classical_margins(w, L(1j * w))
    gm, pm_ref, w180_ref, wc_ref = control.margin(L)
    assert gm_db == pytest.approx(20 * np.log10(gm), abs=0.02)
    assert pm == pytest.approx(pm_ref, abs=0.05)
    assert w180 == pytest.approx(w180_ref, rel=2e-3) and wc == pytest.approx(wc_ref, rel=2e-3)
    # A loop that never reaches 0 dB or -180 deg: no margins to mark.
    assert classical_margins(w, 0.1 / (1j * w + 1.0)) == (None, None, None, None)


@needs_chromium
def test_every_table_fits_a_desktop_window_without_scrolling(tree: Path, tmp_path: Path) -> None:
    """The verdicts rest on the steady columns; with headers that could not wrap the
    metrics table was twice the page's width (2196 px in 1053 on a full reproduction)."""
    widths = table_widths(tree / "report.html", tmp_path)
    assert len(widths) >= 2
    assert all(scroll <= visible for scroll, visible in widths), widths
