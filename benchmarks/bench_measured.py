"""Benchmark: reading a measured log, against plain ``np.loadtxt`` of the same file.

Run ``python benchmarks/bench_measured.py [--rows 1000000] [--reps 5]``. Writes two CSV
files of ``--rows`` samples into a temporary directory:

* ``log.csv``: a pneutrack log (the 13 columns of :data:`pneutrack._types.CHANNELS`, 17
  significant digits, as ``simulate`` writes it);
* ``lab.csv``: what lab software might write: ``;``-separated, other names, ms, mm, kN,
  mV, bar, 7 significant digits.

and prints, per million rows, the medians over ``--reps`` alternating repetitions of
wall time and CPU time (the machine may be shared: CPU time is the steadier figure) of

1. ``np.loadtxt(path, delimiter=..., skiprows=1)``: every column, the plain baseline;
2. ``np.loadtxt`` of only the columns ``read_measured`` converts (the same ``usecols``),
   the floor of the approach: the difference to 3 is the reader's own work (counting
   lines and separators, unit conversion, the checks);
3. ``read_measured(path)`` and ``read_measured(path, with_pressures=True)``.

Target: a 1e6-row file well under 5 s. The cost is the decimal-to-binary conversion of
each cell that is read (numpy's correctly rounded parser), so it grows with the number of
columns read and of digits per number. Figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pneutrack._types import CHANNELS
from pneutrack.measured import MeasuredLog, parse_columns, read_measured, write_csv

LAB = "t=time:ms,x_meas=pos:mm,F_meas=force:kN,u_a=ua:V,u_b=ub:mV,F_ref=Fr:kN,x_ref=xr:mm"
LAB_P = ",P_a1=p1:bar,P_a2=p2:bar,P_b1=p3:bar,P_b2=p4:bar"


def make_files(d: Path, rows: int) -> tuple[Path, Path]:
    """A pneutrack log and a lab CSV of ``rows`` samples of a noisy, excited rig."""
    rng = np.random.default_rng(0)
    k = np.arange(rows, dtype=np.float64)
    t = k * 1e-3
    x = 0.15 + 0.02 * np.sin(2 * np.pi * 0.5 * t)
    F = 200 * np.sin(2 * np.pi * 0.3 * t)
    cols = {
        "t": t, "F_ref": F, "x_ref": x,
        "F": F + rng.normal(0, 2, rows), "x": x + rng.normal(0, 1e-4, rows),
        "F_meas": F + rng.normal(0, 3, rows), "x_meas": x + rng.normal(0, 2e-4, rows),
        "u_a": rng.uniform(-3, 3, rows), "u_b": rng.uniform(-3, 3, rows),
        "P_a1": 3e5 + rng.normal(0, 1e3, rows), "P_a2": 3.2e5 + rng.normal(0, 1e3, rows),
        "P_b1": 4e5 + rng.normal(0, 1e3, rows), "P_b2": 2.5e5 + rng.normal(0, 1e3, rows),
    }  # fmt: skip
    data = np.column_stack([cols[c] for c in CHANNELS])
    log_csv = d / "log.csv"
    np.savetxt(log_csv, data, delimiter=",", fmt="%.17g", header=",".join(CHANNELS), comments="")
    log = MeasuredLog(
        source="bench", t=t, u_a=cols["u_a"], u_b=cols["u_b"], x=cols["x_meas"],
        F=cols["F_meas"], P=np.column_stack([cols[c] for c in CHANNELS[9:]]),
        F_ref=F, x_ref=x, Ts=1e-3,
    )  # fmt: skip
    lab = write_csv(log, d / "lab.csv", parse_columns(LAB + LAB_P), delimiter=";")
    text = lab.read_text().splitlines()  # 7 significant digits, as lab software writes
    short = [";".join(f"{float(v):.7g}" for v in line.split(";")) for line in text[1:]]
    lab.write_text(text[0] + "\n" + "\n".join(short) + "\n")
    return log_csv, lab


def measure(cases: dict[str, Callable[[], object]], reps: int) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) seconds of each case, the cases alternating."""
    wall: dict[str, list[float]] = {name: [] for name in cases}
    cpu: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(reps):
        for name, fn in cases.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return {n: (statistics.median(wall[n]), statistics.median(cpu[n])) for n in cases}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    per_m = 1e6 / args.rows
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        log_csv, lab = make_files(Path(tmp), args.rows)
        print(f"{args.rows} rows written in {time.perf_counter() - t0:.1f} s: "
              f"log.csv {log_csv.stat().st_size / 1e6:.0f} MB, "
              f"lab.csv {lab.stat().st_size / 1e6:.0f} MB")  # fmt: skip
        read = [
            CHANNELS.index(k) for k in ("t", "u_a", "u_b", "x_meas", "F_meas", "F_ref", "x_ref")
        ]
        read_p = read + [9, 10, 11, 12]
        lab_cols, lab_p = parse_columns(LAB), parse_columns(LAB + LAB_P)
        groups: dict[str, dict[str, Callable[[], object]]] = {
            "pneutrack log.csv (13 columns, 17 digits)": {
                "np.loadtxt, all 13 columns": lambda: np.loadtxt(
                    log_csv, delimiter=",", skiprows=1
                ),
                "np.loadtxt, the 7 columns read": lambda: np.loadtxt(
                    log_csv, delimiter=",", skiprows=1, usecols=read
                ),
                "read_measured": lambda: read_measured(log_csv),
                "np.loadtxt, the 11 columns read": lambda: np.loadtxt(
                    log_csv, delimiter=",", skiprows=1, usecols=read_p
                ),
                "read_measured, with_pressures": lambda: read_measured(
                    log_csv, with_pressures=True
                ),
            },
            "lab.csv (';', ms/mm/kN/mV/bar, 7 digits)": {
                "np.loadtxt, all 11 columns": lambda: np.loadtxt(lab, delimiter=";", skiprows=1),
                "read_measured, 7 columns": lambda: read_measured(lab, lab_cols),
                "read_measured, with_pressures": lambda: read_measured(
                    lab, lab_p, with_pressures=True
                ),
            },
        }
        for title, cases in groups.items():
            res = measure(cases, args.reps)
            base_wall, base_cpu = next(iter(res.values()))
            print(f"\n{title}: per million rows, median of {args.reps}")
            print(f"  {'':34s} {'wall s':>8s} {'CPU s':>8s} {'CPU / baseline':>15s}")
            for name, (w, c) in res.items():
                print(f"  {name:34s} {w * per_m:8.2f} {c * per_m:8.2f} {c / base_cpu:15.2f}")


if __name__ == "__main__":
    main()
