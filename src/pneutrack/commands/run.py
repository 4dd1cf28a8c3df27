"""``pneutrack run``: a scenario against a rig in real time, with interlocks and a live log.

Writes the same run directory as ``pneutrack simulate`` (rig.toml, scenario.toml,
controller.json, log.csv, manifest.json). ``log.csv`` has the columns of
:data:`pneutrack._types.CHANNELS` followed by the timing columns ``lateness``,
``compute_time`` [s] and ``missed``; it is written in fsync'ed chunks while the run goes
on, and ``manifest.json`` is written with ``status: "running"`` before the first sample
and replaced at the end (``completed``, ``tripped: <interlock>``, ``interrupted``,
``rig fault: ...``), with timing statistics, the interlock log and back-end counters.
For back-ends that do not know the true plant outputs, the ``F`` and ``x`` columns repeat
the measurements and the pressures are NaN (manifest ``backend.true_outputs``).

Nothing is written into ``--out`` before the back-end is configured (a failed start leaves
the directory as it was), and a directory that holds a run (``manifest.json`` or
``log.csv``) is refused unless ``--force`` is given. A run whose manifest still says
``running`` is named for what it is (its process gone: killed or crashed; alive on this
host: in progress, refused even with ``--force``; another host: cannot be told). When a
forced run takes over, it first removes the files the previous run and its report left
(:func:`pneutrack.results.clear_run_dir`), so that none of them describes the old run beside
the new log.

From the moment the run starts writing ``--out`` signals are held
(:meth:`pneutrack._signals.StopRequest.hold`): the first stops the loop at the next sample,
and no later one cuts short the safe state, the last log chunk or the final manifest; the
manifest lists every signal received (``signals_received``).

While the loop runs, a status line goes to stderr once a second
(:class:`pneutrack.rig.status.StatusLine`: elapsed time, RMS e_x and e_F over the last
second, p99 lateness, missed deadlines, interlock state); ``--quiet`` leaves it out.

The run's end has one name (:data:`pneutrack._types.ENDINGS`) in the line ``run``
prints, the manifest's ``ended`` and ``status``, and ``pneutrack report``; a run that
skipped late samples (``--overrun skip``) but served its last one is ``completed``. The
exit code says which (:data:`EXIT_CODES`, also in ``run --help``): 0 completed, 2 bad
input (one line on stderr, nothing driven), 3 an interlock tripped, 4 the back-end was
lost or reported a fault, 5 the log could not be written, 130 interrupted (SIGINT,
SIGTERM, SIGHUP); in every case but 2 the valves were centred and the log and final
manifest are kept. When the watchdog (missed deadlines) ends a run, the message names
the remedies.

``--rt-priority N`` asks for SCHED_FIFO and locks the process's memory
(:func:`pneutrack.rig.clock.lock_memory`); what was obtained is in the manifest
(``scheduling``, ``memory_lock``), and a refusal is one warning line, never a failure.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from pneutrack._types import (
    ENDED_COMPLETED,
    ENDED_ERROR,
    ENDED_INTERRUPTED,
    ENDED_LOG_FAILURE,
    ENDED_RIG_FAULT,
    ENDED_TRIPPED,
    OVERRUN_POLICIES,
    ending_of,
)
from pneutrack.commands._common import (
    add_controller,
    add_design_overrides,
    add_out,
    add_rig,
    non_negative_int,
    positive_float,
    refuse_previous_run,
    take_over_out,
)

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from pneutrack._signals import StopRequest
    from pneutrack.params import RigParams
    from pneutrack.rig.interface import RigBackend
    from pneutrack.rig.loop import LoopResult

CHUNK_MAX = 10_000  # rows per fsync'ed log chunk: 10 s at 1 kHz at most lost in a crash
NAME = "run"
HELP = "run a scenario against a rig (sim, udp://HOST:PORT, nidaqmx) in real time"

EXIT_CODES: dict[str, int] = {
    ENDED_COMPLETED: 0,
    ENDED_TRIPPED: 3,
    ENDED_RIG_FAULT: 4,
    ENDED_LOG_FAILURE: 5,
    ENDED_INTERRUPTED: 130,
}
"""Exit code of each ending (bad input, before anything is driven, is 2)."""

STATUS_PERIOD = 1.0  # [s] wall time between status lines

EPILOG = """exit codes:
  0    completed (the last sample served; late samples skipped on the way included)
  2    bad input: one line on stderr, nothing driven, --out left as it was
  3    an interlock tripped (watchdog included), valves centred
  4    the back-end was lost or reported a fault, valves centred
  5    the log could not be written, valves centred
  130  interrupted (SIGINT, SIGTERM, SIGHUP), valves centred
