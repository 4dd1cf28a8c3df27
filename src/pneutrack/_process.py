"""Which process is writing a run, and whether it still runs: the manifest's ``process``.

``pneutrack run`` writes a manifest that says ``running`` before its first sample and the
final one at the end; a run killed (``kill -9``, a crash, a power cut) in between leaves
the first. :func:`process_record` is what that manifest records of the process (pid,
host, start time; on Linux also its start time after boot and the boot id, so that a
pid reused later, or a host restarted since, is not taken for the run), and
:func:`unfinished_run` what became of it, read from the process table only (``/proc``
on Linux, else a signal 0), so that ``report`` and ``run`` can say whether such a run is
in progress, gone, or cannot be told.

Foundation (no imports of the package): the results, report and command modules use it.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict

__all__ = ["ProcessRecord", "UnfinishedRun", "process_record", "unfinished_run"]

_PROC = Path("/proc")  # Linux: /proc/PID/stat tells a live process from a zombie or a reuse


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state letter, start time in clock ticks after boot) of ``pid``; None: no process."""
    try:
        text = (_PROC / str(pid) / "stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    try:
        fields = text[text.rindex(")") + 2 :].split()  # after 'pid (comm) ': field 3 on
        return fields[0], int(fields[19])
    except (ValueError, IndexError):
        return None


def _boot_id() -> str | None:
    try:
        return (_PROC / "sys/kernel/random/boot_id").read_text(encoding="ascii").strip() or None
    except OSError:
        return None


class ProcessRecord(TypedDict, total=False):
    """A run's process, as its manifest's ``process`` holds it (:func:`process_record`)."""

    pid: int
    host: str
    started_utc: str
    start_ticks: int  # Linux: the process's start after boot, in clock ticks
    boot_id: str  # Linux: the kernel's boot id


def process_record() -> ProcessRecord:
    """The manifest's ``process`` of a run starting now: pid, host, start time.

    On Linux also the process's start time after boot and the boot id, so that a pid
    reused after the run died, or a host restarted since, is not taken for the run.
    """
    rec: ProcessRecord = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    stat = _proc_stat(os.getpid())
    if stat is not None:
        rec["start_ticks"] = stat[1]
    boot = _boot_id()
    if boot is not None:
        rec["boot_id"] = boot
    return rec


def _pid_state(pid: int, rec: Mapping[str, Any]) -> str:
    """'alive', 'gone' or 'unchecked': the process ``rec`` describes, on this host."""
    boot = _boot_id()
    if isinstance(rec.get("boot_id"), str) and boot is not None and rec["boot_id"] != boot:
        return "gone"  # the host restarted since
    if (_PROC / "self" / "stat").is_file():
        stat = _proc_stat(pid)
        if stat is None or stat[0] in ("Z", "X"):
            return "gone"  # no such process, or one that died and waits for its parent
        ticks = rec.get("start_ticks")
        if isinstance(ticks, int) and not isinstance(ticks, bool) and ticks != stat[1]:
            return "gone"  # the pid now belongs to a process started later
        return "alive"
    if os.name != "posix":
        return "unchecked"  # os.kill(pid, 0) is no probe on Windows: it sends CTRL_C_EVENT
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):
        return "gone"
    except PermissionError:
        return "alive"  # it exists, under another user
    except OSError:
        return "unchecked"
    return "alive"


@dataclass(frozen=True)
class UnfinishedRun:
    """A run whose manifest still says ``running``, and whether its process is alive.

    Attributes
    ----------
    state : {'alive', 'gone', 'elsewhere', 'unchecked', 'unrecorded'}
        'alive': the process that wrote the manifest runs on this host (the run is in
        progress); 'gone': it does not (killed or crashed before the final manifest);
        'elsewhere': it ran on another host, which this one cannot check; 'unchecked':
        this system offers no way to check; 'unrecorded': the manifest names no process
        (written before pneutrack recorded one).
    pid : int or None
    host : str or None
        The host that wrote the manifest.
    this_host : str
        The host asking.
    """

    state: str
    pid: int | None = None
    host: str | None = None
    this_host: str = ""

    @property
    def alive(self) -> bool:
        """The run is in progress on this host."""
        return self.state == "alive"

    @property
    def status(self) -> str:
        """How the run ended, short (a report's ``ended``)."""
        if self.state == "alive":
            return f"running: in progress (process {self.pid} on this host is alive)"
        if self.state == "gone":
            return (
                f"did not finish: process {self.pid} on host {self.host} is gone (killed or "
                "crashed) and its manifest still says running"
            )
        if self.state in ("elsewhere", "unchecked"):
            return (
                f"did not finish, or still running: its manifest says running, written by "
                f"process {self.pid} on host {self.host}, which cannot be checked from here"
            )
        return (
            "did not finish, or still running: its manifest says running and names no "
            "process to check"
        )

    def describe(self, where: str | Path, rows: int | None) -> str:
        """One line saying what became of the run in ``where``, with ``rows`` logged."""
        n = "the log's rows could not be counted" if rows is None else f"{rows} rows"
        n = "1 row" if rows == 1 else n
        if self.state == "alive":
            return (
                f"run in {where} is in progress: its manifest says running and process "
                f"{self.pid} on this host ({self.host}) is alive; "
                + (n if rows is None else f"{n} logged so far")
            )
        if self.state == "gone":
            what = (
                f"did not finish: its manifest still says running, and process {self.pid} "
                f"on host {self.host} is gone (killed or crashed)"
            )
        elif self.state == "elsewhere":
            what = (
                f"did not finish or is still going: its manifest still says running, and "
                f"process {self.pid} on host {self.host} cannot be checked from this host "
                f"({self.this_host})"
            )
        elif self.state == "unchecked":
            what = (
                f"did not finish or is still going: its manifest still says running, and "
                f"process {self.pid} cannot be checked on this system"
            )
        else:
            what = (
                "did not finish or is still going: its manifest still says running and "
                "names no process to check (an older pneutrack wrote it)"
            )
        logged = n if rows is None else f"{n} {'was' if rows == 1 else 'were'} logged"
        return f"run in {where} {what}; {logged}; the valves' last state is unknown"


def unfinished_run(manifest: Mapping[str, Any]) -> UnfinishedRun | None:
    """What became of a run whose ``manifest`` says ``running``; None for any other status.

    Reads the process table only (``/proc`` on Linux, else a signal 0): nothing is written.
    """
    if manifest.get("status") != "running":
        return None
    this = socket.gethostname()
    rec = manifest.get("process")
    rec = rec if isinstance(rec, Mapping) else {}
    pid, host = rec.get("pid"), rec.get("host")
    if not (isinstance(pid, int) and not isinstance(pid, bool) and pid > 0):
        return UnfinishedRun("unrecorded", this_host=this)
    if not isinstance(host, str):
        return UnfinishedRun("unrecorded", pid, this_host=this)
    if host != this:
        return UnfinishedRun("elsewhere", pid, host, this)
    return UnfinishedRun(_pid_state(pid, rec), pid, host, this)
