"""Benchmark: how fast the tuning page redraws after a change (issue 16: within 300 ms).

Run ``python benchmarks/bench_tune.py``. Prints medians over ten K_PX values of fig8a (5 s)
with the proposed controller:

1. server side: :func:`pneutrack.tune.model.evaluate` (design, simulation, metrics, loop
   gains, poles, margins), in this process;
2. in the browser: ``pneutrack tune --no-browser`` driven by Playwright in the system
   Chromium; the clock runs from typing the value (Enter) to the plotted data having
   changed in the page, so it holds the round trip, the evaluation and the redraw;
3. as a baseline measured in the same run, ``pneutrack simulate --no-report`` of the same
   run as a whole process (the loop the page replaces: edit, simulate, open a figure).

Figures are printed, never asserted.
"""

from __future__ import annotations

import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pneutrack.params import RigParams
from pneutrack.scenarios import load_scenario
from pneutrack.tune.model import Setting, evaluate

VALUES = (150.0, 180.0, 210.0, 240.0, 270.0, 300.0, 330.0, 360.0, 390.0, 420.0)


def server_side() -> list[float]:
    rig = RigParams()
    sc = load_scenario("fig8a")
    evaluate(rig, Setting.of(rig), sc)  # compiled kernels loaded
    out = []
    for v in VALUES:
        ev = evaluate(rig, Setting.of(rig).with_value("K_PX", v), sc)
        out.append(ev.seconds)
    return out


def in_browser() -> list[float]:
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    tmp = Path(tempfile.mkdtemp())
    cmd = [sys.executable, "-m", "pneutrack", "tune", "--no-browser", "--port", str(port)]
    proc = subprocess.Popen(cmd, cwd=tmp, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    proc.stderr.readline()
    data = "Bokeh.documents[0].get_model_by_name('response').data"
    out = []
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=shutil.which("chromium"),
                                         args=["--no-sandbox"])  # fmt: skip
            page = browser.new_page()
            page.goto(f"http://127.0.0.1:{port}/")
            page.wait_for_function(
                f"() => window.Bokeh && Bokeh.documents.length > 0 && {data}.t.length > 0"
            )
            field = page.locator(".pt-field-K_PX input")
            for v in VALUES:
                page.evaluate(f"() => {{ window._x0 = {data}.x; }}")
                field.fill(f"{v:g}")
                t0 = time.perf_counter()
                field.press("Enter")
                page.wait_for_function(f"() => {data}.x !== window._x0", polling="raf")
                out.append(time.perf_counter() - t0)
            browser.close()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def whole_simulate() -> list[float]:
    tmp = Path(tempfile.mkdtemp())
    out = []
    try:
        for k in range(3):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "pneutrack", "simulate", "--scenario", "fig8a",
                            "--controller", "proposed", "--no-report", "--out", str(tmp / str(k))],
                           check=True, capture_output=True)  # fmt: skip
            out.append(time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def main() -> None:
    srv = server_side()
    web = in_browser()
    sim = whole_simulate()
    print(f"fig8a (5 s), proposed controller, {len(VALUES)} K_PX values; medians")
    print(f"  server side (evaluate):         {1e3 * statistics.median(srv):7.1f} ms")
    print(f"  in the browser (type -> redraw): {1e3 * statistics.median(web):7.1f} ms")
    print(f"  baseline, pneutrack simulate as a process: {1e3 * statistics.median(sim):7.1f} ms")
    print(f"  page / baseline: {statistics.median(web) / statistics.median(sim):.2f}")


if __name__ == "__main__":
    main()