The log and the final manifest (ended: completed, tripped: <interlock>, rig fault: ...,
log failure: ..., interrupted) are kept in every case but 2."""

REMEDIES_LATE = (
    "deadlines were missed: run with --rt-priority N (SCHED_FIFO, memory locked), on a "
    "quieter machine (fewer other processes on its CPUs){fast}"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``run``."""
    p.add_argument(
        "--backend",
        default="sim",
        metavar="sim|udp://HOST:PORT|nidaqmx",
        help="rig back-end (default sim); udp takes ?timeout=S&max_missed=N and the "
        "server's key from $PNEUTRACK_RIG_KEY (hex)",
    )
    p.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE",
        help="a builtin (fig7a ... fig10b, ident-hold ... ident-ramps) or a TOML file",
    )
    add_controller(p)
    p.add_argument(
        "--controller-file",
        metavar="FILE",
        default=None,
        help="run the controller of a controller file (design --export, a run's "
        "controller.json; docs/controller-file.md) instead of --controller and its options; "
        "--rig must agree with its Ts, operating point, u_max and converters",
    )
    add_rig(p)
    add_design_overrides(p)
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="sensor-noise seed of the sim back-end"
    )
    pace = p.add_mutually_exclusive_group()
    pace.add_argument(
        "--realtime", dest="fast", action="store_false", help="pace on the wall clock (default)"
    )
    pace.add_argument(
        "--fast",
        dest="fast",
        action="store_true",
        help="as fast as possible on a fake clock (sim, udp; timing statistics are then void)",
    )
    p.set_defaults(fast=False)
    p.add_argument(
        "--overrun",
        choices=OVERRUN_POLICIES,
        default="skip",
        help="what to do after a cycle overruns the next deadline (default skip)",
    )
    p.add_argument(
        "--duration", type=positive_float, metavar="S", help="override the scenario's duration [s]"
    )
    p.add_argument(
        "--chunk",
        type=non_negative_int,
        default=100,
        help="log rows per fsync'ed chunk (default 100, at most 10000)",
    )
    p.add_argument(
        "--nidaqmx-config", metavar="FILE", default=None, help="TOML with a [nidaqmx] channel table"
    )
    p.add_argument(
        "--rt-priority",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="run the loop under SCHED_FIFO priority N (1-99, Linux; default 0: normal scheduling)",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no status line on stderr while the loop runs (the end-of-run lines stay)",
    )
    add_out(p)


def make_backend(
    spec: str,
    rig: RigParams,
    *,
    seed: int,
    fast: bool,
    n_samples: int,
    nidaqmx_config: str | None,
) -> RigBackend:
    """The back-end named by ``--backend`` (see :func:`run`)."""
    from pneutrack.errors import ParameterError

    if spec == "sim":
        from pneutrack.plant import make_plant
        from pneutrack.rig.sim import SimBackend

        return SimBackend(make_plant(rig, "rig"), seed=seed, n_samples=n_samples + 2)
    if spec.startswith("udp://"):
        from pneutrack.rig.protocol import load_key
        from pneutrack.rig.udp_client import UdpBackend, parse_udp_url

        host, port, opts = parse_udp_url(spec)
        # The key comes from the environment only: --backend is recorded in the manifest.
        key = load_key(None)
        timeout = opts.get("timeout", 5e-3 if fast else 0.5 * rig.timing.Ts)
        return UdpBackend(
            host,
            port,
            rig,
            timeout=timeout,
            max_missed=int(opts.get("max_missed", 10)),
            connect_timeout=opts.get("connect_timeout", 2.0),
            key=key or b"",
        )
    if spec == "nidaqmx":
        if fast:
            raise ParameterError("--fast: a hardware back-end runs on the wall clock only")
        from pneutrack.rig.nidaqmx import NidaqmxBackend, load_nidaqmx_config

        return NidaqmxBackend(rig, load_nidaqmx_config(nidaqmx_config))
    raise ParameterError(f"--backend {spec!r}: allowed sim, udp://HOST:PORT, nidaqmx")


