"""The real-time loop: read -> interlocks -> controller step -> write, on absolute deadlines.

One sample k, at the deadline d_k = t_start + k Ts of an injected monotonic clock::

    sleep until d_k                       lateness_k = wake-up time - d_k
    (c_F, c_x) = rig.read(k)              raw A/D counts
    (F_meas, x_meas) = calibration(c)     the arithmetic of pneutrack.sensors.measure
    interlocks: NaN, range, soft x, |F|, stuck      a trip: safe state, stop
    r_k = rate_limit(F_ref_k, x_ref_k)    starts from the first measurement
    w_k = (r_k - (F0, x0), y_k - (F0, x0))
    u_k = controller.step(w_k)            the same object and kernel simulate() steps
    rig.write(D/A counts of u_k)          compute_k = end - wake-up time
    missed deadlines -> watchdog

With :class:`~pneutrack.rig.sim.SimBackend` and a :class:`~pneutrack.rig.clock.FakeClock`
the log equals :func:`pneutrack.sim.simulate` on the same plant, controller, references
and seed to round-off (the loop's tests check it), provided the reference rate limiter does
not act (set ``[safety] ref_rate_x``, ``ref_rate_F`` high).

Overrun policy (what happens when a cycle ends after the next deadline):

``'skip'`` (default, as ros2_control)
    Drop every deadline that has already passed and wait for the next future one. Each
    dropped deadline is a *missed deadline*; the controller is stepped once for the next
    sample it serves (its Ts is a design constant, so this is a disturbance, not a
    re-timing), and simulated rigs hold the last command over the skipped samples. The
    loop never runs behind the clock.
``'catch-up'``
    Serve every deadline, late ones back to back without sleeping, until back on time.
    A cycle that starts more than one Ts after its deadline is a missed deadline. Every
    sample is served, but readings are taken late, which a hardware plant sees as delay.

Either way ``watchdog_missed`` consecutive missed deadlines trip the watchdog.

A log that cannot be written ends the run like a trip: the writer thread of the
:class:`~pneutrack.rig.log.ChunkedLog` sets its ``error`` and the loop, which reads that one
attribute at the top of every sample, centres the valves (``backend.fault``) and stops
with the status ``log failure: <file>: <error>`` at the first sample that starts after the
failure. A run that served every sample syncs its log before it reports ``completed``.

Log rows are the samples served: :data:`pneutrack._types.CHANNELS` then the timing columns
:data:`TIMING_CHANNELS` (``lateness`` and ``compute_time`` in s, ``missed`` = deadlines
dropped after this sample under 'skip', or 1 for a sample served more than Ts late under
'catch-up'). For back-ends that cannot know the true plant outputs (udp without its truth
block, nidaqmx) the ``F`` and ``x`` columns repeat the measurements and the pressures are
NaN; the manifest's ``true_outputs`` says which.
"""

from __future__ import annotations

import gc
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pneutrack._signals import StopRequest, stop_on_signals
from pneutrack._types import (
    ENDED_COMPLETED,
    ENDED_INTERRUPTED,
    ENDED_LOG_FAILURE,
    ENDED_RIG_FAULT,
    ENDED_TRIPPED,
    LOOP_CHANNELS,
    OVERRUN_POLICIES,
    JsonDict,
)
from pneutrack.discrete import StateSpaceController
from pneutrack.errors import ParameterError, RigFault
from pneutrack.params import RigParams
from pneutrack.results import SimResult, TimingStats, timing_stats
from pneutrack.rig.clock import Clock, MonotonicClock
from pneutrack.rig.interface import LifecycleState, RigBackend
from pneutrack.rig.log import ChunkedLog, LogFailure
from pneutrack.rig.safety import Interlocks, RefRateLimiter, Trip
from pneutrack.rig.status import LoopView

__all__ = [
    "LoopResult",
    "run_loop",
]

Array = NDArray[np.float64]


_N = len(LOOP_CHANNELS)
_LOG_SYNC_TIMEOUT = 5.0  # [s] for the last chunk after the last sample


