"""Benchmark: throughput of ``pneutrack sweep`` and the overhead of Dask.

Run ``python benchmarks/bench_sweep.py [--n N] [--repeats R]``. The sweep: fig8a (5 s) with
the proposed controller on the virtual rig, per-sample calibration of the perturbed rig
(k_qa +-10 %, F_s 30-90 N), the nominal design; rows written to Parquet as in a real sweep.
Interleaved, ``--repeats`` times each, medians:

1. the baseline: the same samples in this process (``--jobs 1``, no Dask);
2. a local Dask cluster of one single-threaded worker process (the same parallelism as the
   baseline: the difference is Dask's overhead);
3. a local Dask cluster of two workers (the throughput on this 2-core machine).

The clusters are started before the clock and their start-up is printed on its own.
Targets (issue 15): >= 60 samples/s with two workers; Dask overhead <= 25 % (2 against 1).
Figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from pneutrack.params import RigParams
from pneutrack.reproduce.execution import warm_up
from pneutrack.sweep import parse_spec, run_sweep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from distributed import Client, LocalCluster

    rig = RigParams()
    spec = parse_spec(
        {
            "sweep": {"n": args.n, "seed": 1, "scenarios": ["fig8a"], "controllers": ["proposed"],
                      "batch": 16, "traces": 0},
            "vary": {"paper.k_qa": {"dist": "uniform", "rel": 0.1},
                     "friction.F_s": {"dist": "uniform", "low": 30.0, "high": 90.0}},
        },
        rig,
    )  # fmt: skip
    warm_up(rig, "rig")
    clients = {}
    for w in (1, 2):
        t = time.perf_counter()
        cl = LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip
        clients[w] = Client(cl)
        print(f"local cluster of {w} worker(s) started in {time.perf_counter() - t:.2f} s")
    tmp = Path(tempfile.mkdtemp())
    times: dict[str, list[float]] = {"in-process": [], "dask, 1 worker": [], "dask, 2 workers": []}
    try:
        for k in range(args.repeats):
            for label, client in (("in-process", None), ("dask, 1 worker", clients[1]),
                                  ("dask, 2 workers", clients[2])):  # fmt: skip
                out = tmp / f"{k}-{label.replace(' ', '').replace(',', '')}"
                t = time.perf_counter()
                run_sweep(spec, rig, out, jobs=1, client=client)
                times[label].append(time.perf_counter() - t)
                shutil.rmtree(out)
    finally:
        for c in clients.values():
            cluster = c.cluster
            c.close()
            if cluster is not None:
                cluster.close()
        shutil.rmtree(tmp, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"{args.n} samples, fig8a 5 s, proposed, virtual rig, per-sample calibration; "
          f"medians of {args.repeats}")  # fmt: skip
    for k, v in med.items():
        print(f"  {k:16s} {v:6.2f} s  {args.n / v:6.1f} samples/s")
    over = 100 * (med["dask, 1 worker"] / med["in-process"] - 1)
    print(f"Dask overhead (1 worker against in-process): {over:+.1f} %")
    print(f"two workers against in-process: {med['in-process'] / med['dask, 2 workers']:.2f}x")


if __name__ == "__main__":
    main()
