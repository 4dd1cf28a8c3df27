"""``pneutrack report DIR`` on a single run directory (``simulate`` or ``run --out DIR``).

The metrics are checked against :func:`pneutrack.metrics.run_metrics` computed here from the
same files; the HTML against the same self-containment rules as the reproduction's report.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from html import unescape
from pathlib import Path
from typing import Any

import pytest
from offline_page import images_shown, needs_chromium, offline_dom  # the system Chromium

from pneutrack import cli
from pneutrack.metrics import run_metrics
from pneutrack.params import load_rig
from pneutrack.report.run_report import RUN_KEYS
from pneutrack.results import SimResult, read_json, read_log_csv, write_json
from pneutrack.scenarios import parse_scenario

# fig8a has its steady window at [3.5, 5] s; 4 s keeps part of it, so it is not empty.
DURATION = "4"


def _expected(d: Path, n_rows: int | None, tmp: Path) -> dict[str, Any]:
    """run_metrics of the first ``n_rows`` log rows, through the same JSON round trip."""
    sc = parse_scenario(tomllib.loads((d / "scenario.toml").read_text(encoding="utf-8")))
    rig = load_rig(d / "rig.toml")
    man = read_json(d / "manifest.json")
    res = read_log_csv(d / "log.csv", meta={"status": man["status"]})
    if n_rows is not None:
        res = SimResult(res.data[:n_rows], res.meta, res.channels)
        sc = sc.with_duration(n_rows * rig.timing.Ts)  # what a partial run is analysed as
    m = run_metrics(
        res, steps=sc.steps, steady=sc.steady, scenario=sc.name,
        controller=man["controller"], plant=man["plant"], u_max=rig.valve.u_max,
    )  # fmt: skip
    write_json(tmp / "expected.json", m.to_dict())
    out: dict[str, Any] = read_json(tmp / "expected.json")
    return out


def _without_run_keys(m: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in m.items() if k not in RUN_KEYS}


def _assert_self_contained(html: str, n_figures: int) -> None:
    assert '<meta name="viewport"' in html and "default-src 'none'" in html
    refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']*)["']""", html)
    assert all(r.startswith("data:image/png;base64,") or r.startswith("#") for r in refs)
    assert not re.search(r"https?://", html)
    assert html.count("<img ") == n_figures


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sim") / "run"
    argv = ["simulate", "--scenario", "fig8a", "--controller", "proposed",
            "--duration", DURATION, "--out", str(d)]  # fmt: skip
    assert cli.main(argv) == 0
    return d