@dataclass
class LoopResult:
    """What a loop run produced and how it ended.

    Attributes
    ----------
    data : ndarray, shape (n_served, len(channels))
        One row per sample served, columns ``channels`` (:data:`LOOP_CHANNELS`), SI.
    status : str
        'completed', 'tripped: <interlock>', 'interrupted', 'rig fault: <reason>' or
        'log failure: <file>: <error>'.
    trip : Trip or None
        The interlock that stopped the run.
    samples_planned : int
    timing : TimingStats
        :func:`pneutrack.results.timing_stats` of the served samples.
    interlocks : dict
        Limits in force, trips, samples changed by the reference rate limiter.
    backend : dict
        Back-end name, counters and lifecycle events.
    log_failure : dict or None
        When the log could not be written: the error and the rows the log holds on disk
        (fewer than the samples served). Also after a trip, rig fault or Ctrl-C, whose
        status it leaves as it is.
    """

    data: Array
    status: str
    trip: Trip | None
    samples_planned: int
    timing: TimingStats
    interlocks: dict[str, Any]  # JSON-ready: limits, trips, rate-limited samples
    backend: dict[str, Any]  # JSON-ready: name, counters, lifecycle events
    channels: tuple[str, ...] = LOOP_CHANNELS
    meta: dict[str, Any] = field(default_factory=dict)
    log_failure: dict[str, Any] | None = None  # JSON-ready: error, rows on disk

    def __getitem__(self, name: str) -> Array:
        return self.data[:, self.channels.index(name)]

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def to_sim_result(self) -> SimResult:
        """The same samples as a :class:`pneutrack.results.SimResult` (all columns)."""
        return SimResult(self.data, {**self.meta, "status": self.status}, self.channels)

    def summary(self) -> JsonDict:
        """Manifest-ready summary (status, timing, interlocks, back-end)."""
        return {
            "status": self.status,
            "samples": len(self),
            "samples_planned": self.samples_planned,
            "timing": self.timing.to_dict(),
            "interlocks": self.interlocks,
            "backend": self.backend,
            **({"log_failure": self.log_failure} if self.log_failure is not None else {}),
        }


