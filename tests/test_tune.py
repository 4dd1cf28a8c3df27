"""pneutrack tune: the Bokeh server driven by Playwright in the system Chromium.

The page is loaded from ``pneutrack tune --no-browser`` on a free port; every request must
stay on 127.0.0.1. The K_PX slider is dragged with the mouse; the plotted response must
change and equal ``simulate`` with the K_PX the slider shows. The rig file the page saves
must reproduce the page through ``pneutrack simulate --rig``. Bad typed values are refused
in the page; two pages do not share state; closing the browser ends nothing; SIGINT stops
the server cleanly.
"""

from __future__ import annotations

import csv
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pneutrack.discrete import build_controller
from pneutrack.params import RigParams, load_rig
from pneutrack.plant import make_plant
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate
from pneutrack.tune.model import DECIMATE, Setting, evaluate

CHROMIUM = shutil.which("chromium")
needs_browser = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")
DATA = "() => Bokeh.documents[0].get_model_by_name('response').data"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def server(tmp_path: Path) -> Iterator[tuple[str, subprocess.Popen[str], Path]]:
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pneutrack", "tune", "--no-browser", "--port", str(port)],
        cwd=tmp_path, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()
    assert f"http://127.0.0.1:{port}/" in line, line
    yield f"http://127.0.0.1:{port}/", proc, tmp_path
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    proc.stderr.close()


def _open(browser: Any, url: str, hosts: set[str]) -> Any:
    page = browser.new_page()
    page.on("request", lambda r: hosts.add(r.url.split("/")[2]))
    page.goto(url)
    page.wait_for_function(
        f"() => window.Bokeh && Bokeh.documents.length > 0 && ({DATA})().t.length > 0"
    )
    return page


def _x(page: Any) -> np.ndarray:
    return np.asarray(page.evaluate(f"() => Array.from(({DATA})().x)"), dtype=np.float64)


def _model(page: Any, name: str, attr: str) -> Any:
    return page.evaluate(f"() => Bokeh.documents[0].get_model_by_name('{name}').{attr}")


def _wait_changed(page: Any, before: np.ndarray, timeout: float = 20.0) -> np.ndarray:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        now = _x(page)
        if now.shape != before.shape or not np.array_equal(now, before):
            return now
        time.sleep(0.05)
    raise AssertionError("the plotted response did not change")


def _simulated_x_mm(rig: RigParams) -> np.ndarray:
    sc = load_scenario("fig8a")
    res = simulate(make_plant(rig, "rig"), build_controller(rig, "proposed"),
                   sc.references(rig), seed=0)  # fmt: skip
    return np.asarray(1e3 * res["x"][::DECIMATE])


@needs_browser
@pytest.mark.integration
def test_the_page_tunes_saves_and_refuses(server: tuple[str, subprocess.Popen[str], Path]) -> None:
    from playwright.sync_api import sync_playwright

    url, proc, cwd = server
    hosts: set[str] = set()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = _open(browser, url, hosts)
        first = _x(page)
        np.testing.assert_allclose(first, _simulated_x_mm(RigParams()), rtol=0, atol=1e-12)

        # Drag the K_PX slider's handle to the right and release it.
        handle = page.locator(".pt-slider-K_PX .noUi-handle")
        box = handle.bounding_box()
        assert box is not None
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(cx, cy)
        page.mouse.down()
        page.mouse.move(cx + 40, cy, steps=8)
        page.mouse.up()
        moved = _wait_changed(page, first)
        k_px = float(_model(page, "slider-K_PX", "value"))
        assert k_px != 200.0
        tuned = RigParams().with_overrides(design={"K_PX": k_px})
        np.testing.assert_allclose(moved, _simulated_x_mm(tuned), rtol=0, atol=1e-12)
        assert _model(page, "field-K_PX", "value") == f"{k_px:g}"

        # A second page has its own state.
        other = _open(browser, url, hosts)
        assert float(_model(other, "slider-K_PX", "value")) == 200.0
        np.testing.assert_array_equal(_x(other), first)
        other.close()

        # Bad typed values: refused in the page with a message; the server goes on.
        field = page.locator(".pt-field-K_PX input")
        for bad, says in (("abc", "is not a number"), ("99999", "allowed 20 to 2000")):
            field.fill(bad)
            field.press("Enter")
            page.wait_for_function(
                "(s) => Bokeh.documents[0].get_model_by_name('message').text.includes(s)", arg=says
            )
            assert proc.poll() is None
        assert float(_model(page, "slider-K_PX", "value")) == k_px

        # Save the rig file; pneutrack simulate --rig on it reproduces the page.
        path = page.locator(".pt-save-path input")
        path.fill("mine.toml")
        path.press("Enter")
        page.locator(".pt-save button").click()
        page.wait_for_function(
            "() => Bokeh.documents[0].get_model_by_name('message').text.includes('Wrote')"
        )
        saved = load_rig(cwd / "mine.toml")
        assert saved.design.K_PX == k_px
        out = cwd / "run"
        res = subprocess.run(
            [sys.executable, "-m", "pneutrack", "simulate", "--rig", str(cwd / "mine.toml"),
             "--scenario", "fig8a", "--controller", "proposed", "--out", str(out), "--no-report"],
            capture_output=True, text=True,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        with (out / "log.csv").open() as f:
            x_log = np.array([float(r["x"]) for r in csv.DictReader(f)])
        np.testing.assert_array_equal(1e3 * x_log[::DECIMATE], moved)
        browser.close()
    assert hosts == {url.split("/")[2]}, hosts
    time.sleep(0.5)
    assert proc.poll() is None  # closing the browser ends nothing
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 0
    assert proc.stderr is not None and "stopped" in proc.stderr.read()


def test_a_port_in_use_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pneutrack.cli import main

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["tune", "--no-browser", "--port", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--port {port}: cannot listen on 127.0.0.1" in err[0]


def test_evaluate_reports_a_failed_design_instead_of_plotting() -> None:
    """The P loop with K_PX = 2000 V/m is unstable with H(s): the page says so (its design
    check's message) and plots nothing."""
    rig = RigParams()
    s = replace(Setting.of(rig).with_value("K_PX", 2000.0), controller="p")
    ev = evaluate(rig, s, load_scenario("fig8a"))
    assert "not internally stable" in ev.error and ev.t is None
    with pytest.raises(Exception, match="allowed 20 to 2000"):
        Setting.of(rig).with_value("K_PX", 1e5)
    with pytest.raises(Exception, match="allowed"):
        Setting.of(rig).with_value("K_PX", float("nan"))


def test_a_flow_gain_mismatch_changes_the_plant_only() -> None:
    rig = RigParams()
    sc = load_scenario("fig8a").with_duration(1.0)
    base = evaluate(rig, Setting.of(rig), sc)
    off = evaluate(rig, Setting.of(rig).with_value("k_qa_ratio", 0.8), sc)
    assert base.x is not None and off.x is not None and not np.array_equal(base.x, off.x)
    assert off.loop is not None and base.loop is not None
    np.testing.assert_array_equal(off.loop, base.loop)  # the design and its H(s) loop: the same