def run(args: argparse.Namespace) -> int:
    """Run the scenario; see the module docstring for files and exit codes.

    SIGINT, SIGTERM and SIGHUP are held from the first line (``rig.loop.stop_on_signals``):
    one during the start-up ends it at the next checkpoint, before the valves are ever
    driven (exit 130); one during the loop stops it at the next sample, valves centred.
    Before the run writes ``--out`` a second signal interrupts at once; after, signals are
    only recorded, and the run always ends with its final manifest.
    """
    from pneutrack._signals import stop_on_signals

    with stop_on_signals() as stop:

        def checkpoint() -> None:
            if stop.requested:
                raise KeyboardInterrupt

        return _run(args, stop, checkpoint)


def _run(args: argparse.Namespace, stop: StopRequest, checkpoint: Callable[[], None]) -> int:
    import contextlib
    import sys
    import time
    from pathlib import Path

    from pneutrack._types import LOOP_CHANNELS
    from pneutrack.commands._common import controller_args, load_rig_args, load_scenario_args
    from pneutrack.errors import ParameterError
    from pneutrack.params import rig_to_toml
    from pneutrack.results import atomic_write_text, make_manifest, write_json
    from pneutrack.rig.clock import (
        FakeClock,
        MonotonicClock,
        lock_memory,
        request_realtime_priority,
    )
    from pneutrack.rig.log import ChunkedLog, RunRecorder
    from pneutrack.rig.loop import run_loop
    from pneutrack.rig.status import LoopView, StatusLine

    checkpoint()
    rig = load_rig_args(args)
    scenario = load_scenario_args(args, rig)
    refs = scenario.references(rig)
    if not 1 <= args.chunk <= CHUNK_MAX:
        # The log is fsync'ed every chunk rows: a crash loses at most that many.
        raise ParameterError(f"--chunk {args.chunk}: allowed 1..{CHUNK_MAX} rows")
    if args.rt_priority > 99:
        raise ParameterError(f"--rt-priority {args.rt_priority}: allowed 1..99")
    refuse_previous_run(args)
    checkpoint()
    ctrl, ctrl_doc = controller_args(args, rig)
    checkpoint()
    backend = make_backend(
        args.backend, rig, seed=args.seed, fast=args.fast, n_samples=len(refs),
        nidaqmx_config=args.nidaqmx_config,
    )  # fmt: skip
    # Nothing goes into --out before the back-end is configured (reached, device open): a
    # start that fails there leaves the directory, and a previous run in it, as it was.
    backend.configure()
    try:
        checkpoint()
        sched = request_realtime_priority(args.rt_priority) if args.rt_priority else "default"
        memory_lock = "not requested (without --rt-priority)"
        if args.rt_priority:
            locked, memory_lock = lock_memory()
            if not locked:
                print(f"pneutrack {NAME}: warning: memory {memory_lock}", file=sys.stderr)
        # The run takes over --out here: from now on it must end with a final manifest, so
        # a signal only asks the loop to stop (at its first sample, if it comes before).
        stop.hold()
        out = Path(args.out)
        take_over_out(args)  # a run started there meanwhile; --force: the old run's files
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "rig.toml", rig_to_toml(rig))
        atomic_write_text(out / "scenario.toml", scenario.to_toml())
        write_json(out / "controller.json", ctrl_doc)
        # A device with a hardware sample clock (nidaqmx, [nidaqmx] timing) paces the loop.
        paced = backend.pacing_clock()
        clock = FakeClock() if args.fast else paced if paced is not None else MonotonicClock()
        base = make_manifest(
            command=args.argv,
            rig=rig,
            seed=args.seed if args.backend == "sim" else None,
            extra={
                "kind": "rig run",
                "backend": args.backend,
                "plant": "rig" if args.backend == "sim" else args.backend,
                "controller": ctrl.name,
                "controller_file": args.controller_file,
                "anti_windup": ctrl.anti_windup,
                "shaping": ctrl.shaping.to_dict() if ctrl.shaping is not None else None,
                "friction_comp": ctrl.friction.to_dict() if ctrl.friction is not None else None,
                "method": ctrl.method,
                "scenario": scenario.name,
                "duration": scenario.duration,
                "Ts": rig.timing.Ts,
                "clock": "fake (as fast as possible)"
                if args.fast
                else "monotonic (real time)"
                if paced is None
                else "monotonic (real time), paced by the device's sample clock",
                "overrun": args.overrun,
                "scheduling": sched,
                "memory_lock": memory_lock,
                "channels": list(LOOP_CHANNELS),
                "samples_planned": len(refs),
            },
        )
        recorder = RunRecorder(out, base)
        recorder.start()
        t_wall = time.monotonic()
        log: ChunkedLog | None = None
        try:
            log = ChunkedLog(out / "log.csv", LOOP_CHANNELS, chunk=args.chunk)
            view = LoopView()
            # The status line reads the rows the loop has served from another thread, so
            # the loop itself only counts them (rig.status).
            status_line = (
                contextlib.nullcontext()
                if args.quiet
                else StatusLine(view, sys.stderr, STATUS_PERIOD)
            )
            # run_loop activates the configured back-end and closes it on every way out; a
            # signal already pending stops it at its first sample.
            with status_line:
                result = run_loop(
                    backend, ctrl, refs, rig=rig, clock=clock,
                    perf_ns=time.perf_counter_ns if args.fast else None, overrun=args.overrun,
                    log=log, stop=stop, view=view,
                )  # fmt: skip
        except BaseException as exc:
            written = 0
            if log is not None:
                with contextlib.suppress(OSError):  # the first error is the one to report
                    log.close()
                written = log.rows_written
            ended = f"{ENDED_ERROR}: {exc!r}"
            recorder.finish(
                ended, ended=ended, samples=written,
                signals_received=list(stop.received),
            )  # fmt: skip
            raise
    finally:
        backend.close()
    log.close()
    summary = result.summary()
    recorder.finish(
        result.status, ended=result.status, wall_time=time.monotonic() - t_wall,
        signals_received=list(stop.received), **{
            k: v for k, v in summary.items() if k != "status"
        },
    )  # fmt: skip
    return _report_end(args, result, len(refs), f"{scenario.name} / {ctrl.name}", out)


