"""Benchmark: cost of building the virtual rig's plant, ``make_plant(rig, "rig")``.

Run ``python benchmarks/bench_calibration.py [--reps N]``. Prints medians of:

1. ``make_plant(rig, "rig")`` for a new rig each repetition (Newton equilibria in Python
   around the compiled flow law, inside the calibration fixed point), against the former solver,
   :func:`pneutrack.plant.reference.make_plant_fsolve` (scipy's fsolve per cylinder inside
   the same fixed point in Python), measured alternately in the same run, and their ratio.
   Each repetition uses a rig never seen before (``dataclasses.replace`` of ``paper.B``),
   so nothing can be cached; both are warmed up (kernels loaded, scipy imported) first.
2. In fresh processes (numba's on-disk cache warm): ``import pneutrack.plant`` and the
   first ``make_plant(rig, "rig")``, which also pays numba's one-time set-up, for both.

Target: <= 2 ms per new rig once the kernels are loaded. The machine may be noisy (two
shared cores): read medians and ratios. Figures are printed, never asserted.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace

from pneutrack.params import RigParams, load_rig
from pneutrack.plant import Plant, make_plant
from pneutrack.plant.reference import make_plant_fsolve

FRESH = """
import time
t0 = time.perf_counter()
import pneutrack.plant
from pneutrack.params import load_rig
t1 = time.perf_counter()
{build}
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""
BUILDS = {
    "newton": "pneutrack.plant.make_plant(load_rig(None), 'rig')",
    # The former make_plant imported scipy.optimize on its first call: so does this.
    "fsolve": "from pneutrack.plant.reference import make_plant_fsolve\n"
    "make_plant_fsolve(load_rig(None))",
}


def new_rig(rig: RigParams, i: int) -> RigParams:
    """A rig not built before: Table 1 with B scaled by 1 + i 1e-6."""
    return replace(rig, paper=replace(rig.paper, B=rig.paper.B * (1.0 + 1e-6 * (i + 1))))


def alternate(
    builders: dict[str, Callable[[RigParams], Plant]], rig: RigParams, reps: int
) -> dict[str, list[float]]:
    """Seconds per build of each builder, alternating builders, a new rig for every build."""
    times: dict[str, list[float]] = {name: [] for name in builders}
    i = 0
    for _ in range(reps):
        for name, build in builders.items():
            r = new_rig(rig, i)
            i += 1
            t = time.perf_counter()
            build(r)
            times[name].append(time.perf_counter() - t)
    return times


def fresh_process(build: str, reps: int) -> tuple[float, float]:
    """Medians over ``reps`` fresh interpreters: (import pneutrack.plant, first build) [s]."""
    imports, firsts = [], []
    for _ in range(reps):
        out = subprocess.run(
            [sys.executable, "-c", FRESH.format(build=build)],
            capture_output=True,
            text=True,
            check=True,
        )
        a, b = (float(v) for v in out.stdout.split())
        imports.append(a)
        firsts.append(b)
    return statistics.median(imports), statistics.median(firsts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=50, help="repetitions per solver (>= 20)")
    ap.add_argument("--fresh", type=int, default=5, help="fresh processes per solver")
    args = ap.parse_args()
    rig = load_rig(None)
    builders: dict[str, Callable[[RigParams], Plant]] = {
        "newton": lambda r: make_plant(r, "rig"),
        "fsolve": make_plant_fsolve,
    }
    alternate(builders, rig, 3)  # warm up: kernels loaded, scipy.optimize imported
    times = alternate(builders, rig, max(args.reps, 20))
    med = {name: statistics.median(t) for name, t in times.items()}
    print(f"make_plant(rig, 'rig') for a new rig, median of {len(times['newton'])}:")
    for name, t in times.items():
        print(f"  {name:9s} {1e6 * med[name]:9.1f} us   (min {1e6 * min(t):.1f} us)")
    print(f"  ratio fsolve / newton: {med['fsolve'] / med['newton']:.1f}")
    print(f"\nfresh processes (numba cache warm), median of {args.fresh}:")
    for name, build in BUILDS.items():
        imp, first = fresh_process(build, args.fresh)
        print(
            f"  {name:9s} import pneutrack.plant {1e3 * imp:6.0f} ms,"
            f" first build {1e3 * first:6.0f} ms"
        )


if __name__ == "__main__":
    main()
