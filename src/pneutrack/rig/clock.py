"""Clocks for the real-time loop: a monotonic wall clock and a fake one for tests.

The loop only ever asks a clock two things, in integer nanoseconds: what time it is
(:meth:`Clock.now_ns`) and to return no earlier than an absolute deadline
(:meth:`Clock.sleep_until_ns`). Deadlines are absolute (t_k = t_0 + k Ts), so the errors
of one wake-up never accumulate into the next (the ros2_control loop does the same).

:class:`MonotonicClock` sleeps with :func:`time.sleep` until ``spin_ns`` before the
deadline (the kernel's timer slack and scheduling make a sleep overshoot by some tens of
microseconds) and busy-waits on :func:`time.perf_counter_ns` for the rest.
:class:`FakeClock` never sleeps: waiting moves its time to the deadline, and tests move
it further with :meth:`FakeClock.advance` to emulate slow computation (simple-pid's
injectable clock, without sleeping on the real clock in tests).
"""

from __future__ import annotations

import ctypes
import os
import platform
import resource
import sys
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "MonotonicClock", "FakeClock", "request_realtime_priority", "lock_memory"]


@runtime_checkable
class Clock(Protocol):
    """What the loop needs from a clock (integer nanoseconds, monotonic)."""

    #: True when the clock is the wall clock (timing statistics are meaningful).
    realtime: bool

    def now_ns(self) -> int:
        """Current time [ns], monotonic, arbitrary origin."""
        ...

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Return at or after ``deadline_ns`` (immediately if it has passed)."""
        ...


class MonotonicClock:
    """The wall clock: :func:`time.perf_counter_ns`, sleep then spin up to each deadline.

    Parameters
    ----------
    spin_ns : int
        Busy-wait this long before each deadline instead of sleeping [ns]
        (default 200 us: longer than the sleep overshoot seen on Linux with the
        default 50 us timer slack, short enough to leave the CPU idle ~80 % at 1 kHz).
    """

    realtime = True

    def __init__(self, spin_ns: int = 200_000) -> None:
        if spin_ns < 0:
            raise ValueError(f"spin_ns = {spin_ns}: must be >= 0")
        self.spin_ns = int(spin_ns)

    def now_ns(self) -> int:
        """:func:`time.perf_counter_ns` (CLOCK_MONOTONIC on Linux)."""
        return time.perf_counter_ns()

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Sleep until ``spin_ns`` before the deadline, then spin to it."""
        now = time.perf_counter_ns
        remaining = deadline_ns - now()
        if remaining > self.spin_ns:
            time.sleep((remaining - self.spin_ns) * 1e-9)
        while now() < deadline_ns:
            pass


class FakeClock:
    """A clock that only moves when told to: deterministic timing for tests.

    ``sleep_until_ns`` jumps to the deadline (never backwards); ``advance`` adds time,
    e.g. from inside a test back-end to emulate a slow read.

    Parameters
    ----------
    start_ns : int
        Initial time [ns].
    """

    realtime = False

    def __init__(self, start_ns: int = 0) -> None:
        self.t_ns = int(start_ns)

    def now_ns(self) -> int:
        """The fake time [ns]."""
        return self.t_ns

    def sleep_until_ns(self, deadline_ns: int) -> None:
        """Jump to the deadline if it is in the future."""
        if deadline_ns > self.t_ns:
            self.t_ns = int(deadline_ns)

    def advance(self, dt_ns: int) -> None:
        """Move time forward by ``dt_ns`` >= 0 [ns]."""
        if dt_ns < 0:
            raise ValueError(f"dt_ns = {dt_ns}: a monotonic clock cannot go back")
        self.t_ns += int(dt_ns)


def request_realtime_priority(priority: int) -> str:
    """Ask the OS to run this process under SCHED_FIFO at ``priority`` (1-99, Linux).

    Called explicitly by the CLI (``pneutrack run --rt-priority N``), never implicitly.
    Threads created afterwards (the log writer) inherit the policy. On a shared machine a
    FIFO process preempts everything of lower priority on its CPU while it spins; the
    loop spins at most ``spin_ns`` per period, so it leaves the CPU idle most of the time.

    Returns
    -------
    str
        What was obtained, e.g. ``'SCHED_FIFO 50'`` or ``'SCHED_OTHER (refused: ...)'``.
    """
    if not 1 <= priority <= 99:
        raise ValueError(f"priority = {priority}: allowed 1..99")
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        return "default scheduling (SCHED_FIFO not available on this OS)"
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return f"SCHED_OTHER (SCHED_FIFO refused: {exc})"
    return f"SCHED_FIFO {priority}"


def _mcl_flags() -> int:
    """MCL_CURRENT | MCL_FUTURE of <sys/mman.h> for this Linux architecture."""
    if platform.machine().startswith(("ppc", "sparc", "alpha")):
        return 0x2000 | 0x4000
    return 1 | 2  # x86, arm, aarch64, riscv, mips, s390 (the asm-generic values)


def _libc_mlockall(flags: int) -> int:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(ctypes.c_int(flags)) != 0:
        return ctypes.get_errno()
    return 0


def lock_memory(
    mlockall: Callable[[int], int] | None = None,
    memlock_limit: int | None = None,
    privileged: bool | None = None,
) -> tuple[bool, str]:
    """Lock the process's pages in RAM: ``mlockall(MCL_CURRENT | MCL_FUTURE)`` (Linux).

    Called by ``pneutrack run --rt-priority N`` with the scheduling request: a page that
    has to be faulted in (swapped out, or touched for the first time) stalls the loop for
    as long as the disk takes. It is attempted only where it cannot turn into a failure
    later: with ``MCL_FUTURE`` every later allocation must be locked too, so beyond
    ``RLIMIT_MEMLOCK`` an unprivileged process would see allocations fail in the middle of
    a run. Without CAP_IPC_LOCK (approximated by an effective uid of 0) and with a finite
    limit it is therefore not attempted, and the reason is returned.

    Parameters
    ----------
    mlockall : callable, optional
        ``flags -> errno`` (0 on success); default: libc's ``mlockall`` through ctypes.
    memlock_limit : int, optional
        The soft ``RLIMIT_MEMLOCK`` [bytes], ``resource.RLIM_INFINITY`` for none;
        default: the process's.
    privileged : bool, optional
        Whether the process may lock beyond the limit; default: effective uid 0.

    Returns
    -------
    (bool, str)
        Whether the memory is locked, and what happened in one phrase for the manifest.
    """
    if not sys.platform.startswith("linux"):
        return False, f"not locked: mlockall is not used on {sys.platform}"
    if privileged is None:
        privileged = os.geteuid() == 0
    if memlock_limit is None:
        memlock_limit = resource.getrlimit(resource.RLIMIT_MEMLOCK)[0]
    if not privileged and memlock_limit != resource.RLIM_INFINITY:
        return False, (
            f"not locked: RLIMIT_MEMLOCK is {memlock_limit} bytes and the process has no "
            "CAP_IPC_LOCK (ulimit -l unlimited, or run as a user allowed to lock memory)"
        )
    call = mlockall if mlockall is not None else _libc_mlockall
    err = call(_mcl_flags())
    if err != 0:
        return False, f"not locked: mlockall(MCL_CURRENT|MCL_FUTURE) refused: {os.strerror(err)}"
    return True, "locked (mlockall MCL_CURRENT|MCL_FUTURE)"
