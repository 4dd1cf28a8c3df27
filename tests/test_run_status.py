"""What ``pneutrack run`` tells the operator (issue 14, item 3): the status line, the exit
codes and the one name of each ending in ``run``'s output, its manifest and ``report``."""

from __future__ import annotations

import errno
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from test_rig_udp import Server  # the rig-server child process, shared with its tests

import pneutrack.commands.run as run_cmd
import pneutrack.rig.clock as rig_clock
from pneutrack._types import ENDINGS, ending_of
from pneutrack.cli import main
from pneutrack.discrete import build_controller
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.results import read_json
from pneutrack.rig import FakeClock, run_loop
from pneutrack.rig.clock import lock_memory
from pneutrack.rig.sim import SimBackend
from pneutrack.rig.status import LoopView, StatusLine

STATUS = re.compile(
    r"^run  t (\d+\.\d\d) of (\d+\.\d\d) s  e_x (\d+\.\d{3}) mm  e_F (\d+\.\d) N "
    r"\(RMS, last (\d+\.\d\d) s\)  late p99 (-?\d+) us  missed (\d+)  "
    r"interlocks (armed|watchdog \d+/\d+)$"
)
FAST = ["--scenario", "fig8a", "--controller", "p", "--fast"]


def report_ending(out: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """The 'ended: ...' of `pneutrack report OUT`'s first line."""
    assert main(["report", str(out)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    m = re.search(r": (complete|PARTIAL), ended: (.*); \d+ of \d+ samples", first)
    assert m is not None, first
    return f"{m.group(1)} / {m.group(2)}"


def test_ending_of_names_every_ending_and_nothing_else() -> None:
    assert ending_of("tripped: force_limit") == "tripped"
    assert ending_of("rig fault: no reply for 10 samples") == "rig fault"
    assert ending_of("ok") == ending_of("completed") == "completed"
    assert ending_of("running") == ending_of("completedish") == "unknown"
    assert all(ending_of(e) == e for e in ENDINGS)
    assert set(run_cmd.EXIT_CODES) <= set(ENDINGS)
    codes = list(run_cmd.EXIT_CODES.values())
    assert len(set(codes)) == len(codes) and 2 not in codes  # 2 is bad input only


def test_status_line_reports_the_rows_since_the_previous_line() -> None:
    """`StatusLine.line` against the loop's own rows: RMS errors, p99, missed, state."""
    rig = RigParams()
    refs = np.tile([rig.paper.F0, rig.paper.x0], (1500, 1))
    refs[200:] += (500.0, 0.05)
    view = LoopView()
    res = run_loop(
        SimBackend(make_plant(rig, "rig"), seed=1, n_samples=1600),
        build_controller(rig, "p"), refs, rig=rig, clock=FakeClock(), view=view,
    )  # fmt: skip
    assert view.rows == len(res) == 1500
    view.rows = 1000  # as a thread would see the loop one second in
    status = StatusLine(view, sys.stderr)
    first = status.line()
    assert first is not None
    m = STATUS.match(first)
    assert m is not None, first
    e_x = np.sqrt(np.mean((res["x_ref"][:1000] - res["x_meas"][:1000]) ** 2))
    e_F = np.sqrt(np.mean((res["F_ref"][:1000] - res["F_meas"][:1000]) ** 2))
    assert m.group(1, 2, 5) == ("1.00", "1.50", "1.00")  # t of the last row served, 0.999 s
    # Printed to 1 um and 0.1 N.
    np.testing.assert_allclose(float(m.group(3)), 1e3 * e_x, rtol=0, atol=5e-4)
    np.testing.assert_allclose(float(m.group(4)), e_F, rtol=0, atol=0.05)
    assert m.group(7, 8) == ("0", "armed")
    assert status.line() is None  # nothing new since
    view.rows = 1500
    second = STATUS.match(status.line() or "")
    assert second is not None and second.group(1, 5) == ("1.50", "0.50")


def test_lock_memory_is_attempted_only_where_it_cannot_fail_later() -> None:
    calls: list[int] = []

    def ok(flags: int) -> int:
        calls.append(flags)
        return 0

    locked, why = lock_memory(ok, memlock_limit=8192, privileged=False)
    assert not locked and "RLIMIT_MEMLOCK is 8192 bytes" in why and calls == []
    assert lock_memory(ok, memlock_limit=8192, privileged=True) == (
        True,
        "locked (mlockall MCL_CURRENT|MCL_FUTURE)",
    )
    assert calls and calls[0] & 3 in (3, 0)  # MCL_CURRENT|MCL_FUTURE (asm-generic or ppc)
    locked, why = lock_memory(lambda f: errno.EPERM, memlock_limit=8192, privileged=True)
    assert not locked and why.endswith("refused: " + "Operation not permitted")


class _StallingClock(FakeClock):
    """A fake clock whose every ``every``-th sample ends ``late_ns`` after its deadline."""

    every = 400
    late_ns = 2_500_000  # 2.5 Ts: deadlines k+1, k+2 dropped by --overrun skip
    calls = 0

    def sleep_until_ns(self, deadline_ns: int) -> None:
        super().sleep_until_ns(deadline_ns)
        type(self).calls += 1
        if type(self).calls % self.every == 0:
            self.advance(self.late_ns)


def test_a_run_that_skipped_late_samples_completed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(rig_clock, "FakeClock", _StallingClock)
    out = tmp_path / "run"
    rc = main(["run", *FAST, "--duration", "2", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 0, err
    man = read_json(out / "manifest.json")
    assert man["ended"] == man["status"] == "completed"
    skipped = 2000 - man["samples"]
    assert skipped == man["timing"]["missed_deadlines"] > 0
    assert f"completed, {man['samples']} of 2000 samples ({skipped} skipped: late" in err
    assert report_ending(out, capsys) == "complete / completed"


class _LateClock(FakeClock):
    """Every sample after the 100th ends 1.5 Ts late: the watchdog trips."""

    calls = 0

    def sleep_until_ns(self, deadline_ns: int) -> None:
        super().sleep_until_ns(deadline_ns)
        type(self).calls += 1
        if type(self).calls > 100:
            self.advance(1_500_000)


def test_the_watchdog_ends_the_run_with_exit_3_and_names_the_remedies(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(rig_clock, "FakeClock", _LateClock)
    out = tmp_path / "run"
    assert main(["run", *FAST, "--duration", "2", "--quiet", "--out", str(out)]) == 3
    err = capsys.readouterr().err.splitlines()
    assert "interlock watchdog tripped" in err[-2]
    assert "--rt-priority" in err[-1] and "quieter machine" in err[-1] and "--fast" in err[-1]
    man = read_json(out / "manifest.json")
    assert man["ended"] == "tripped: watchdog"
    assert man["backend"]["final_command_counts"] == [2048, 2048]
    assert report_ending(out, capsys) == "PARTIAL / tripped: watchdog"


def test_the_status_line_goes_to_stderr_and_quiet_removes_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A line every 5 ms of wall time, so that a --fast run prints some (run's own: 1 s).
    monkeypatch.setattr(run_cmd, "STATUS_PERIOD", 0.005)
    lines = {}
    for quiet in (False, True):
        out = tmp_path / f"run-{quiet}"
        args = ["run", *FAST, "--duration", "6", "--out", str(out)]
        assert main(args + (["--quiet"] if quiet else [])) == 0
        err = capsys.readouterr().err.splitlines()
        lines[quiet] = [e for e in err if e.startswith("run  ")]
        assert err[-1].startswith("fig8a / p / sim: completed, 6000 of 6000 samples")
    assert lines[True] == []
    assert lines[False] and all(STATUS.match(e) for e in lines[False]), lines[False]


def cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "pneutrack", "run", *args]


def run_until_rows(
    argv: list[str], out: Path, rows: int, act: Callable[[subprocess.Popen[str]], None]
) -> tuple[int, str]:
    """Start ``argv``, wait (bounded) until ``rows`` log rows are on disk, ``act`` on it;
    returns (exit code, stderr)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 60
        log_csv = out / "log.csv"
        while not (log_csv.exists() and log_csv.read_text().count("\n") > rows):
            if proc.poll() is not None or time.monotonic() > end:
                pytest.fail(f"no {rows} log rows within 60 s: {proc.communicate(timeout=30)[1]}")
            time.sleep(0.05)
        act(proc)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)  # reaps the child and closes its pipes
    return proc.returncode, err


@pytest.mark.integration
def test_a_killed_rig_server_ends_the_run_with_exit_4(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    srv = Server("--watchdog-ms", "500")
    out = tmp_path / "run"
    argv = cmd("--backend", f"udp://127.0.0.1:{srv.port}?timeout=0.2", *FAST,
               "--duration", "600", "--quiet", "--out", str(out))  # fmt: skip
    try:
        rc, err = run_until_rows(argv, out, 300, lambda _: srv.proc.kill())
    finally:
        srv.stop()
    assert rc == 4, err
    man = read_json(out / "manifest.json")
    assert man["ended"] == man["status"] and ending_of(man["ended"]) == "rig fault"
    assert f"timeout=0.2: {man['ended']}," in err
    assert report_ending(out, capsys) == f"PARTIAL / {man['ended']}"


@pytest.mark.integration
def test_ctrl_c_ends_the_run_with_exit_130_named_interrupted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = cmd(*FAST, "--duration", "600", "--quiet", "--out", str(out))
    rc, err = run_until_rows(argv, out, 300, lambda p: p.send_signal(signal.SIGINT))
    assert rc == 130, err
    man = read_json(out / "manifest.json")
    assert man["ended"] == man["status"] == "interrupted"
    assert ": interrupted, " in err and "interrupted, valves centred" in err
    assert report_ending(out, capsys) == "PARTIAL / interrupted"
