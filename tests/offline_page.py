"""A report page opened by the system Chromium, headless and offline (a dead proxy port):
the DOM after its script ran, and the counts of figures it displayed."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed (CI installs the Debian package)"
)


def offline_dom(page: Path, profile: Path, *flags: str) -> str:
    """The DOM of ``page`` after load, with nothing reachable but the file itself;
    ``flags`` are further Chromium switches (a window size)."""
    cmd = [
        str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", "--disable-extensions", f"--user-data-dir={profile}",
        "--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=<-loopback>",  # dead port
        "--virtual-time-budget=10000", *flags, "--dump-dom", page.as_uri(),
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def table_widths(page: Path, tmp: Path, window: str = "1100,900") -> list[tuple[int, int]]:
    """(scroll width, visible width) of every scrolling table of ``page`` [px], laid out by
    Chromium in a window of ``window`` pixels (a copy of the page with a measuring script
    added; the page allows inline scripts only)."""
    js = (
        "<script>window.addEventListener('load', function () { var o = [];"
        " document.querySelectorAll('div.scroll').forEach(function (d) {"
        " o.push(d.scrollWidth + '/' + d.clientWidth); });"
        " document.body.setAttribute('data-tables', o.join(' ')); });</script></body>"
    )
    copy = tmp / "measured.html"
    copy.write_text(page.read_text(encoding="utf-8").replace("</body>", js), encoding="utf-8")
    dom = offline_dom(copy, tmp / "profile-layout", f"--window-size={window}")
    found = re.search(r'data-tables="([^"]*)"', dom)
    assert found, "the measuring script did not run"
    return [(int(a), int(b)) for a, b in (w.split("/") for w in found.group(1).split())]


def images_shown(dom: str) -> tuple[int, int]:
    """(figures displayed, figures on the page) as the page's script counted them."""
    total = re.search(r'data-images-total="(\d+)"', dom)
    ok = re.search(r'data-images-ok="(\d+)"', dom)
    assert total and ok, "the page's script did not run"
    return int(ok.group(1)), int(total.group(1))
