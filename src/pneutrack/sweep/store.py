"""A sweep's directory: its spec, the results written batch by batch, and resuming.

Layout::

    DIR/sweep.json           what the sweep is (the spec's fingerprint, the nominal rig)
    DIR/parts/rows-<first>-<last>.parquet   one finished batch's rows (atomic)
    DIR/parts/traces-<first>-<last>.npz     its stored traces, if any (atomic)
    DIR/samples.parquet      every row, in sample order (written at the end, atomic)
    DIR/summary.json, DIR/report.html

A batch's rows are written when it finishes, as one file renamed into place, so a sweep
stopped at any moment (Ctrl-C, a killed process) leaves only whole batches: running it again
with the same spec and ``--out`` skips the samples those hold. A directory that holds
another sweep (another spec or nominal rig) is refused, never mixed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pneutrack.errors import ParameterError
from pneutrack.params import RigParams
from pneutrack.results import atomic_write_bytes, atomic_write_text
from pneutrack.sweep.run import METRICS, Batch
from pneutrack.sweep.spec import SweepSpec

__all__ = ["schema", "open_dir", "done_samples", "write_batch", "combine", "iter_traces"]

SWEEP_FILE = "sweep.json"
PARTS = "parts"


def schema(spec: SweepSpec) -> pa.Schema:
    """The columns of ``samples.parquet``: identity, varied values, status, metrics."""
    return pa.schema(
        [("sample", pa.int64()), ("scenario", pa.string()), ("controller", pa.string()),
         ("noise_seed", pa.int64())]
        + [(c, pa.float64()) for c in spec.columns]
        + [("status", pa.string()), ("message", pa.string())]
        + [(m, pa.float64()) for m in METRICS]
    )  # fmt: skip


def _identity(spec: SweepSpec, rig: RigParams) -> dict[str, object]:
    return {"format": "pneutrack-sweep/1", "spec": spec.fingerprint(), "rig": rig.to_dict()}


def open_dir(out: Path, spec: SweepSpec, rig: RigParams) -> None:
    """Create ``out`` for this sweep, or check that it holds this very sweep (to resume).

    Raises
    ------
    ParameterError
        ``out`` is a file, a non-empty directory that is not a sweep's, or another sweep.
    """
    ident = _identity(spec, rig)
    f = out / SWEEP_FILE
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {str(out)!r} is a file: give a directory")
    if f.exists():
        try:
            old = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ParameterError(f"{str(f)!r} is not readable JSON: {exc}") from None
        if old != json.loads(json.dumps(ident)):
            raise ParameterError(
                f"--out {str(out)!r} holds another sweep (a different spec or nominal rig): "
                "give a new directory, or the spec and --rig it was started with to resume"
            )
        return
    if out.is_dir() and any(out.iterdir()):
        raise ParameterError(
            f"--out {str(out)!r} is a non-empty directory that holds no sweep: give a new or "
            "empty directory"
        )
    (out / PARTS).mkdir(parents=True, exist_ok=True)
    atomic_write_text(f, json.dumps(ident, indent=1) + "\n")


def _parts(out: Path, kind: str, suffix: str) -> list[Path]:
    return sorted((out / PARTS).glob(f"{kind}-*{suffix}"))


def done_samples(out: Path) -> set[int]:
    """The samples that finished batches hold."""
    done: set[int] = set()
    for p in _parts(out, "rows", ".parquet"):
        done.update(pq.read_table(p, columns=["sample"]).column("sample").to_pylist())
    return done


def write_batch(out: Path, spec: SweepSpec, batch: Batch, samples: Sequence[int]) -> Path:
    """Write one finished batch (its rows, then its traces), each file atomically."""
    first, last = min(samples), max(samples)
    stem = f"{first:09d}-{last:09d}"
    if batch.traces:
        buf = _npz_bytes(batch.traces)
        atomic_write_bytes(out / PARTS / f"traces-{stem}.npz", buf)
    table = pa.Table.from_pylist(batch.rows, schema=schema(spec))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return atomic_write_bytes(out / PARTS / f"rows-{stem}.parquet", sink.getvalue().to_pybytes())


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    import io

    buf = io.BytesIO()
    named: dict[str, Any] = {k.replace("/", "|"): v for k, v in arrays.items()}
    np.savez(buf, **named)
    return buf.getvalue()


def combine(out: Path, spec: SweepSpec) -> int:
    """``samples.parquet`` from the parts, in sample order, each sample once (a batch that a
    resumed sweep ran again is not counted twice); streamed part by part. Returns the rows."""
    parts = sorted(_parts(out, "rows", ".parquet"), key=lambda p: p.name)
    seen: set[int] = set()
    tmp = out / f".samples.parquet.{os.getpid()}.tmp"
    n = 0
    with pq.ParquetWriter(tmp, schema(spec)) as w:
        for p in parts:
            t = pq.read_table(p)
            ids = t.column("sample").to_pylist()
            keep = [j for j, i in enumerate(ids) if i not in seen]
            seen.update(ids)
            if keep:
                w.write_table(t.take(keep))
                n += len(keep)
    os.replace(tmp, out / "samples.parquet")
    return n


def iter_traces(out: Path) -> Iterator[tuple[int, str, str, np.ndarray]]:
    """(sample, scenario, controller, array (2, m) of x and F) of every stored trace."""
    for p in _parts(out, "traces", ".npz"):
        with np.load(p) as z:
            for k in z.files:
                i, sc, c = k.split("|")
                yield int(i), sc, c, z[k]