def run_loop(
    backend: RigBackend,
    controller: StateSpaceController,
    references: Array,
    *,
    rig: RigParams,
    clock: Clock | None = None,
    perf_ns: Callable[[], int] | None = None,
    overrun: str = "skip",
    interlocks: Interlocks | None = None,
    log: ChunkedLog | None = None,
    start_delay: float | None = None,
    reset_controller: bool = True,
    on_sample: Callable[[int], None] | None = None,
    stop: StopRequest | None = None,
    view: LoopView | None = None,
) -> LoopResult:
    """Run ``controller`` against ``backend`` for ``len(references)`` samples.

    Parameters
    ----------
    backend : RigBackend
        Configured and activated here if it is not active yet (and then closed at the
        end); an active back-end is left deactivated (safe state) but open.
    controller : StateSpaceController
        Stepped once per served sample; reset to zero state first unless
        ``reset_controller`` is False.
    references : ndarray, shape (n, 2)
        Absolute (F_ref [N], x_ref [m]) at t_k = k Ts.
    rig : RigParams
        Operating point, ``[timing] Ts`` and the ``[safety]`` limits.
    clock : Clock, optional
        Deadline clock; default :class:`~pneutrack.rig.clock.MonotonicClock`.
    perf_ns : callable, optional
        Clock for compute times [ns]; default ``clock.now_ns``.
    overrun : {'skip', 'catch-up'}
        Overrun policy (module docstring).
    interlocks : Interlocks, optional
        Default: from ``rig.safety``.
    log : ChunkedLog, optional
        Receives every row as it is produced (crash-proof log); closed by the caller. A
        write failure ends the run (status 'log failure: ...', valves centred) and is
        marked reported, so that ``log.close()`` does not raise it again.
    start_delay : float, optional
        Time from the call to the first deadline [s] (default one Ts).
    on_sample : callable, optional
        Called with k after each served sample (tests use it to inject faults).
    stop : StopRequest, optional
        A stop request shared with the caller's own signal handlers (set during start-up:
        the loop then stops at its first sample, valves centred). Default: a new one.
        SIGINT, SIGTERM and SIGHUP set it; it is held (:meth:`StopRequest.hold`) for the
        whole call, so a second signal never cuts the safe state short.
    view : LoopView, optional
        Receives the data array, the interlocks and, after every sample, the rows served,
        for a :class:`~pneutrack.rig.status.StatusLine` in another thread.

    Returns
    -------
    LoopResult
        Also for trips, rig faults, log failures and Ctrl-C (``status`` says which).

    Raises
    ------
    ParameterError
        Bad references, policy or controller period.
    """
    refs = np.ascontiguousarray(np.asarray(references, dtype=np.float64))
    if refs.ndim != 2 or refs.shape[1] != 2 or refs.shape[0] < 1:
        raise ParameterError(f"references must have shape (n, 2) with n >= 1, got {refs.shape}")
    if not np.all(np.isfinite(refs)):
        raise ParameterError("references contain NaN or infinite values")
    if overrun not in OVERRUN_POLICIES:
        raise ParameterError(f"overrun policy {overrun!r}: allowed {', '.join(OVERRUN_POLICIES)}")
    Ts = rig.timing.Ts
    if abs(controller.Ts - Ts) > 1e-12 * Ts:
        raise ParameterError(f"controller Ts = {controller.Ts} s differs from [timing] Ts = {Ts} s")
    clk: Clock = clock if clock is not None else MonotonicClock()
    perf = perf_ns if perf_ns is not None else clk.now_ns
    ilk = (
        interlocks
        if interlocks is not None
        else Interlocks(rig.safety, backend.calibration, rig.valve.u_max, rig.paper, Ts)
    )
    ilk.reset()
    limiter = RefRateLimiter(rig.safety.ref_rate_F, rig.safety.ref_rate_x, Ts)
    if reset_controller:
        # Warm up the compiled step (the first call loads numba code), then start at zero.
        controller.step(np.zeros(4))
        controller.reset()
    n = refs.shape[0]
    data = np.empty((n, _N))
    own = backend.state is not LifecycleState.ACTIVE
    trip: Trip | None = None
    status = ENDED_COMPLETED
    log_failure: dict[str, Any] | None = None
    progress = view if view is not None else LoopView()
    progress.rows = 0
    progress.data = data
    progress.interlocks = ilk
    progress.Ts = Ts
    progress.planned = n
    gc_was_enabled = gc.isenabled()
    # Collect before the valves go live: a full collection can take tens of ms, which
    # between activate and the first write would eat into a hardware watchdog's timeout.
    gc.collect()
    # Signals are held from here to the return: the loop stops at the top of the next
    # sample after one, and nothing (a second Ctrl-C included) cuts the safe state short.
    with stop_on_signals(stop) as flag:
        flag.hold()
        try:
            if own:
                backend.__enter__()
            try:
                gc.disable()
                delay_ns = round((Ts if start_delay is None else start_delay) * 1e9)
                _, trip = _cycles(
                    backend, controller, refs, rig, clk, perf, overrun, ilk, limiter, log, data,
                    delay_ns, on_sample, progress, flag,
                )  # fmt: skip
                if trip is not None:
                    status = f"{ENDED_TRIPPED}: {trip.interlock}"
                elif log is not None:
                    # 'completed' means on disk: the last chunk is written after the last sample.
                    if not log.sync(_LOG_SYNC_TIMEOUT):
                        raise LogFailure(
                            f"{log.path}: not written within {_LOG_SYNC_TIMEOUT:g} s of the end"
                        )
                    failure = log.failure()
                    if failure is not None:
                        raise failure
            except LogFailure as exc:
                backend.fault(f"{ENDED_LOG_FAILURE}: {exc}")  # safe state before anything else
                status = f"{ENDED_LOG_FAILURE}: {exc}"
                if log is not None:
                    log.error_reported = True
                    # The writer discards all after its error: rows_written is final (unless
                    # it hangs in a write: the sync timeout).
                    log_failure = {"error": str(exc), "rows_on_disk": log.rows_written}
            except KeyboardInterrupt:
                backend.safe_state(ENDED_INTERRUPTED)  # before anything else
                status = ENDED_INTERRUPTED
            except RigFault as exc:
                backend.safe_state(f"{ENDED_RIG_FAULT}: {exc}")
                status = f"{ENDED_RIG_FAULT}: {exc}"
            finally:
                if gc_was_enabled:
                    gc.enable()
                if own:
                    backend.__exit__(None, None, None)
                else:
                    backend.deactivate()
        except BaseException:
            backend.safe_state("error")
            raise
        if log is not None and log_failure is None and status != ENDED_COMPLETED:
            # A trip, a rig fault or Ctrl-C ended the run, valves centred: a log that failed
            # as well goes into the result (its status stays), so the caller can finish the
            # manifest; waiting for the disk costs the rig nothing now.
            log.sync(_LOG_SYNC_TIMEOUT)
            failure = log.failure()
            if failure is not None:
                log.error_reported = True
                log_failure = {"error": str(failure), "rows_on_disk": log.rows_written}
    rows = data[: progress.rows]
    return LoopResult(
        data=rows,
        status=status,
        trip=trip,
        samples_planned=n,
        timing=timing_stats(rows, Ts, clk.realtime),
        interlocks={
            "config": ilk.config(),
            "trips": [trip.to_dict()] if trip is not None else [],
            "ref_limited_samples": limiter.limited_samples,
        },
        backend={
            "name": backend.name,
            "true_outputs": "plant"
            if backend.has_truth
            else "measured (F, x = F_meas, x_meas; pressures NaN)",
            "counters": backend.counters(),
            "events": list(backend.events),
            "final_command_counts": list(backend.command_counts),
        },
        meta={"controller": controller.name, "overrun": overrun, "Ts": Ts},
        log_failure=log_failure,
    )


