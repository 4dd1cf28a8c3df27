"""A sweep's summary (``summary.json``) and report (``report.html``) from its results.

Per controller and scenario: how many samples ran, how many completed, diverged or failed
(the failure rate), the 5/50/95 % percentiles of every metric over the completed ones, the
fraction whose linearization is stable with the controller, and which varied parameter
drives each metric: Spearman's rank correlation between the parameter and the metric over
the completed samples (a monotonic dependence; 0 for none). ``samples.parquet`` is read one
column at a time, so memory grows with one column of n floats, not with the whole table.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from pneutrack.results import atomic_write_text
from pneutrack.sweep.run import METRICS, STATUSES
from pneutrack.sweep.spec import SweepSpec
from pneutrack.sweep.store import iter_traces

__all__ = ["PERCENTILES", "Group", "summarize", "write_summary", "rank_correlation"]

PERCENTILES = (5.0, 50.0, 95.0)


@dataclass(frozen=True)
class Group:
    """One (controller, scenario) of a sweep (module docstring)."""

    controller: str
    scenario: str
    n: int
    statuses: dict[str, int]
    percentiles: dict[str, list[float | None]]
    linear_stable: float | None
    drivers: dict[str, dict[str, float | None]]  # metric -> parameter -> Spearman rho

    @property
    def failure_rate(self) -> float:
        return 1.0 - self.statuses.get("completed", 0) / self.n if self.n else 0.0

    def to_dict(self) -> dict[str, object]:
        return {
            "controller": self.controller, "scenario": self.scenario, "n": self.n,
            "statuses": self.statuses, "failure_rate": self.failure_rate,
            "percentiles": self.percentiles, "linear_stable": self.linear_stable,
            "drivers": self.drivers,
        }  # fmt: skip


def _ranks(v: np.ndarray) -> np.ndarray:
    """Ranks 0..n-1 with ties given their mean rank."""
    order = np.argsort(v, kind="mergesort")
    r = np.empty(len(v))
    r[order] = np.arange(len(v), dtype=np.float64)
    _, inv, counts = np.unique(v, return_inverse=True, return_counts=True)
    sums = np.bincount(inv, weights=r)
    return np.asarray(sums[inv] / counts[inv], dtype=np.float64)


def rank_correlation(a: np.ndarray, b: np.ndarray) -> float | None:
    """Spearman's rho of ``a`` and ``b`` (finite pairs only); None with fewer than 3 pairs
    or a constant one."""
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return None
    ra, rb = _ranks(a[ok]), _ranks(b[ok])
    sa, sb = ra.std(), rb.std()
    if sa == 0.0 or sb == 0.0:
        return None
    return float(np.mean((ra - ra.mean()) * (rb - rb.mean())) / (sa * sb))


def summarize(out: Path, spec: SweepSpec) -> list[Group]:
    """The groups of ``out/samples.parquet`` (module docstring)."""
    f = pq.ParquetFile(out / "samples.parquet")

    def col(name: str) -> np.ndarray:
        return np.asarray(f.read(columns=[name]).column(name).to_numpy(zero_copy_only=False))

    ctrl, scen, status = col("controller"), col("scenario"), col("status")
    params = {p: col(p) for p in spec.columns}
    groups = []
    for c in spec.controllers:
        for sc in spec.scenarios:
            sel = (ctrl == c) & (scen == sc.name)
            done = sel & (status == "completed")
            stats = {s: int(np.sum(sel & (status == s))) for s in STATUSES}
            pct: dict[str, list[float | None]] = {}
            drivers: dict[str, dict[str, float | None]] = {}
            lin: float | None = None
            for m in METRICS:
                v = col(m)[done]
                fin = v[np.isfinite(v)]
                pct[m] = (
                    [float(np.percentile(fin, q)) for q in PERCENTILES] if fin.size else [None] * 3
                )
                if m == "linear_stable":
                    lin = float(np.mean(v)) if v.size else None
                elif not m.startswith("linear"):
                    drivers[m] = {p: rank_correlation(params[p][done], v) for p in spec.columns}
            groups.append(Group(c, sc.name, int(sel.sum()), stats, pct, lin, drivers))
    return groups


def write_summary(out: Path, spec: SweepSpec, groups: list[Group]) -> Path:
    """``out/summary.json`` (atomic)."""
    data = {
        "samples": spec.n,
        "varied": list(spec.columns),
        "percentiles": list(PERCENTILES),
        "groups": [g.to_dict() for g in groups],
    }
    return atomic_write_text(
        out / "summary.json", json.dumps(data, indent=1, allow_nan=False) + "\n"
    )


def envelopes(out: Path, Ts: float) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """(scenario, controller) -> (t, percentiles (3, 2, m) of x and F) over the stored
    traces (5, 50, 95 %)."""
    from pneutrack.sweep.run import TRACE_EVERY

    by: dict[tuple[str, str], list[np.ndarray]] = {}
    for _, sc, c, arr in iter_traces(out):
        by.setdefault((sc, c), []).append(arr)
    res = {}
    for k, arrs in by.items():
        m = min(a.shape[1] for a in arrs)
        stack = np.stack([a[:, :m] for a in arrs])
        res[k] = (np.arange(m) * Ts * TRACE_EVERY, np.percentile(stack, PERCENTILES, axis=0))
    return res
