"""Running a sweep: batches of samples on Dask (a local cluster by default, or a scheduler by
address), or in this process with ``jobs = 1``; results written as batches finish.

The local cluster is ``dask.distributed.LocalCluster`` with one single-threaded worker
process per job (the simulator is single-threaded numba code; threads would share the GIL
around its Python parts). The numba kernels are compiled (or loaded from the on-disk cache)
in this process before the cluster starts, so each worker only loads them. The spec and the
nominal rig are sent to the workers once (``scatter``); each task is one batch of
``[sweep] batch`` samples, so the scheduler's per-task overhead is spread over them.

A worker that dies mid-task: the scheduler runs its task again on another worker, and the
batch's rows arrive once (they are written by this process, as one file per batch). Ctrl-C:
the batches written so far stay; running the same command again resumes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from pneutrack.errors import ParameterError
from pneutrack.params import RigParams
from pneutrack.sweep.run import run_batch
from pneutrack.sweep.spec import SweepSpec
from pneutrack.sweep.store import combine, done_samples, open_dir, write_batch

__all__ = ["SweepRun", "run_sweep", "connect", "batches", "finish"]

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did: samples in all, run now, skipped (done before), rows."""

    samples: int
    ran: int
    skipped: int
    rows: int
    seconds: float


def batches(indices: Sequence[int], size: int) -> list[list[int]]:
    """``indices`` in consecutive batches of ``size``."""
    return [list(indices[i : i + size]) for i in range(0, len(indices), size)]


def connect(address: str | None, jobs: int):  # type: ignore[no-untyped-def]
    """A Dask client: on the scheduler at ``address``, or on a new local cluster of ``jobs``
    single-threaded worker processes.

    Raises
    ------
    ParameterError
        The scheduler cannot be reached (one line, nothing started).
    """
    from distributed import Client, LocalCluster

    if address is not None:
        try:
            return Client(address, timeout="5s")
        except (OSError, TimeoutError) as exc:
            raise ParameterError(
                f"--scheduler {address!r}: cannot reach the Dask scheduler ({exc})"
            ) from None
    cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip
    return Client(cluster)


def finish(out: Path, spec: SweepSpec, rig: RigParams) -> None:
    """``summary.json`` and ``report.html`` from ``samples.parquet``."""
    from pneutrack.sweep.report import write_report
    from pneutrack.sweep.summary import summarize, write_summary

    groups = summarize(out, spec)
    write_summary(out, spec, groups)
    write_report(out, spec, groups, rig.timing.Ts)


def _warm_up(rig: RigParams, plant: str) -> None:
    from pneutrack.reproduce.execution import warm_up

    warm_up(rig, plant)


def run_sweep(
    spec: SweepSpec,
    rig: RigParams,
    out: str | Path,
    *,
    jobs: int = 2,
    scheduler: str | None = None,
    progress: Progress | None = None,
    client: object | None = None,
    on_start: Callable[[int], None] | None = None,
) -> SweepRun:
    """Run (or resume) ``spec`` on the nominal ``rig`` into ``out`` (:mod:`pneutrack.sweep`).

    Parameters
    ----------
    jobs : int
        Local worker processes; 1 runs every batch in this process (no Dask).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running Dask scheduler (``jobs`` is then ignored).
    progress : callable, optional
        ``progress(done, total)`` after each batch written.
    client : distributed.Client, optional
        An existing client to run on (tests, notebooks).
    on_start : callable, optional
        ``on_start(done)`` once the cluster is reached and ``out`` accepted, before the
        first sample runs (``done``: the samples an earlier run finished).

    Raises
    ------
    ParameterError
        ``out`` holds something else, ``jobs < 1``, or the scheduler cannot be reached,
        before any sample runs.
    """
    if jobs < 1:
        raise ParameterError(f"--jobs {jobs}: allowed >= 1")
    t0 = time.perf_counter()
    outp = Path(out)
    own = None
    if client is None and (scheduler is not None or jobs > 1):
        _warm_up(rig, spec.plant)
        own = client = connect(scheduler, jobs)
    try:
        open_dir(outp, spec, rig)
        done = done_samples(outp)
        todo = [i for i in range(spec.n) if i not in done]
        work = batches(todo, spec.batch)
        if on_start is not None:
            on_start(len(done))
        finished = len(done)
        if client is None:
            for b in work:
                write_batch(outp, spec, run_batch(spec, rig, b), b)
                finished += len(b)
                if progress is not None:
                    progress(finished, spec.n)
        else:
            from distributed import as_completed

            spec_f, rig_f = client.scatter([spec, rig], broadcast=True)  # type: ignore[attr-defined]
            futs = {client.submit(run_batch, spec_f, rig_f, b, pure=False): b  # type: ignore[attr-defined]
                    for b in work}  # fmt: skip
            for f in as_completed(futs):
                b = futs.pop(f)  # the last reference: the cluster frees the batch's result
                write_batch(outp, spec, f.result(), b)
                f.release()
                finished += len(b)
                if progress is not None:
                    progress(finished, spec.n)
        rows = combine(outp, spec)
        finish(outp, spec, rig)
    finally:
        if own is not None:
            cluster = getattr(own, "cluster", None)
            own.close()
            if cluster is not None:
                cluster.close()
    return SweepRun(spec.n, len(todo), len(done), rows, time.perf_counter() - t0)