def _cycles(
    backend: RigBackend,
    controller: StateSpaceController,
    refs: Array,
    rig: RigParams,
    clock: Clock,
    perf: Callable[[], int],
    overrun: str,
    ilk: Interlocks,
    limiter: RefRateLimiter,
    log: ChunkedLog | None,
    data: Array,
    delay_ns: int,
    on_sample: Callable[[int], None] | None,
    progress: LoopView,
    stop: StopRequest,
) -> tuple[int, Trip | None]:
    """The hot loop; returns (rows served, trip or None).

    Raises KeyboardInterrupt at the start of a sample once ``stop.requested`` is set, and
    LogFailure at the start of a sample once the log's writer has failed.
    """
    cal = backend.calibration
    F_min, F_lsb, x_min, x_lsb = cal.F_min, cal.F_lsb, cal.x_min, cal.x_lsb
    da = cal.da_counts
    u_safe = cal.command(cal.centre_counts)
    F0, x0 = rig.paper.F0, rig.paper.x0
    Ts = rig.timing.Ts
    Ts_ns = round(Ts * 1e9)
    n = refs.shape[0]
    refs_l = refs.tolist()  # Python floats: no numpy scalar boxing in the hot loop
    w = np.zeros(4)
    tr = np.zeros(6)
    read, write, truth = backend.read, backend.write, backend.truth
    check, note_command, note_missed = ilk.check_reading, ilk.note_command, ilk.note_missed
    step, limit = controller.step, limiter.step
    sleep_until, now = clock.sleep_until_ns, clock.now_ns
    append = log.append if log is not None else None
    skip = overrun == "skip"
    separate_perf = perf != now
    i = 0
    k = 0
    start = now() + delay_ns
    try:
        while k < n:
            if stop.requested:
                raise KeyboardInterrupt
            if log is not None and log.error is not None:
                raise LogFailure(f"{log.path}: {log.error}")
            d = start + k * Ts_ns
            sleep_until(d)
            t0 = now()
            p0 = perf() if separate_perf else t0
            late = t0 - d
            cF, cx = read(k)
            Fm = F_min + F_lsb * cF
            xm = x_min + x_lsb * cx
            t = k * Ts
            truth(tr)
            trip = check(k, t, cF, cx, Fm, xm)
            if trip is not None:
                backend.fault(trip.describe())  # safe state before anything else
                rF, rx = refs_l[k]
                F, x = (tr[0], tr[1]) if backend.has_truth else (Fm, xm)
                row = (t, rF, rx, F, x, Fm, xm, u_safe, u_safe, tr[2], tr[3], tr[4], tr[5],
                       late * 1e-9, (perf() - p0) * 1e-9, 0.0)  # fmt: skip
                data[i] = row
                i += 1
                if append is not None:
                    append(row)
                return i, trip
            if i == 0:
                limiter.start(Fm, xm)
            rF, rx = refs_l[k]
            rF, rx = limit(rF, rx)
            w[0] = rF - F0
            w[1] = rx - x0
            w[2] = Fm - F0
            w[3] = xm - x0
            u = step(w)
            ua = float(u[0])
            ub = float(u[1])
            write((da(ua), da(ub)))
            note_command(ua, ub)
            t1 = perf()
            nxt = k + 1
            missed = 0
            if skip:
                t_now = now()
                if t_now > start + nxt * Ts_ns:
                    m = (t_now - start) // Ts_ns + 1  # first deadline after now
                    missed = m - nxt
                    nxt = m
            elif late > Ts_ns:
                missed = 1
            if backend.has_truth:
                F, x = tr[0], tr[1]
            else:
                F, x = Fm, xm
            row = (t, rF, rx, F, x, Fm, xm, ua, ub, tr[2], tr[3], tr[4], tr[5],
                   late * 1e-9, (t1 - p0) * 1e-9, float(missed))  # fmt: skip
            data[i] = row
            i += 1
            progress.rows = i  # for a status line in another thread: rows [0, i) are final
            if append is not None:
                append(row)
            if on_sample is not None:
                on_sample(k)
            wd = note_missed(k, t, missed)
            if wd is not None:
                backend.fault(wd.describe())
                return i, wd
            k = nxt
    finally:
        progress.rows = i
    return i, None
