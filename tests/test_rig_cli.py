"""``pneutrack run`` and ``pneutrack rig-server`` from the command line (subprocesses, bounded)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import pytest
from test_rig_udp import Server  # the rig-server child process, shared with its tests
from test_run_status import run_until_rows  # start, wait for log rows, act, collect

from pneutrack._types import CHANNELS, LOOP_CHANNELS
from pneutrack.results import read_json, read_log_csv

pytestmark = pytest.mark.integration  # every test here runs the command in a child process


def cmd(name: str, *args: str) -> list[str]:
    """`python -m pneutrack NAME ARGS`."""
    return [sys.executable, "-m", "pneutrack", name, *args]


def test_help_exits_zero() -> None:
    for name in ("run", "rig-server"):
        p = subprocess.run(cmd(name, "--help"), capture_output=True, text=True, timeout=60)
        assert p.returncode == 0 and "usage" in p.stdout


def test_run_fast_writes_a_run_directory_report_can_read(tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = subprocess.run(
        cmd(
            "run",
            "--scenario",
            "fig8a",
            "--controller",
            "p",
            "--fast",
            "--duration",
            "1.5",
            "--out",
            str(out),
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    for f in ("rig.toml", "scenario.toml", "controller.json", "log.csv", "manifest.json"):
        assert (out / f).is_file(), f
    log = read_log_csv(out / "log.csv")
    assert log.channels == LOOP_CHANNELS and log.channels[: len(CHANNELS)] == CHANNELS
    assert len(log) == 1500
    man = read_json(out / "manifest.json")
    assert man["status"] == "completed" and man["ended"] == "completed"
    assert man["samples"] == 1500 and man["backend"]["name"] == "sim"
    assert set(man["timing"]["lateness_us"]) == {"median", "p99", "max"}
    assert "missed_deadlines" in man["timing"] and "overruns" in man["timing"]
    assert man["interlocks"]["trips"] == [] and "config" in man["interlocks"]


def test_run_trip_exits_3_with_the_interlock_in_the_manifest(tmp_path: Path) -> None:
    rigfile = tmp_path / "rig.toml"
    # Above the 500 N reference (the scenario check passes), below the proposed
    # controller's overshoot (NOTES.md, trap 4): the force limit must trip.
    rigfile.write_text("[safety]\nF_limit = 560.0\n")
    out = tmp_path / "run"
    p = subprocess.run(
        cmd(
            "run",
            "--scenario",
            "fig8a",
            "--controller",
            "proposed",
            "--fast",
            "--rig",
            str(rigfile),
            "--duration",
            "3",
            "--out",
            str(out),
        ),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 3  # an interlock trip (run --help)
    assert "force_limit" in p.stderr.strip().splitlines()[-1]
    man = read_json(out / "manifest.json")
    assert man["status"] == man["ended"] == "tripped: force_limit"
    assert f"/ sim: {man['ended']}, " in p.stderr  # run's own line names it the same
    rep = subprocess.run(cmd("report", str(out)), capture_output=True, text=True, timeout=120)
    assert f"PARTIAL, ended: {man['ended']}; " in rep.stdout.splitlines()[0], rep.stdout
    assert man["interlocks"]["trips"][0]["values"]["F_limit"] == 560.0
    assert len(read_log_csv(out / "log.csv")) == man["samples"]


def test_ctrl_c_leaves_valves_centred_and_log_readable(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # A real-time run on a shared machine can miss 10 deadlines in a row; the watchdog is
    # not what this test is about (tests/test_rig_safety.py tests it), so relax it here.
    rigfile = tmp_path / "rig.toml"
    rigfile.write_text("[safety]\nwatchdog_missed = 100000\n")
    proc = subprocess.Popen(
        cmd(
            "run",
            "--scenario",
            "fig8a",
            "--duration",
            "30",
            "--rig",
            str(rigfile),
            "--out",
            str(out),
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        end = time.monotonic() + 60
        log_csv = out / "log.csv"
        while time.monotonic() < end:  # wait (bounded) until samples reach the disk
            if log_csv.exists() and log_csv.read_text().count("\n") > 300:
                break
            time.sleep(0.05)
        else:
            pytest.fail("no log rows within 60 s")
        assert read_json(out / "manifest.json")["status"] == "running"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)  # reaps the child and closes its pipes
    assert proc.returncode == 130, err
    man = read_json(out / "manifest.json")
    assert man["status"] == "interrupted"
    assert man["backend"]["final_command_counts"] == [2048, 2048]
    assert any(
        e["event"] == "safe_state" and e["why"] == "interrupted" for e in man["backend"]["events"]
    )
    log = read_log_csv(out / "log.csv")
    assert 300 <= len(log) == man["samples"]


def test_run_against_rig_server_process(tmp_path: Path) -> None:
    # Server watchdog 0.5 s, not 20 ms: on a shared machine the client can stall longer than
    # 20 ms (the 20 ms watchdog is tested in tests/test_rig_udp.py).
    srv = Server("--watchdog-ms", "500")
    try:
        out = tmp_path / "run"
        p = subprocess.run(
            cmd("run", "--backend", f"udp://127.0.0.1:{srv.port}?timeout=0.2", "--scenario",
                "fig8a", "--fast", "--duration", "1", "--out", str(out)),
            capture_output=True,
            text=True,
            timeout=120,
        )  # fmt: skip
        assert p.returncode == 0, p.stderr
        man = read_json(out / "manifest.json")
        assert (
            man["backend"]["name"] == "udp" and man["backend"]["counters"]["server_applied"] >= 999
        )
    finally:
        srv.stop()
    assert srv.proc.returncode == 0


def test_bad_backend_is_one_line_exit_2(tmp_path: Path) -> None:
    p = subprocess.run(
        cmd(
            "run",
            "--backend",
            "tcp://x",
            "--scenario",
            "fig8a",
            "--fast",
            "--out",
            str(tmp_path / "r"),
        ),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "backend" in p.stderr


DEV_FULL = Path("/dev/full")  # Linux: every write fails with ENOSPC, as on a full disk


@pytest.mark.skipif(not DEV_FULL.exists(), reason="needs /dev/full (Linux) to fail writes")
def test_run_on_a_disk_that_fills_mid_run_stops_centred_with_a_final_manifest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`pneutrack run` whose log.csv stops taking writes after 500 rows (issue 10, item 6):
    exit 5 with one error line, the valves centred, and a final manifest that says why."""
    import pneutrack.rig.log as rig_log
    from pneutrack.cli import main
    from pneutrack.params import RigParams
    from pneutrack.sensors import Calibration

    class FillingLog(rig_log.ChunkedLog):
        full = False

        def append(self, row: Sequence[float]) -> None:
            super().append(row)
            if self.rows_queued == 500 and not self.full:
                self.full = True
                assert self.sync(5.0) and self.error is None  # rows 0..499 on disk
                fd = os.open(DEV_FULL, os.O_WRONLY)
                os.dup2(fd, self._fd)  # the disk is full from here on
                os.close(fd)

    monkeypatch.setattr(rig_log, "ChunkedLog", FillingLog)
    out = tmp_path / "run"
    args = ["--scenario", "fig8a", "--controller", "p", "--fast", "--duration", "3"]
    rc = main(["run", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 5  # the log could not be written (run --help)
    assert "error: log failure: " in err and "No space left on device" in err, err
    man = read_json(out / "manifest.json")
    assert man["status"].startswith("log failure: ") and man["ended"] == man["status"]
    assert 500 < man["samples"] < 3000
    assert man["log_failure"]["rows_on_disk"] == 500
    assert len(read_log_csv(out / "log.csv")) == 500
    c = Calibration.from_rig(RigParams()).centre_counts
    assert man["backend"]["final_command_counts"] == [c, c]


@pytest.mark.integration
@pytest.mark.parametrize("delay", [0.3, 0.8, 1.5])
def test_a_signal_during_start_up_is_not_lost(tmp_path: Path, delay: float) -> None:
    """SIGINT while the package, numba code and the controller load: the run ends at the
    next checkpoint (exit 130) instead of running its 30 s scenario, and if it reached the
    loop the manifest says it was interrupted with the valves centred."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        cmd("run", "--scenario", "fig8a", "--duration", "30", "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=25)  # the scenario alone would take 30 s
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    if proc.returncode == -signal.SIGINT:
        # Delivered before the interpreter reached pneutrack's first line (a loaded
        # machine can take over 0.3 s to import numpy and the package): Python's own
        # handler ended the process before it had touched anything.
        assert not out.exists(), err
        return
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    if (out / "manifest.json").exists():
        man = read_json(out / "manifest.json")
        assert man["status"] == "interrupted"
        assert man["samples"] < 30_000
        c = man["backend"]["final_command_counts"]
        assert c == [2048, 2048]


@pytest.mark.integration
def test_sighup_stops_the_loop_like_ctrl_c(tmp_path: Path) -> None:
    out = tmp_path / "run"
    rigfile = tmp_path / "rig.toml"
    rigfile.write_text("[safety]\nwatchdog_missed = 100000\n")
    argv = cmd("run", "--scenario", "fig8a", "--duration", "30", "--rig", str(rigfile),
               "--out", str(out))  # fmt: skip
    rc, err = run_until_rows(argv, out, 300, lambda p: p.send_signal(signal.SIGHUP))
    assert rc == 130, err
    man = read_json(out / "manifest.json")
    assert man["status"] == "interrupted"
    assert man["backend"]["final_command_counts"] == [2048, 2048]
    assert len(read_log_csv(out / "log.csv")) == man["samples"]


def _start_real_time_run(tmp_path: Path) -> tuple[subprocess.Popen[str], Path]:
    """A 30 s real-clock `run --backend sim` child, returned once 300 rows are on disk."""
    out = tmp_path / "run"
    rigfile = tmp_path / "rig.toml"
    rigfile.write_text("[safety]\nwatchdog_missed = 100000\n")  # a shared machine stalls
    proc = subprocess.Popen(
        cmd("run", "--backend", "sim", "--scenario", "fig8a", "--duration", "30",
            "--rig", str(rigfile), "--out", str(out)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    end = time.monotonic() + 60
    log_csv = out / "log.csv"
    while time.monotonic() < end:
        if log_csv.exists() and log_csv.read_text().count("\n") > 300:
            return proc, out
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    proc.kill()
    _, err = proc.communicate(timeout=30)
    pytest.fail(f"no log rows within 60 s: {err}")


def test_a_run_killed_mid_run_is_told_from_one_in_progress(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """kill -9 during `run` leaves the manifest saying running. While the process lives,
    `report` says the run is in progress (and reports the rows so far) and `run --force`
    refuses to clobber it; once it is gone, `report` and `run` say in one line that it did
    not finish, with its pid, host and rows, and the report never calls it complete."""
    import socket

    from pneutrack import cli

    proc, out = _start_real_time_run(tmp_path)
    try:
        man = read_json(out / "manifest.json")
        assert man["status"] == "running"
        assert man["process"]["pid"] == proc.pid
        assert man["process"]["host"] == socket.gethostname()
        capsys.readouterr()
        assert cli.main(["report", "--no-figures", str(out)]) == 0
        text = capsys.readouterr().out
        assert "IN PROGRESS" in text and f"process {proc.pid} on this host" in text
        assert "rows logged so far" in text
        again = ["run", "--scenario", "fig8a", "--fast", "--duration", "0.5", "--out", str(out)]
        assert cli.main([*again, "--force"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is in progress" in err[0], err
        assert "--force does not replace a run in progress" in err[0]
        assert proc.poll() is None  # the live run goes on, its directory untouched
        assert read_json(out / "manifest.json")["process"]["pid"] == proc.pid
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)  # reaped: the pid is gone
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    assert read_json(out / "manifest.json")["status"] == "running"
    rows = len(read_log_csv(out / "log.csv"))
    gone = f"process {proc.pid} on host {socket.gethostname()} is gone (killed or crashed)"
    capsys.readouterr()
    assert cli.main(["report", "--no-figures", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0].split(": ", 1)[1].startswith("NOT FINISHED, ended: did not finish")
    assert (
        f"run in {out} did not finish: its manifest still says running, and {gone}; "
        f"{rows} rows were logged; the valves' last state is unknown"
    ) in text
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "Run not finished" in html and "Complete run" not in html
    assert read_json(out / "metrics.json")["ended"].startswith("did not finish")
    assert cli.main(again) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and gone in err[0] and f"{rows} rows were logged" in err[0], err
    assert "give --force to replace it" in err[0]


def test_repeated_signals_while_finishing_leave_a_final_manifest(tmp_path: Path) -> None:
    """SIGINT, then SIGINT again and again while the run stops (the loop's last sample, the
    safe state, the last log chunk, the manifest): every one after the first is recorded,
    none cuts the ending short. The manifest ends 'interrupted' with the valves centred,
    never 'running'."""
    proc, out = _start_real_time_run(tmp_path)
    sent = 0
    try:
        end = time.monotonic() + 10
        # A signal every ~0.2 ms until the manifest is final: some land in every phase of
        # the ending. (The kernel merges signals still pending, so fewer may arrive.)
        while proc.poll() is None and time.monotonic() < end:
            try:
                if read_json(out / "manifest.json")["status"] != "running":
                    break
            except Exception:  # noqa: BLE001 - read between two writes: try again
                pass
            proc.send_signal(signal.SIGINT)
            sent += 1
            time.sleep(2e-4)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    man = read_json(out / "manifest.json")
    assert man["status"] == "interrupted", (man["status"], err)
    assert sent >= 2 and len(man["signals_received"]) >= 2, (sent, man["signals_received"])
    assert set(man["signals_received"]) == {"SIGINT"}
    assert man["backend"]["final_command_counts"] == [2048, 2048]
    assert any(
        e["event"] == "safe_state" and e["why"] == "interrupted" for e in man["backend"]["events"]
    )
    assert len(read_log_csv(out / "log.csv")) == man["samples"]
    # The last signal may be sent as the manifest is replaced and reach the process after
    # 'run' has returned and given the handlers back: its default action then ends it.
    assert proc.returncode in (130, -signal.SIGINT), err
    assert "interrupted, valves centred, log kept" in err
