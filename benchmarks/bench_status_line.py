"""Benchmark: the real-time loop's lateness with and without ``run``'s status line.

Run ``python benchmarks/bench_status_line.py [--seconds 10] [--pairs 2] [--period 1]``.
Runs the sim back-end at 1 kHz at rest on :class:`pneutrack.rig.clock.MonotonicClock` with
the crash-proof log (as ``pneutrack run`` does), alternately without and with a
:class:`pneutrack.rig.status.StatusLine` thread writing to the null device every
``--period`` seconds, ``--pairs`` times (alternating, so that a change in the machine's
load shows in both), and prints median, p99 and max lateness and the missed deadlines of
each run, and the time one line's work takes (what the thread holds the interpreter lock
for once a second). Figures are printed, never asserted; on a shared machine compare the medians and
p99 of the pairs, the max is the other processes'.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_loop import at_rest  # a sibling script: benchmarks/ is sys.path[0]

from pneutrack._types import LOOP_CHANNELS
from pneutrack.plant import make_plant
from pneutrack.rig.clock import MonotonicClock
from pneutrack.rig.log import ChunkedLog
from pneutrack.rig.loop import run_loop
from pneutrack.rig.sim import SimBackend
from pneutrack.rig.status import LoopView, StatusLine


def _line_cost_us(view: LoopView) -> float:
    """Median time of :meth:`StatusLine.line` over 1000 rows: what the thread holds the
    interpreter lock for once a second [us]."""
    times = []
    for _ in range(200):
        view.rows = 1000
        status = StatusLine(view, sys.stderr)
        t0 = time.perf_counter_ns()
        status.line()
        times.append(time.perf_counter_ns() - t0)
    return float(np.median(times)) * 1e-3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--period", type=float, default=1.0, help="seconds between lines")
    ap.add_argument("--controller", default="proposed")
    args = ap.parse_args()
    rig, refs, ctrl = at_rest(args.seconds, args.controller)
    n = len(refs)
    print(
        f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; {args.controller}, "
        f"{args.seconds:g} s at {1 / rig.timing.Ts:g} Hz, log on, line every {args.period:g} s"
    )
    with tempfile.TemporaryDirectory() as tmp, open(os.devnull, "w") as null:
        for pair in range(args.pairs):
            for with_status in (False, True):
                log = ChunkedLog(Path(tmp) / "log.csv", LOOP_CHANNELS)
                view = LoopView()
                status = StatusLine(view, null, args.period) if with_status else None
                try:
                    with status if status is not None else contextlib.nullcontext():
                        r = run_loop(
                            SimBackend(make_plant(rig, "rig"), n_samples=n + 2), ctrl, refs,
                            rig=rig, clock=MonotonicClock(), log=log, view=view,
                        )  # fmt: skip
                finally:
                    log.close()
                la = r.timing.lateness_us
                lines = status.lines if status is not None else 0
                if status is not None and pair == 0:
                    print(f"one line's work (1000 rows): {_line_cost_us(view):.1f} us")
                print(
                    f"pair {pair} {'with   ' if with_status else 'without'} status line "
                    f"({lines:3d} lines): lateness us median {la.median:6.1f} p99 {la.p99:7.1f} "
                    f"max {la.max:8.1f}; missed {r.timing.missed_deadlines}; {r.status}"
                )


if __name__ == "__main__":
    main()
