"""Per-run overhead: whole-process `simulate`, in-process set-up of a new rig, `reproduce`.

Run:  python benchmarks/bench_overhead.py [--baseline REV] [--repeats N] [--skip-reproduce]

Measures, for this checkout and, in the same run, for a baseline revision (default
``ea1fea7``, the last commit before the architecture step) taken with ``git archive``:

1. ``python -m pneutrack simulate --scenario fig8a --controller proposed --plant rig``
   as a whole process, with a warm numba cache (median of N): the log only (the
   baseline's ``simulate``, which wrote no figure, against ``--no-report``), and with the
   figure and ``report.html`` that ``simulate`` writes by default now;
2. in one process, a *new* rig's set-up: ``make_plant(rig, "rig")`` plus
   ``build_controller(rig, "proposed")`` for rigs that differ in ``[paper] B`` (nothing
   cached), median over 20 rigs after one warm-up;
3. ``python -m pneutrack reproduce`` warm (median of N) and on a fresh copy of the package
   (no ``__pycache__``: no bytecode and no numba cache, as after ``pip install``); for
   this checkout also warm with its figures built but not rasterized (:data:`UNRASTERED`);
4. the floors no change to pneutrack can lower, as whole processes in the same run:
   importing numba and calling one cached one-line ``@njit`` function (numba loads its
   type and target registries on the first call of any compiled function, ~0.5 s), and
   importing ``matplotlib.figure`` (the figure that ``simulate`` writes needs it).

The two versions alternate run by run, so a shared machine that changes speed during the
benchmark (this one does, by up to 2x within minutes) weighs on both alike.

Each version runs from its own copy of ``src/`` in a temporary directory (``PYTHONPATH``),
so their caches do not mix. The machine is shared: medians, and ratios baseline / now.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SETUP_SCRIPT = r"""
import dataclasses, statistics, sys, time
t0 = time.perf_counter()
from pneutrack.params import load_rig
from pneutrack.plant import make_plant
try:
    from pneutrack.discrete import build_controller
except ImportError:  # before the architecture step
    from pneutrack.design import build_controller
rig = load_rig(None)
make_plant(rig, "rig"); build_controller(rig, "proposed")  # warm-up: kernels, imports
ts, tp = [], []
for i in range(20):
    p = dataclasses.replace(rig.paper, B=rig.paper.B * (1.0 + 0.003 * (i + 1)))
    r = dataclasses.replace(rig, paper=p)
    a = time.perf_counter(); make_plant(r, "rig"); b = time.perf_counter()
    build_controller(r, "proposed"); c = time.perf_counter()
    ts.append(c - a); tp.append(b - a)
print(statistics.median(ts), statistics.median(tp))
"""


def copy_src(rev: str | None, dest: Path) -> Path:
    """``src/`` of revision ``rev`` (git archive), or of this working tree, into ``dest``."""
    dest.mkdir(parents=True)
    if rev is None:
        shutil.copytree(
            ROOT / "src" / "pneutrack",
            dest / "pneutrack",
            ignore=shutil.ignore_patterns("__pycache__"),
        )
    else:
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", rev, "src/pneutrack"],
            check=True,
            capture_output=True,
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
        shutil.move(str(dest / "src" / "pneutrack"), str(dest / "pneutrack"))
    return dest


def run(src: Path, args: list[str], cwd: Path) -> float:
    """Wall time [s] of ``python -m pneutrack ARGS`` with ``src`` first on the path."""
    return _timed(src, ["-m", "pneutrack", *args], cwd)


def _timed(src: Path, argv: list[str], cwd: Path) -> float:
    """Wall time [s] of ``python ARGV`` with ``src`` first on the path, output discarded."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, *argv], cwd=cwd, env=env, check=True,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    return time.perf_counter() - t0


FLOOR_MODULE = """
from numba import njit


@njit(cache=True)
def one(x):
    return x + 1.0
"""


def floors(work: Path, repeats: int) -> dict[str, float]:
    """Median wall times [s] of the start-up floors (item 4 of the module docstring)."""
    d = work / "floor"
    d.mkdir(parents=True, exist_ok=True)
    (d / "floor_mod.py").write_text(FLOOR_MODULE)
    cases = {
        "floor_python_numpy": "import numpy",
        "floor_numba": "import floor_mod; floor_mod.one(1.0)",
        "floor_matplotlib": "import matplotlib.figure",
    }
    run_code(d, cases["floor_numba"], [], d)  # fills numba's cache
    out: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(repeats):
        for key, code in cases.items():
            out[key].append(run_code(d, code, [], d))
    return {k: statistics.median(v) for k, v in out.items()}


