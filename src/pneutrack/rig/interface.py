"""The rig interface: one lifecycle and one count-level I/O contract for every back-end.

Lifecycle (after ros2_control's hardware interface)::

    UNCONFIGURED --configure()--> INACTIVE --activate()--> ACTIVE
         ^                         |  ^                       |
         +--------close()----------+  +----deactivate()-------+
                                   ^                          |
                                   +------- FAULT <-----------+  (any error or interlock)

- ``read(k)`` returns the raw A/D counts ``(c_F, c_x)`` of sample ``k``, allowed while
  INACTIVE or ACTIVE. Converter back-ends return integers; float back-ends may return
  NaN, which the loop's plausibility interlock catches.
- ``write((c_a, c_b))`` applies raw D/A counts; it is refused (:class:`RigFault`) unless
  the rig is ACTIVE, and counts outside ``[0, 2^da_bits - 1]`` are refused too.
- ``activate()`` and ``deactivate()`` both command the safe state first; every fault
  (an exception in a back-end call, or :meth:`RigBackend.fault` called by an interlock)
  commands the safe state *before anything else* and leaves the rig in FAULT, where
  writes are refused until it is deactivated and activated again.
- The safe state is both valves at the centre count (5 V on the paper's rig): a 5/3
  proportional valve closes all ports there, so the cylinders hold still.
- A :class:`RigBackend` is a context manager: ``with backend:`` configures and activates,
  and on *every* exit path (normal end, exception, Ctrl-C) commands the safe state,
  deactivates and closes.

A back-end implements only the ``_on_*`` hooks and ``_read_counts`` / ``_write_counts``;
the base class enforces the lifecycle and the safe state.
"""

from __future__ import annotations

import enum
import math
from abc import ABC, abstractmethod
from types import TracebackType

import numpy as np
from numpy.typing import NDArray

from pneutrack._types import JSON, JsonDict
from pneutrack.errors import RigFault
from pneutrack.rig.clock import Clock
from pneutrack.sensors import Calibration

__all__ = ["LifecycleState", "RigBackend", "TRUTH_CHANNELS"]

#: What :meth:`RigBackend.truth` fills: true outputs and chamber pressures [N, m, Pa].
TRUTH_CHANNELS = ("F", "x", "P_a1", "P_a2", "P_b1", "P_b2")


class LifecycleState(enum.Enum):
    """States of a rig back-end."""

    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FAULT = "fault"
    FINALIZED = "finalized"


