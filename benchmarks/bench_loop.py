"""Benchmark: lateness of the real-time loop at 1 kHz on this machine (real clock).

Run ``python benchmarks/bench_loop.py [--seconds 10] [--controller proposed] [--no-log]``.
For each back-end (``sim`` in-process; ``udp`` against ``pneutrack rig-server`` in a
second process) it runs the controller at rest for the given time on
:class:`pneutrack.rig.clock.MonotonicClock` with the crash-proof log enabled (as
``pneutrack run`` does) and prints the median, 99th percentile and maximum lateness
(wake-up time minus deadline), the compute time (read + step + write) and the missed
deadlines. Target (issue 5): p99 lateness < 200 us and no missed deadline in 10 s
against sim. Figures are printed, never asserted; a loaded machine shows in the max.

``--rt-priority N`` runs client and server under SCHED_FIFO (Linux): on a shared machine
it removes the millisecond preemptions. Do not combine it with ``--spin-us 1000`` (a
pure spin): Linux throttles real-time tasks that use more than 95 % of a CPU
(``sched_rt_runtime_us``), which stalls the loop for ~50 ms once per second.
Compute time after a sleep is several times that of a hot loop (~80 us vs ~12 us for the
sim back-end here): the caches go cold while other processes run.
With ``$PNEUTRACK_RIG_KEY`` set, server and client of the udp run authenticate every frame
(docs/udp-protocol.md); without it they run keyless on loopback.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from pneutrack._types import LOOP_CHANNELS
from pneutrack.discrete import build_controller
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.rig.clock import MonotonicClock, request_realtime_priority
from pneutrack.rig.log import ChunkedLog
from pneutrack.rig.loop import LoopResult, run_loop
from pneutrack.rig.protocol import load_key
from pneutrack.rig.sim import SimBackend
from pneutrack.rig.udp_client import UdpBackend


def at_rest(seconds: float, controller: str) -> tuple[RigParams, np.ndarray, Any]:
    """Table 1's rig, references holding its operating point for ``seconds`` and the
    sampled ``controller``: the run at rest both loop benchmarks time."""
    rig = RigParams()
    n = int(round(seconds / rig.timing.Ts))
    refs = np.tile([rig.paper.F0, rig.paper.x0], (n, 1))
    return rig, refs, build_controller(rig, controller)


def _report(name: str, r: LoopResult) -> None:
    tm = r.timing
    la, co = tm.lateness_us, tm.compute_us
    print(
        f"{name:4s} {r.status:10s} {len(r):6d} samples | lateness us: median {la.median:7.1f} "
        f"p99 {la.p99:7.1f} max {la.max:8.1f} | compute us: median {co.median:6.1f} "
        f"p99 {co.p99:6.1f} max {co.max:8.1f} | missed {tm.missed_deadlines}, "
        f"overruns {tm.overruns}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--controller", default="proposed")
    ap.add_argument("--no-log", action="store_true", help="run without the chunked log")
    ap.add_argument("--only", choices=("sim", "udp"), default=None)
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority for client and server (0: off)",
    )
    ap.add_argument(
        "--spin-us",
        type=float,
        default=200.0,
        help="busy-wait before each deadline [us] (default 200)",
    )
    args = ap.parse_args()
    spin = int(args.spin_us * 1e3)
    sched = (
        request_realtime_priority(args.rt_priority) if args.rt_priority else "default scheduling"
    )

    rig, refs, ctrl = at_rest(args.seconds, args.controller)
    n = len(refs)
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}, Python {platform.python_version()}; "
        f"{args.controller} (order {ctrl.order}), {args.seconds:g} s at {1 / rig.timing.Ts:g} Hz, "
        f"log {'off' if args.no_log else 'on'}, {sched}, spin {args.spin_us:g} us"
    )
    with tempfile.TemporaryDirectory() as tmp:
        if args.only in (None, "sim"):
            log = None if args.no_log else ChunkedLog(Path(tmp) / "sim.csv", LOOP_CHANNELS)
            try:
                r = run_loop(
                    SimBackend(make_plant(rig, "rig"), n_samples=n + 2), ctrl, refs, rig=rig,
                    clock=MonotonicClock(spin), log=log,
                )  # fmt: skip
            finally:
                if log is not None:
                    log.close()
            _report("sim", r)
        if args.only in (None, "udp"):
            server = subprocess.Popen(
                [sys.executable, "-m", "pneutrack", "rig-server", "--port", "0"]
                + (["--rt-priority", str(args.rt_priority)] if args.rt_priority else []),
                stdout=subprocess.PIPE,
                text=True,
            )
            try:
                assert server.stdout is not None
                port = int(server.stdout.readline().rsplit(":", 1)[1])
                log = None if args.no_log else ChunkedLog(Path(tmp) / "udp.csv", LOOP_CHANNELS)
                try:
                    r = run_loop(
                        UdpBackend("127.0.0.1", port, rig, timeout=0.5 * rig.timing.Ts,
                                   key=load_key(None) or b""),
                        ctrl, refs, rig=rig, clock=MonotonicClock(spin), log=log,
                    )  # fmt: skip
                finally:
                    if log is not None:
                        log.close()
                _report("udp", r)
            finally:
                server.terminate()
                server.wait(timeout=5)
    time.sleep(0)


if __name__ == "__main__":
    main()