def has_option(src: Path, command: str, option: str) -> bool:
    """Whether ``pneutrack COMMAND`` of ``src`` has ``option`` (its --help lists it)."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run(
        [sys.executable, "-m", "pneutrack", command, "--help"],
        env=env, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    return option in out


UNRASTERED = r"""
import sys
from pneutrack.report import figures
figures.render = lambda fig, formats=("png", "svg"): {f: b"" for f in formats}
from pneutrack.cli import main
sys.exit(main(["reproduce", "--out", sys.argv[1]]))
"""
"""``reproduce`` with every figure built but not drawn or encoded (the forked workers
inherit the patched ``render``): what the reproduction costs apart from rasterizing."""


def run_code(src: Path, code: str, args: list[str], cwd: Path) -> float:
    """Wall time [s] of ``python -c CODE ARGS`` with ``src`` first on the path."""
    return _timed(src, ["-c", code, *args], cwd)


def setup_times(src: Path) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": str(src)}
    out = subprocess.run(
        [sys.executable, "-c", SETUP_SCRIPT], env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), float(out[1])


def clear_caches(src: Path) -> None:
    for d in src.rglob("__pycache__"):
        shutil.rmtree(d)


def measure(
    versions: dict[str, Path], work: Path, repeats: int, with_reproduce: bool
) -> dict[str, dict[str, float]]:
    """Every quantity for every version, the versions interleaved run by run (A B A B ...)
    so that a machine that speeds up or slows down during the benchmark affects both."""
    work.mkdir(parents=True, exist_ok=True)
    sim_args = ["simulate", "--scenario", "fig8a", "--controller", "proposed", "--plant", "rig"]
    res: dict[str, dict[str, float]] = {v: {} for v in versions}
    samples: dict[str, dict[str, list[float]]] = {v: {} for v in versions}

    def add(v: str, key: str, value: float) -> None:
        samples[v].setdefault(key, []).append(value)

    if with_reproduce:
        for v, src in versions.items():
            clear_caches(src)
            add(v, "reproduce_fresh", run(src, ["reproduce", "--out", str(work / v / "f")], work))
        head = list(versions)[-1]
        for i in range(repeats):
            for v, src in versions.items():
                out = str(work / v / f"w{i}")
                add(v, "reproduce_warm", run(src, ["reproduce", "--out", out], work))
            out = str(work / head / f"u{i}")
            add(head, "reproduce_unrastered", run_code(versions[head], UNRASTERED, [out], work))
    no_report = {v: has_option(src, "simulate", "--no-report") for v, src in versions.items()}
    for v, src in versions.items():
        run(src, [*sim_args, "--out", str(work / v / "sim-warmup")], work)
    for i in range(repeats):
        for v, src in versions.items():
            add(v, "simulate", run(src, [*sim_args, "--out", str(work / v / f"s{i}")], work))
            if no_report[v]:
                nr = [*sim_args, "--no-report", "--out", str(work / v / f"n{i}")]
                add(v, "simulate_no_report", run(src, nr, work))
    for v, src in versions.items():
        setup, calib = setup_times(src)
        add(v, "setup_new_rig", setup)
        add(v, "calibration_new_rig", calib)
    for v in versions:
        res[v] = {k: statistics.median(x) for k, x in samples[v].items()}
        # Like with like: a version without --no-report writes no figure in simulate
        # (ea1fea7 wrote the log and manifest only), so its simulate is the log-only row.
        log_only = "simulate_no_report" if no_report[v] else "simulate"
        res[v]["simulate_log_only"] = res[v][log_only]
        if not no_report[v]:
            del res[v]["simulate"]
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="ea1fea7", help="git revision of the baseline")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skip-reproduce", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        versions = {
            f"baseline {a.baseline}": copy_src(a.baseline, t / "base"),
            "this checkout": copy_src(None, t / "head"),
        }
        results = measure(versions, t / "work", a.repeats, not a.skip_reproduce)
        floor = floors(t / "work", a.repeats)
    base, head = results.values()
    print(f"{os.cpu_count()} cores; medians of {a.repeats} (set-up: median of 20 rigs)")
    print(f"{'quantity':<44s} {'baseline':>10s} {'now':>10s} {'ratio':>7s}  target")
    rows = [
        ("simulate fig8a proposed, whole process [s]", "simulate_log_only", 1.0, "<= 0.8 s"),
        ("  (log only: baseline's simulate, --no-report now)", "", 1.0, ""),
        ("  with its figure and report.html (default) [s]", "simulate", 1.0, ""),
        ("new rig: calibration + build [ms]", "setup_new_rig", 1e3, "<= 20 ms"),
        ("new rig: calibration alone [ms]", "calibration_new_rig", 1e3, ""),
        ("reproduce, warm [s]", "reproduce_warm", 1.0, "<= 5 s"),
        ("  figures built, not rasterized [s]", "reproduce_unrastered", 1.0, ""),
        ("reproduce, fresh copy (no caches) [s]", "reproduce_fresh", 1.0, "<= 12 s"),
    ]
    for label, key, scale, target in rows:
        if not key:
            print(label)
        elif key in head and key in base:
            b, h = base[key] * scale, head[key] * scale
            print(f"{label:<44s} {b:10.3f} {h:10.3f} {b / h:7.1f}  {target}")
        elif key in head:
            print(f"{label:<44s} {'-':>10s} {head[key] * scale:10.3f} {'':7s}  {target}")
    print("floors, whole processes (no pneutrack) [s]:")
    for label, key in (
        ("python + import numpy", "floor_python_numpy"),
        ("import numba + one cached @njit call", "floor_numba"),
        ("import matplotlib.figure", "floor_matplotlib"),
    ):
        print(f"  {label:<42s} {floor[key]:10.3f}")


if __name__ == "__main__":
    main()
