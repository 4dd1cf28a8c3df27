"""Running a controller against a rig in real time, safely.

- :mod:`~pneutrack.rig.interface`: the lifecycle and count-level I/O every back-end keeps.
- :mod:`~pneutrack.sensors`: counts <-> SI from the rig file's ``[sensors]``.
- :mod:`~pneutrack.rig.clock`: the monotonic wall clock and a fake clock for tests.
- :mod:`~pneutrack.rig.loop`: read -> interlocks -> step -> write on absolute deadlines.
- :mod:`~pneutrack.rig.safety`: interlocks and the reference rate limiter (``[safety]``).
- :mod:`~pneutrack.rig.log`: crash-proof chunked logs and the provisional manifest.
- back-ends: :mod:`~pneutrack.rig.sim` (in-process virtual rig), :mod:`~pneutrack.rig.udp_client`
  (a virtual rig in another process, docs/udp-protocol.md), :mod:`~pneutrack.rig.nidaqmx`
  (NI DAQ devices; not run on hardware).

Back-end modules are imported on demand (``nidaqmx`` needs the optional package).
"""

from __future__ import annotations

from pneutrack.rig.clock import Clock, FakeClock, MonotonicClock
from pneutrack.rig.interface import LifecycleState, RigBackend
from pneutrack.rig.loop import LoopResult, run_loop
from pneutrack.rig.safety import Interlocks, RefRateLimiter, Trip

__all__ = [
    "Clock",
    "FakeClock",
    "MonotonicClock",
    "LifecycleState",
    "RigBackend",
    "LoopResult",
    "run_loop",
    "Interlocks",
    "RefRateLimiter",
    "Trip",
]
