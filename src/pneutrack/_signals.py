"""Process signals as a stop request: SIGINT, SIGTERM and SIGHUP set a flag, not raise.

Below everything else (no imports of the package) so that ``pneutrack run`` can hold the
signals from its first line, before numpy, numba and the controller load.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

__all__ = ["STOP_SIGNALS", "StopRequest", "stop_on_signals", "install_early", "EARLY"]

STOP_SIGNALS = tuple(
    getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n)
)


class StopRequest:
    """The stop request the signal handlers of :func:`stop_on_signals` set.

    Attributes
    ----------
    requested : bool
        A signal arrived: stop at the next checkpoint (the loop reads it at the top of
        each sample).
    received : list of str
        Every signal received, by name, in order (the manifest records it).
    held : bool
        Set by :meth:`hold`: from then on a signal is only recorded, never raised.
    """

    __slots__ = ("requested", "received", "held")

    def __init__(self) -> None:
        self.requested = False
        self.received: list[str] = []
        self.held = False

    def hold(self) -> None:
        """From now on no signal raises KeyboardInterrupt: each is recorded, that is all.

        Called once a run has started writing its directory: what follows (the loop, whose
        every wait is bounded and which reads :attr:`requested` each sample, then the safe
        state, the last log chunk and the final manifest) must run to its end whatever
        arrives, or the manifest would be left saying ``running``.
        """
        self.held = True


#: Signals received before any :func:`stop_on_signals` was entered, by name, in order
#: (recorded by the handler :func:`install_early` installs at the start of the process).
EARLY: list[str] = []


def _early(signum: int, frame: object) -> None:
    EARLY.append(_name(signum))
    raise KeyboardInterrupt


def install_early() -> None:
    """At the very start of the command line: SIGINT, SIGTERM and SIGHUP raise
    KeyboardInterrupt (what SIGINT does by default) and are recorded in :data:`EARLY`.

    Between the process start and ``run``'s first line the package and the command
    modules load (about 0.2 s, longer on a loaded machine). A KeyboardInterrupt raised
    there ends the command with "interrupted"; one swallowed by a library (numba raises
    none through ctypes callbacks) is still in :data:`EARLY`, and the first
    :func:`stop_on_signals` starts with the stop already requested. SIGTERM and SIGHUP
    then end a command through its cleanup (e.g. reproduce's staging directory) instead
    of killing it outright. Main thread only; nothing is installed elsewhere.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    for sig in STOP_SIGNALS:
        signal.signal(sig, _early)


def _name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


@contextlib.contextmanager
def stop_on_signals(stop: StopRequest | None = None) -> Iterator[StopRequest]:
    """SIGINT, SIGTERM and SIGHUP set a stop request instead of raising.

    The real-time loop reads the request at the top of each sample; ``pneutrack run``
    holds the signals from its first line, so that a signal during the slow start-up
    (numba loading code, where a KeyboardInterrupt raised inside a ctypes callback is
    swallowed) is kept and honoured at the next checkpoint. Nested uses share ``stop``.

    Yields the request the loop reads. A signal raising KeyboardInterrupt between any two
    bytecodes could land after a row was counted and before it was logged, so the log and
    the manifest's sample count would disagree; deferred to the top of a cycle, the stop
    comes after a complete row (at most one Ts later, or when a blocking read returns).
    Until :meth:`StopRequest.hold`, a second signal raises KeyboardInterrupt at once (a
    way out of a start-up that hangs, e.g. a device that does not answer); after it,
    every signal is only recorded in :attr:`StopRequest.received`. Outside the main thread
    (where signal handlers cannot be set) nothing is installed.
    """
    flag = stop if stop is not None else StopRequest()
    if EARLY and not flag.received:
        # A signal arrived during start-up, before any handler of ours held it.
        flag.received.extend(EARLY)
        flag.requested = True
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def request(signum: int, frame: object) -> None:
        flag.received.append(_name(signum))
        if flag.requested and not flag.held:
            raise KeyboardInterrupt
        flag.requested = True

    old = {sig: signal.signal(sig, request) for sig in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