@pytest.fixture(scope="module")
def tripped_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A ``run --backend sim --fast`` directory whose force limit trips (tests/test_rig_cli.py)."""
    base = tmp_path_factory.mktemp("rigrun")
    rigfile = base / "rig.toml"
    rigfile.write_text("[safety]\nF_limit = 560.0\n")
    d = base / "run"
    argv = ["run", "--backend", "sim", "--scenario", "fig8a", "--controller", "proposed",
            "--fast", "--rig", str(rigfile), "--duration", DURATION, "--out", str(d)]  # fmt: skip
    assert cli.main(argv) == 3  # an interlock trip
    assert read_json(d / "manifest.json")["status"] == "tripped: force_limit"
    return d


def _copy(src: Path, tmp_path: Path) -> Path:
    d = tmp_path / "copy"
    shutil.copytree(src, d)
    return d


def test_simulate_dir_metrics_equal_run_metrics_of_the_log(
    sim_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _copy(sim_dir, tmp_path)
    assert cli.main(["report", str(d)]) == 0
    got = read_json(d / "metrics.json")
    assert _without_run_keys(got) == _expected(d, None, tmp_path)
    assert got["partial"] is False and got["ended"] == "completed"
    assert got["steady"]["e_x"]["n"] > 0  # the clipped window [3.5, 4] s is in the log
    out = capsys.readouterr().out
    assert "complete, ended: completed" in out and "[mm]" in out and "[N]" in out


def test_simulate_dir_figure_and_self_contained_html(sim_dir: Path, tmp_path: Path) -> None:
    d = _copy(sim_dir, tmp_path)
    assert cli.main(["report", "--svg", str(d)]) == 0
    png = (d / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert "<svg" in (d / "figure.svg").read_text(encoding="utf-8")[:2000]
    html = (d / "report.html").read_text(encoding="utf-8")
    _assert_self_contained(html, 1)
    assert "fig8a" in html and "proposed" in html and "plant rig" in html
    assert "Complete run" in html and "Timing" not in html
    assert "position e_x [mm]" in html and "force e_f [N]" in html


@pytest.mark.parametrize("cut", ["mid-line", "in-last-field"])
def test_truncated_log_reports_a_partial_run(
    sim_dir: Path, tmp_path: Path, cut: str, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _copy(sim_dir, tmp_path)
    lines = (d / "log.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    keep = 3600  # samples: ends inside the steady window [3.5, 4] s
    half = lines[1 + keep]
    # 'in-last-field' keeps every comma: the row parses, but its last number is cut.
    half = half[: len(half) // 2] if cut == "mid-line" else half[:-4]
    (d / "log.csv").write_text("".join(lines[: 1 + keep]) + half, encoding="utf-8")
    assert cli.main(["report", str(d)]) == 0
    got = read_json(d / "metrics.json")
    assert got["samples"] == keep and got["partial"] is True
    assert got["steady_windows"] == [[3.5, 3.6]]
    assert _without_run_keys(got) == _expected(d, keep, tmp_path)
    html = (d / "report.html").read_text(encoding="utf-8")
    _assert_self_contained(html, 1)
    assert "Partial run" in html and "the manifest records 4000 samples" in html
    if cut == "in-last-field":
        assert "cut short" in html
    assert "PARTIAL" in capsys.readouterr().out


def test_steady_window_beyond_the_end_is_skipped(sim_dir: Path, tmp_path: Path) -> None:
    d = _copy(sim_dir, tmp_path)
    lines = (d / "log.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    (d / "log.csv").write_text("".join(lines[:2001]), encoding="utf-8")  # 2 s of 4
    assert cli.main(["report", str(d)]) == 0
    got = read_json(d / "metrics.json")
    assert got["steady_windows"] == [] and got["steady"]["e_f"]["n"] == 0
    assert got["steady_windows_scenario"] == [[3.5, 4.0]]
    html = (d / "report.html").read_text(encoding="utf-8")
    assert "Skipped (beyond the end): [3.5, 4] s" in html


def test_rig_run_with_a_trip_shows_timing_and_the_trip(
    tripped_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _copy(tripped_dir, tmp_path)
    man = read_json(d / "manifest.json")
    capsys.readouterr()
    assert cli.main(["report", str(d)]) == 0
    got = read_json(d / "metrics.json")
    assert got["partial"] is True and got["ended"] == "tripped: force_limit"
    assert got["samples"] == man["samples"] < got["samples_planned"] == 4000
    assert _without_run_keys(got) == _expected(d, got["samples"], tmp_path)
    html = (d / "report.html").read_text(encoding="utf-8")
    _assert_self_contained(html, 1)
    assert "back-end sim" in html and "Partial run" in html
    assert 'id="timing"' in html and "lateness" in html and "Fake clock" in html
    assert "Tripped: force_limit" in html and man["interlocks"]["trips"][0]["message"] in html
    out = capsys.readouterr().out
    assert "timing: lateness median" in out and "trip: interlock force_limit" in out


def _dead_pid() -> int:
    """The pid of a child that has exited and been reaped."""
    child = subprocess.Popen([sys.executable, "-c", ""])
    child.wait(timeout=60)
    return child.pid


def _process_of(case: str) -> dict[str, Any] | None:
    """A manifest's ``process`` record for each case of an unfinished run."""
    import os
    import socket

    here = socket.gethostname()
    if case == "alive":
        return {"pid": os.getpid(), "host": here}  # this test process: alive
    if case == "gone":
        return {"pid": _dead_pid(), "host": here}
    if case == "pid reused":
        # The pid is alive (this process) but started at another time: not the run's.
        from pneutrack._process import process_record

        rec = process_record()
        if "start_ticks" not in rec:
            pytest.skip("no /proc start times on this system")
        return {**rec, "start_ticks": rec["start_ticks"] + 1}
    if case == "another host":
        return {"pid": 1234, "host": here + "-elsewhere.invalid"}
    return None  # 'unrecorded': a manifest of a pneutrack that recorded no process


