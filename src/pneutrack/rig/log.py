"""Logs that survive a crash: CSV rows appended in fsync'ed chunks while the loop runs.

The real-time thread formats one row per sample (``repr`` of each float: shortest
round-trip text, a few microseconds) and every ``chunk`` rows hands the text to a writer
thread that appends it to the file, flushes and calls :func:`os.fsync`. The writer spends
its time in system calls that release the GIL, so disk latency never reaches the loop.
Whatever is on disk is a valid CSV up to the last complete chunk; a process killed in the
middle of a write leaves at most one cut-short last line, which
:func:`pneutrack.results.read_log_csv` drops.

A log that cannot be written (disk full, an I/O error) must not let the rig run on
blind: the writer thread stores the error in :attr:`ChunkedLog.error` (one attribute the
loop reads at the top of every sample, no lock) and from then on discards data, so that
:func:`pneutrack.rig.loop.run_loop` centres the valves and ends the run with the status
``log failure: <error>`` at the next sample.

The manifest follows the same rule: :class:`RunRecorder` writes a provisional
``manifest.json`` with ``status: "running"`` before the first sample and the final one
(``completed``, ``tripped: <interlock>``, ``interrupted``, ``rig fault: ...``,
``log failure: ...``) at the end, each atomically (:func:`pneutrack.results.write_json`).
Both name the process writing them (``process``: pid, host, start time;
:func:`pneutrack._process.process_record`), so that a manifest left saying ``running`` by
a killed process can be told from one whose run is still going
(:func:`pneutrack._process.unfinished_run`).
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pneutrack._process import process_record
from pneutrack._types import JsonDict
from pneutrack.errors import PneutrackError
from pneutrack.results import write_json

__all__ = ["ChunkedLog", "LogFailure", "RunRecorder"]


class LogFailure(PneutrackError, OSError):
    """The crash-proof log could not be written (disk full, I/O error, ...)."""


# float.__repr__ also formats numpy float64 (a float subclass) as plain text ('1.5', 'nan').
_float_repr = float.__repr__


class ChunkedLog:
    """Append-only CSV log written in fsync'ed chunks from a background thread.

    Parameters
    ----------
    path : str or Path
        The CSV file (created or truncated; the header is written and synced at once).
    channels : sequence of str
        Column names (the header).
    chunk : int
        Rows per write + fsync (default 100: 0.1 s of data at 1 kHz).
    fsync : bool
        Call :func:`os.fsync` after each chunk (default True).

    Raises
    ------
    LogFailure
        The header cannot be written (disk full, ...): before the first sample.
    """

    def __init__(
        self, path: str | Path, channels: Sequence[str], chunk: int = 100, fsync: bool = True
    ) -> None:
        if chunk < 1:
            raise ValueError(f"chunk = {chunk}: must be >= 1")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.channels = tuple(channels)
        self.chunk = int(chunk)
        self.fsync = fsync
        self.rows_written = 0
        self.rows_queued = 0
        # Set once, by the writer thread, when a write or fsync fails; read without a lock
        # (a reference assignment is atomic). error_reported: the caller has reported it
        # (run_loop's status), so close() does not raise it a second time.
        self.error: BaseException | None = None
        self.error_reported = False
        self._pending: list[str] = []
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            self._write_now((",".join(self.channels) + "\n").encode("utf-8"), 0)
        except OSError as exc:  # a full disk refuses the header already: before any sample
            os.close(self._fd)
            raise LogFailure(f"{self.path}: {exc}") from exc
        self._queue: queue.SimpleQueue[tuple[bytes, int] | threading.Event | None] = (
            queue.SimpleQueue()
        )
        self._thread = threading.Thread(target=self._writer, name="pneutrack-log", daemon=True)
        self._thread.start()
        self._closed = False

    def _write_now(self, data: bytes, rows: int) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        if self.fsync:
            os.fsync(self._fd)
        self.rows_written += rows

    def _writer(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if isinstance(item, threading.Event):
                item.set()
                continue
            if self.error is not None:
                continue  # failed: discard, but keep answering sync() and close()
            try:
                self._write_now(*item)
            except BaseException as exc:  # noqa: BLE001 - read by the loop, raised by close()
                self.error = exc

    def failure(self) -> LogFailure | None:
        """The writer's error as a :class:`LogFailure` naming the file, or None."""
        err = self.error
        if err is None:
            return None
        return LogFailure(f"{self.path}: {err}")

    def append(self, row: Sequence[float]) -> None:
        """Add one row (len(channels) floats, not ints); a full chunk is queued for writing."""
        self._pending.append(",".join(map(_float_repr, row)))
        if len(self._pending) >= self.chunk:
            self.flush()

    def flush(self) -> None:
        """Queue the pending rows now (without waiting for the disk)."""
        if self._pending:
            n = len(self._pending)
            self._queue.put((("\n".join(self._pending) + "\n").encode("utf-8"), n))
            self.rows_queued += n
            self._pending = []

    def sync(self, timeout: float = 5.0) -> bool:
        """Queue the pending rows and wait until the writer has handled them.

        True when it did within ``timeout``: the rows are on disk unless :attr:`error`
        is set.
        """
        self.flush()
        done = threading.Event()
        self._queue.put(done)
        return done.wait(timeout)

    def close(self) -> None:
        """Write what is pending, wait for the writer, close the file; idempotent.

        Raises
        ------
        LogFailure
            The writer thread failed (disk full, ...) and :attr:`error_reported` is False.
        """
        if self._closed:
            return
        self._closed = True
        self.flush()
        self._queue.put(None)
        self._thread.join()
        os.close(self._fd)
        failure = self.failure()
        if failure is not None and not self.error_reported:
            raise failure from self.error

    def __enter__(self) -> ChunkedLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RunRecorder:
    """The manifest of a run in progress: provisional at start, final at the end.

    Parameters
    ----------
    out : str or Path
        Run directory.
    manifest : mapping
        The manifest's fixed part (from :func:`pneutrack.results.make_manifest`).
    """

    def __init__(self, out: str | Path, manifest: Mapping[str, Any]) -> None:
        self.dir = Path(out)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.manifest = dict(manifest)

    def start(self) -> None:
        """Write ``manifest.json`` with ``status: "running"`` and this ``process``."""
        self.manifest.setdefault("process", process_record())
        write_json(self.dir / "manifest.json", {**self.manifest, "status": "running"})

    def finish(self, status: str, **extra: Any) -> JsonDict:
        """Write the final manifest with ``status`` and ``extra``; returns it."""
        man = {**self.manifest, **extra, "status": status}
        write_json(self.dir / "manifest.json", man)
        return man
