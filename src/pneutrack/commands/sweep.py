"""``pneutrack sweep``: Monte Carlo and design-space studies on Dask (docs/sweeps.md)."""

from __future__ import annotations

import argparse

from pneutrack.commands._common import add_rig, non_empty_path, positive_int

NAME = "sweep"
HELP = (
    "run a robustness sweep: perturbed rigs drawn from a TOML spec, every scenario and "
    "controller on each, on a local Dask cluster or a scheduler by address; resumable"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC", help="the sweep spec (TOML, docs/sweeps.md)")
    add_rig(p)
    p.add_argument(
        "--out", type=non_empty_path, required=True, metavar="DIR",
        help="directory of the results: new, empty, or this sweep's (to resume it)",
    )  # fmt: skip
    p.add_argument(
        "--jobs", type=positive_int, default=None, metavar="N",
        help="local worker processes (default: the CPUs available, at most 2 per core); "
        "1 runs in this process without Dask",
    )  # fmt: skip
    p.add_argument(
        "--scheduler", metavar="ADDR", default=None,
        help="tcp://HOST:PORT of a running Dask scheduler (default: $DASK_SCHEDULER_ADDRESS, "
        "else a local cluster)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")


def run(args: argparse.Namespace) -> int:
    import os
    import sys
    import time

    from pneutrack.commands._common import load_rig_args
    from pneutrack.sweep import load_spec, run_sweep

    rig = load_rig_args(args)
    spec = load_spec(args.spec, rig)
    scheduler = args.scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    jobs = args.jobs if args.jobs is not None else max(1, len(os.sched_getaffinity(0)))
    where = scheduler or ("this process" if jobs == 1 else f"a local Dask cluster of {jobs}")
    runs = spec.n * len(spec.scenarios) * len(spec.controllers)
    t0 = time.perf_counter()

    def announce(done: int) -> None:
        # After the cluster is reached and --out accepted: a refusal is then the only line.
        again = f" ({done} done before: resuming)" if done else ""
        print(f"pneutrack sweep: {spec.n} samples x {len(spec.scenarios)} scenario(s) x "
              f"{len(spec.controllers)} controller(s) = {runs} runs on {where}{again} -> "
              f"{args.out}", file=sys.stderr)  # fmt: skip

    def progress(done: int, total: int) -> None:
        if args.quiet:
            return
        rate = done / max(time.perf_counter() - t0, 1e-9)
        print(f"\r  {done}/{total} samples ({rate:.1f}/s)", end="", file=sys.stderr, flush=True)

    try:
        res = run_sweep(spec, rig, args.out, jobs=jobs, scheduler=scheduler, progress=progress,
                        on_start=announce)  # fmt: skip
    except KeyboardInterrupt:
        print(f"\npneutrack sweep: interrupted; the finished batches are in {args.out}: run the "
              "same command again to resume", file=sys.stderr)  # fmt: skip
        return 130
    if not args.quiet:
        print(file=sys.stderr)
    print(f"pneutrack sweep: {res.ran} samples run, {res.skipped} done before, {res.rows} rows "
          f"in {res.seconds:.1f} s -> {args.out}/samples.parquet, summary.json, report.html",
          file=sys.stderr)  # fmt: skip
    return 0