@pytest.mark.parametrize("case", ["gone", "pid reused", "alive", "another host", "unrecorded"])
def test_a_manifest_still_saying_running_is_never_reported_finished(
    tripped_dir: Path, tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A provisional manifest (status running, no timing): timing recomputed from the log,
    and the report says in one line what became of the run's process (its pid on this
    host alive, gone, or on another host), never that the run completed."""
    d = _copy(tripped_dir, tmp_path)
    man = read_json(d / "manifest.json")
    for k in ("timing", "interlocks", "ended", "samples", "process"):
        man.pop(k, None)
    man["status"], man["backend"] = "running", "sim"
    proc = _process_of(case) or {}
    if proc:
        man["process"] = proc
    write_json(d / "manifest.json", man)
    rows = len(read_log_csv(d / "log.csv"))
    capsys.readouterr()
    assert cli.main(["report", "--no-figures", str(d)]) == 0
    out = capsys.readouterr().out
    html = (d / "report.html").read_text(encoding="utf-8")
    got = read_json(d / "metrics.json")
    assert "recomputed from the log" in html and got["partial"] is True
    assert "complete" not in out.splitlines()[0] and "Complete run" not in html
    assert "completed" not in got["ended"]
    line = next(x.strip() for x in out.splitlines() if x.strip().startswith(f"run in {d} "))
    assert line in unescape(html)  # the same line in the terminal and the page
    if case == "alive":
        assert "IN PROGRESS" in out and "Run in progress" in html
        assert got["ended"].startswith("running: in progress")
        assert f"is in progress: its manifest says running and process {proc['pid']}" in line
        assert f"{rows} rows logged so far" in line
        return
    assert "NOT FINISHED" in out and "Run not finished" in html
    assert got["ended"].startswith("did not finish")
    assert line.endswith(f"{rows} rows were logged; the valves' last state is unknown")
    if case in ("gone", "pid reused"):
        assert f"process {proc['pid']} on host {proc['host']} is gone (killed or crashed)" in line
    elif case == "another host":
        assert f"process 1234 on host {proc['host']} cannot be checked from this host" in line
    else:
        assert "names no process to check" in line


@pytest.mark.parametrize("command", ["run", "simulate"])
def test_a_forced_run_leaves_no_file_of_the_run_it_replaces(
    tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """`report` wrote its metrics, figures and page beside a run; `run --force` and
    `simulate --force` into that directory remove them (and the run's own files, and
    temporary files of a killed write) when the new run starts writing, keep any other
    file, and a start that fails leaves the old run as it was."""
    from pneutrack.results import REPORT_FILES, RUN_FILES

    d = tmp_path / "run"
    args = ["--scenario", "fig8a", "--controller", "p", "--duration", "1", "--out", str(d)]
    assert cli.main(["simulate", *args]) == 0
    assert cli.main(["report", "--svg", str(d)]) == 0
    project = set(RUN_FILES) | set(REPORT_FILES)
    assert {f.name for f in d.iterdir()} == project  # every name the code writes is known
    (d / "notes.txt").write_text("the user's own file\n")
    (d / ".report.html.k1ll3d_x.tmp").write_text("<html>cut short")
    before = {f.name: f.read_bytes() for f in d.iterdir()}
    fast = ["--fast"] if command == "run" else []
    if command == "run":  # the back-end cannot be configured: nothing is written
        failing = ["--backend", "udp://127.0.0.1:9?connect_timeout=0.1"]
    else:  # the simulation cannot start
        failing = ["--rig", str(tmp_path / "no-such-rig.toml")]
    capsys.readouterr()
    assert cli.main([command, *failing, *fast, "--force", *args]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert {f.name: f.read_bytes() for f in d.iterdir()} == before
    assert cli.main([command, *fast, "--force", *args]) == 0
    # simulate writes its own report (no SVG: the old figure.svg must be gone).
    own = {"metrics.json", "figure.png", "report.html"} if command == "simulate" else set()
    assert {f.name for f in d.iterdir()} == set(RUN_FILES) | own | {"notes.txt"}
    assert (d / "notes.txt").read_text() == "the user's own file\n"
    man = read_json(d / "manifest.json")
    assert man["kind" if command == "run" else "ended"] == (
        "rig run" if command == "run" else "completed"
    )


def test_existing_metrics_keys_are_kept(sim_dir: Path, tmp_path: Path) -> None:
    """A run of a reproduce tree keeps its group and variant when reported on its own."""
    d = _copy(sim_dir, tmp_path)
    write_json(d / "metrics.json", {"group": "diagnostic", "samples": -1})
    assert cli.main(["report", str(d)]) == 0
    got = read_json(d / "metrics.json")
    assert got["group"] == "diagnostic" and got["samples"] == 4000


def test_a_malformed_row_is_skipped_and_named_every_other_row_kept(
    sim_dir: Path, tmp_path: Path
) -> None:
    d = _copy(sim_dir, tmp_path)
    lines = (d / "log.csv").read_text(encoding="utf-8").splitlines(keepends=True)
    n = len(lines) - 1
    lines[100] = "0.099,garbage\n"  # file line 101
    lines[2000] = lines[2000].replace(",", ",x", 1)  # file line 2001: a non-number
    (d / "log.csv").write_text("".join(lines), encoding="utf-8")
    assert cli.main(["report", str(d)]) == 0
    got = read_json(d / "metrics.json")
    assert got["samples"] == n - 2  # the rows after line 101 are kept
    html = (d / "report.html").read_text(encoding="utf-8")
    assert "2 malformed log line(s) skipped (line 101, 2001; 1 is the header)" in html


def test_a_log_that_is_not_utf8_is_one_line_exit_2(
    sim_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _copy(sim_dir, tmp_path)
    with (d / "log.csv").open("ab") as fh:
        fh.write(b"\xff\xfe\n")
    assert cli.main(["report", str(d)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not UTF-8 text" in err[0]


@pytest.mark.parametrize("content", ["empty", "log-only"])
def test_not_a_run_directory_is_one_line_exit_2(tmp_path: Path, content: str) -> None:
    d = tmp_path / "not-a-run"
    d.mkdir()
    if content == "log-only":
        (d / "log.csv").write_text("t,F_ref\n0,0\n")
    p = subprocess.run(
        [sys.executable, "-m", "pneutrack", "report", str(d)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and str(d) in err[0] and "Traceback" not in p.stderr
    assert "not a run directory" in err[0]
    assert not (d / "report.html").exists()


@needs_chromium
def test_run_report_displays_its_figure_offline_in_chromium(
    tripped_dir: Path, tmp_path: Path
) -> None:
    d = _copy(tripped_dir, tmp_path)
    assert cli.main(["report", str(d)]) == 0
    assert images_shown(offline_dom(d / "report.html", tmp_path / "profile")) == (1, 1)
