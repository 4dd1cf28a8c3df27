"""What the operator sees while a real-time run goes on: a status line once a second.

The hot loop (:func:`pneutrack.rig.loop.run_loop`) does one thing for it: after each
sample it stores the number of rows served in :attr:`LoopView.rows` (one attribute
assignment). Everything else happens in :class:`StatusLine`, a daemon thread that wakes
once a second, reads the rows served since its last line from the loop's preallocated
data array (rows the loop has finished and never writes again), and writes one line::

    run  t 12.00 of 30.00 s  e_x 0.412 mm  e_F 12.3 N (RMS, last 1.00 s)  late p99 35 us
         missed 0  interlocks armed

(one line; broken here for width)

``e_x = x_ref - x_meas`` and ``e_F = F_ref - F_meas`` are RMS values over the samples
served since the previous line (a short moving RMS, not the current sample's error, which
noise makes unreadable at 1 kHz); ``late p99`` is the 99th percentile of the wake-up
lateness over the same samples; ``missed`` counts every missed deadline since the start;
``interlocks`` says ``armed``, or ``watchdog n/N`` while deadlines are being missed in a
row (the watchdog trips at N).

The thread's work per line is a few numpy reductions over at most one second of samples
and one write (about 140 us of interpreter time on a loaded 2-CPU machine:
``benchmarks/bench_status_line.py``, which also measures the loop's lateness with and
without the line). It runs under normal scheduling even when the loop has SCHED_FIFO (it
drops its own inherited policy). It can take the interpreter lock only while the loop
sleeps between samples (the loop holds it while it computes and spins), so a line delays
the sample after it by at most that work, less than the 200 us that
:class:`~pneutrack.rig.clock.MonotonicClock` spins before each deadline.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from typing import TYPE_CHECKING, TextIO

import numpy as np

from pneutrack._types import LOOP_CHANNELS

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from pneutrack.rig.safety import Interlocks

__all__ = ["LoopView", "StatusLine", "format_status"]

_COL = {name: i for i, name in enumerate(LOOP_CHANNELS)}


class LoopView:
    """The rows a running loop has served, readable from another thread.

    :func:`~pneutrack.rig.loop.run_loop` sets :attr:`data` (its preallocated array,
    shape ``(n_planned, len(LOOP_CHANNELS))``), :attr:`interlocks` and :attr:`Ts` before
    the first sample and :attr:`rows` after every sample; rows ``[0, rows)`` are final.
    """

    __slots__ = ("rows", "data", "interlocks", "Ts", "planned")

    def __init__(self) -> None:
        self.rows = 0
        self.data: NDArray[np.float64] | None = None
        self.interlocks: Interlocks | None = None
        self.Ts = math.nan
        self.planned = 0


def format_status(
    t: float,
    duration: float,
    e_x: float,
    e_F: float,
    window: float,
    late_p99_us: float,
    missed: int,
    interlocks: str,
) -> str:
    """One status line (module docstring); e_x [m], e_F [N], window [s]."""
    return (
        f"run  t {t:.2f} of {duration:.2f} s  e_x {1e3 * e_x:.3f} mm  e_F {e_F:.1f} N "
        f"(RMS, last {window:.2f} s)  late p99 {late_p99_us:.0f} us  missed {missed}  "
        f"interlocks {interlocks}"
    )


class StatusLine:
    """A daemon thread writing :func:`format_status` lines about a :class:`LoopView`.

    Parameters
    ----------
    view : LoopView
        Filled by the loop.
    stream : text stream
        Where the lines go (``pneutrack run``: stderr).
    period : float
        Seconds between lines (wall time; default 1).

    Use as a context manager around the loop, or :meth:`start` and :meth:`stop`.
    """

    def __init__(self, view: LoopView, stream: TextIO, period: float = 1.0) -> None:
        if not period > 0:
            raise ValueError(f"period = {period}: must be > 0")
        self.view = view
        self.stream = stream
        self.period = float(period)
        self.lines = 0
        self._done = threading.Event()
        self._seen = 0
        self._missed = 0
        self._thread = threading.Thread(target=self._run, name="pneutrack-status", daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (no final line: ``run`` prints its own summary)."""
        self._done.set()
        if self._thread.is_alive():
            self._thread.join()

    def __enter__(self) -> StatusLine:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        # Inherited SCHED_FIFO (--rt-priority) is for the loop only.
        with contextlib.suppress(AttributeError, OSError):
            if os.sched_getscheduler(0) != os.SCHED_OTHER:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        while not self._done.wait(self.period):
            line = self.line()
            if line is not None:
                try:
                    print(line, file=self.stream, flush=True)
                except (OSError, ValueError):  # a closed terminal must not end the run
                    return
                self.lines += 1

    def line(self) -> str | None:
        """The line about the rows served since the previous call (None: no new rows)."""
        v = self.view
        data, rows = v.data, v.rows
        if data is None or rows <= self._seen:
            return None
        w = data[self._seen : rows]
        self._seen = rows
        e_x = float(np.sqrt(np.mean((w[:, _COL["x_ref"]] - w[:, _COL["x_meas"]]) ** 2)))
        e_F = float(np.sqrt(np.mean((w[:, _COL["F_ref"]] - w[:, _COL["F_meas"]]) ** 2)))
        late = float(np.percentile(w[:, _COL["lateness"]], 99)) * 1e6
        self._missed += int(w[:, _COL["missed"]].sum())
        t = float(w[-1, _COL["t"]])
        window = t - float(w[0, _COL["t"]]) + v.Ts
        ilk = v.interlocks
        state = "armed"
        if ilk is not None and ilk.consecutive_missed > 0:
            state = f"watchdog {ilk.consecutive_missed}/{ilk.safety.watchdog_missed}"
        return format_status(t, v.planned * v.Ts, e_x, e_F, window, late, self._missed, state)