def _report_end(
    args: argparse.Namespace, result: LoopResult, planned: int, what: str, out: Path
) -> int:
    """The end-of-run lines on stderr and the exit code (:data:`EXIT_CODES`)."""
    import sys

    tm = result.timing
    late = tm.lateness_us
    ending = ending_of(result.status)
    served = len(result)
    skipped = ""
    if ending == ENDED_COMPLETED and served < planned:
        skipped = f" ({planned - served} skipped: late, --overrun {args.overrun})"
    print(
        f"{what} / {args.backend}: {result.status}, {served} of {planned} samples{skipped}; "
        f"lateness median {late.median:.1f} us, p99 {late.p99:.1f} us, max {late.max:.1f} us; "
        f"{tm.missed_deadlines} missed deadlines -> {out}",
        file=sys.stderr,
    )
    code = EXIT_CODES.get(ending, 2)
    if ending == ENDED_COMPLETED:
        return code
    if ending == ENDED_INTERRUPTED:
        print(f"pneutrack {NAME}: interrupted, valves centred, log kept in {out}", file=sys.stderr)
        return code
    msg = result.trip.describe() if result.trip is not None else result.status
    print(f"pneutrack {NAME}: error: {msg}", file=sys.stderr)
    if _ended_by_lateness(result):
        fast = "" if args.backend == "nidaqmx" else ", or with --fast (a fake clock: no deadlines)"
        print(f"pneutrack {NAME}: {REMEDIES_LATE.format(fast=fast)}", file=sys.stderr)
    return code


def _ended_by_lateness(result: LoopResult) -> bool:
    """The watchdog interlock, or a rig server's watchdog (commands that came too late)."""
    if result.trip is not None:
        return result.trip.interlock == "watchdog"
    return "watchdog" in result.status and result.timing.missed_deadlines > 0