class RigBackend(ABC):
    """Base class of every rig back-end (module docstring for the contract).

    Parameters
    ----------
    calibration : Calibration
        Counts <-> SI of the rig file; gives the safe (centre) count and the D/A range.

    Attributes
    ----------
    state : LifecycleState
    command_counts : tuple of int
        The D/A counts the device last took (the centre after a safe-state command that
        succeeded; unchanged by one that failed).
    events : list of dict
        Lifecycle transitions, safe-state commands and faults, in order.
    """

    #: Short name written into the manifest.
    name = "rig"
    #: True if :meth:`truth` returns the plant's true outputs (a simulated rig).
    has_truth = False

    def __init__(self, calibration: Calibration) -> None:
        self.calibration = calibration
        self.state = LifecycleState.UNCONFIGURED
        c = calibration.centre_counts
        self.command_counts: tuple[int, int] = (c, c)
        self.events: list[JsonDict] = []  # JSON-ready lifecycle events
        self.fault_reason: str | None = None

    # --- hooks a back-end implements -----------------------------------------------------
    def _on_configure(self) -> None:  # noqa: B027 - optional hook
        """Open the device (sockets, tasks); no output may move yet."""

    def _on_activate(self) -> None:  # noqa: B027 - optional hook
        """Prepare to run (after the safe state has been commanded)."""

    def _on_deactivate(self) -> None:  # noqa: B027 - optional hook
        """Stop running (after the safe state has been commanded)."""

    def _on_close(self) -> None:  # noqa: B027 - optional hook
        """Release the device."""

    @abstractmethod
    def _read_counts(self, k: int) -> tuple[float, float]:
        """A/D counts (c_F, c_x) of sample k."""

    @abstractmethod
    def _write_counts(self, ca: int, cb: int) -> None:
        """Apply D/A counts (valve a, valve b)."""

    def _write_safe(self, c: int) -> None:
        """Command both valves to the centre count ``c`` (default: a normal write)."""
        self._write_counts(c, c)

    def truth(self, out: NDArray[np.float64]) -> None:
        """Fill ``out`` (6,) with :data:`TRUTH_CHANNELS` now; NaN where unknown."""
        out[:] = math.nan

    def pacing_clock(self) -> Clock | None:
        """The clock of a device that paces the loop itself (a hardware sample clock), or
        None: the loop then keeps time on the computer's clock. Valid after configure."""
        return None

    def counters(self) -> dict[str, int]:
        """Back-end statistics for the manifest (frames dropped, ...)."""
        return {}

    # --- lifecycle -----------------------------------------------------------------------
    def _event(self, what: str, **info: JSON) -> None:
        self.events.append({"event": what, **info})

    def configure(self) -> None:
        """UNCONFIGURED -> INACTIVE: open the device."""
        if self.state not in (LifecycleState.UNCONFIGURED, LifecycleState.FINALIZED):
            raise RigFault(f"{self.name}: configure() in state {self.state.value}")
        try:
            self._on_configure()
        except RigFault:
            raise
        except Exception as exc:
            raise RigFault(f"{self.name}: configure failed: {exc}") from exc
        self.state = LifecycleState.INACTIVE
        self._event("configured")

    def activate(self) -> None:
        """INACTIVE -> ACTIVE: safe state first, then accept writes."""
        if self.state is not LifecycleState.INACTIVE:
            raise RigFault(f"{self.name}: activate() in state {self.state.value} (need inactive)")
        self.safe_state("activate")
        try:
            self._on_activate()
        except Exception as exc:
            self.fault(f"activate failed: {exc}")
            raise RigFault(f"{self.name}: activate failed: {exc}") from exc
        self.fault_reason = None
        self.state = LifecycleState.ACTIVE
        self._event("activated")

    def deactivate(self) -> None:
        """ACTIVE or FAULT -> INACTIVE: safe state first, then stop."""
        if self.state not in (LifecycleState.ACTIVE, LifecycleState.FAULT):
            return
        self.safe_state("deactivate")
        try:
            self._on_deactivate()
        finally:
            self.state = LifecycleState.INACTIVE
            self._event("deactivated")

    def close(self) -> None:
        """Any state -> FINALIZED (deactivating first); idempotent."""
        if self.state is LifecycleState.FINALIZED:
            return
        try:
            if self.state in (LifecycleState.ACTIVE, LifecycleState.FAULT):
                self.deactivate()
        finally:
            if self.state is not LifecycleState.UNCONFIGURED:
                self._on_close()
            self.state = LifecycleState.FINALIZED
            self._event("closed")

    # --- I/O -----------------------------------------------------------------------------
    def read(self, k: int) -> tuple[float, float]:
        """A/D counts (c_F, c_x) of sample ``k``.

        Raises
        ------
        RigFault
            The rig is not configured, or the back-end failed (the safe state has then
            been commanded and the rig is in FAULT).
        """
        if self.state not in (LifecycleState.ACTIVE, LifecycleState.INACTIVE):
            raise RigFault(f"{self.name}: read() in state {self.state.value}")
        try:
            return self._read_counts(k)
        except Exception as exc:
            msg = exc.args[0] if isinstance(exc, RigFault) and exc.args else f"read failed: {exc!r}"
            self.fault(str(msg))
            raise RigFault(f"{self.name}: {msg}") from exc

    def write(self, counts: tuple[int, int]) -> None:
        """Apply D/A counts (c_a, c_b).

        Raises
        ------
        RigFault
            Not ACTIVE (write refused), counts out of range, or the back-end failed
            (the safe state has then been commanded and the rig is in FAULT).
        """
        if self.state is not LifecycleState.ACTIVE:
            raise RigFault(f"{self.name}: write refused: rig is {self.state.value}, not active")
        ca, cb = counts
        top = self.calibration.da_top
        if not (0 <= ca <= top and 0 <= cb <= top):
            self.fault(f"D/A counts {counts} outside [0, {top}]")
            raise RigFault(f"{self.name}: D/A counts {counts} outside [0, {top}]")
        try:
            self._write_counts(ca, cb)
        except Exception as exc:
            msg = (
                exc.args[0] if isinstance(exc, RigFault) and exc.args else f"write failed: {exc!r}"
            )
            self.fault(str(msg))
            raise RigFault(f"{self.name}: {msg}") from exc
        self.command_counts = (ca, cb)

    def safe_state(self, why: str) -> bool:
        """Command both valves to centre now; returns False if the device did not take it.

        Never raises: it runs on error paths, where the first error must survive.
        """
        c = self.calibration.centre_counts
        if self.state in (LifecycleState.UNCONFIGURED, LifecycleState.FINALIZED):
            return False
        try:
            self._write_safe(c)
        except Exception as exc:  # noqa: BLE001 - best effort by design
            # command_counts keeps the last counts the device did take: the manifest's
            # final_command_counts must not claim a centre that was never confirmed.
            self._event("safe_state_failed", why=why, error=repr(exc))
            return False
        self.command_counts = (c, c)
        self._event("safe_state", why=why)
        return True

    def fault(self, reason: str) -> None:
        """Safe state first, then FAULT (writes refused until re-activated)."""
        self.safe_state(f"fault: {reason}")
        if self.state in (LifecycleState.ACTIVE, LifecycleState.INACTIVE):
            self.state = LifecycleState.FAULT
        self.fault_reason = reason
        self._event("fault", reason=reason)

    # --- context manager -----------------------------------------------------------------
    def __enter__(self) -> RigBackend:
        try:
            if self.state in (LifecycleState.UNCONFIGURED, LifecycleState.FINALIZED):
                self.configure()
            if self.state is LifecycleState.INACTIVE:
                self.activate()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None:
            # Safe state before anything else, even before deactivate's own bookkeeping.
            self.safe_state(f"exit: {exc_type.__name__}")
        self.close()
