"""Simulator speed: the compiled sampled loop against solve_ivp on the same right-hand side.

Run:  python benchmarks/bench_sim.py [--quick]

Prints, for 10 s of the P loop (fig7a) on the virtual rig:
- the accuracy of each internal step against one ten times finer (the largest step within
  0.1 % is the one used, [timing] substeps);
- the JIT compile time (a fresh process with an empty numba cache);
- simulated seconds per wall-clock second of the numba simulator (median of repeats) and of
  scipy.integrate.solve_ivp (RK45) driven one control sample at a time with the same
  sensors, controller and compiled right-hand side, and their ratio; again with viscous
  friction only, where RK45 is not slowed down by the friction discontinuity.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def accuracy_table(rig, plant, ctrl, refs):  # type: ignore[no-untyped-def]
    from pneutrack.sim import simulate

    rows = []
    for ns in (1, 2, 4, 5):
        a = simulate(plant, ctrl, refs, ideal_sensors=True, substeps=ns)
        b = simulate(plant, ctrl, refs, ideal_sensors=True, substeps=10 * ns)
        rel = max(np.abs(a[c] - b[c]).max() / np.ptp(b[c]) for c in ("x", "F"))
        rows.append((ns, rig.timing.Ts / ns, rel))
    return rows


def solve_ivp_run(rig, plant, ctrl, refs, seed: int) -> float:  # type: ignore[no-untyped-def]
    """Wall time of the same loop with solve_ivp integrating each sample interval."""
    from scipy.integrate import solve_ivp

    from pneutrack.plant import NX, force, rhs
    from pneutrack.sensors import dac, measure, sensor_model, sensor_noise

    sm = sensor_model(rig, ideal=False)
    noise = sensor_noise(sm, len(refs), seed)
    X = plant.equilibrium.X.copy()
    op = np.array([rig.paper.F0, rig.paper.x0])
    y = np.zeros(2)
    w = np.zeros(4)
    dX = np.zeros(NX)
    ctrl.reset()
    Ts = rig.timing.Ts
    scale = np.array([1e-6, 1e-5, 1.0, 1.0, 1.0, 1.0, 1e-4, 1e-1, 1e-4, 1e-1])

    t0 = time.perf_counter()
    for k in range(len(refs)):
        measure(force(X, plant.pp), X[0], noise[k, 0], noise[k, 1], sm.vector, y)
        w[:2] = refs[k] - op
        w[2:] = y - op
        u = ctrl.step(w)
        ua = np.array([dac(u[0], sm.vector), dac(u[1], sm.vector)])

        def f(t: float, Xs: np.ndarray, ua: np.ndarray = ua) -> np.ndarray:
            rhs(plant.kind, plant.pp, Xs, ua, 0, dX)
            return dX.copy()

        sol = solve_ivp(f, (k * Ts, (k + 1) * Ts), X, method="RK45", rtol=1e-6, atol=scale)
        X = sol.y[:, -1].copy()
        X[0] = min(max(X[0], 0.0), rig.paper.L)
    return time.perf_counter() - t0


def compile_time() -> float:
    """First simulate() in a fresh process with an empty numba cache, minus a warm run."""
    code = (
        "import time\n"
        "t0 = time.perf_counter()\n"
        "from pneutrack.params import RigParams\nfrom pneutrack.plant import make_plant\n"
        "from pneutrack.discrete import build_controller\n"
        "from pneutrack.scenarios import load_scenario\n"
        "from pneutrack.sim import simulate\n"
        "r = RigParams(); p = make_plant(r, 'rig'); c = build_controller(r, 'p')\n"
        "refs = load_scenario('fig7a').with_duration(10.0).references(r)\n"
        "t1 = time.perf_counter(); simulate(p, c, refs); t2 = time.perf_counter()\n"
        "simulate(p, c, refs); t3 = time.perf_counter()\n"
        "print(t2 - t1 - (t3 - t2), t1 - t0)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
        )
    jit, imports = (float(v) for v in out.stdout.split())
    return jit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, 1 s of solve_ivp")
    args = ap.parse_args()

    from pneutrack.discrete import build_controller
    from pneutrack.params import RigParams
    from pneutrack.plant import make_plant
    from pneutrack.scenarios import load_scenario
    from pneutrack.sim import simulate

    rig = RigParams()
    plant = make_plant(rig, "rig")
    ctrl = build_controller(rig, "p")
    T = 10.0
    refs = load_scenario("fig7a").with_duration(T).references(rig)
    simulate(plant, ctrl, refs[:10])  # warm (loads the cache or compiles)

    print("accuracy of the internal step, fig7a P loop on the rig, 10 s, noise off")
    print("  substeps  step [ms]  max |y - y_fine| / range(y)  (fine = 10x smaller step)")
    chosen = None
    for ns, h, rel in accuracy_table(rig, plant, ctrl, refs):
        ok = rel < 1e-3
        if ok and chosen is None:
            chosen = ns
        print(f"  {ns:8d}  {h * 1e3:9.3f}  {rel:.2e}{'  <= 0.1 %' if ok else ''}")
    print(
        f"  largest step within 0.1 %: substeps = {chosen} ({rig.timing.Ts / chosen * 1e3:.2f} ms);"
        f" [timing] substeps = {rig.timing.substeps}"
    )

    reps = 5 if args.quick else 15

    def median_wall(p) -> float:  # type: ignore[no-untyped-def]
        walls = []
        for _ in range(reps):
            t0 = time.perf_counter()
            simulate(p, ctrl, refs)
            walls.append(time.perf_counter() - t0)
        return statistics.median(walls)

    w_numba = median_wall(plant)
    print(
        f"\nnumba simulator, {T:.0f} s, substeps {rig.timing.substeps}: "
        f"median wall {w_numba * 1e3:.1f} ms"
        f" over {reps} runs -> {T / w_numba:.0f} x real time"
    )

    T_ivp = 1.0 if args.quick else 2.0
    n_ivp = round(T_ivp / rig.timing.Ts)
    w_ivp = solve_ivp_run(rig, plant, ctrl, refs[:n_ivp], seed=0)
    print(
        f"solve_ivp RK45 per control sample, first {T_ivp:.0f} s of the same run: "
        f"wall {w_ivp:.2f} s"
        f" -> {T_ivp / w_ivp:.1f} x real time"
    )
    ratio = (T / w_numba) / (T_ivp / w_ivp)
    print(f"ratio numba / solve_ivp (simulated s per wall s): {ratio:.0f}")
    # The Coulomb and stiction terms make RK45 crawl near v = 0; the smooth (viscous-only)
    # right-hand side is the kinder baseline, so its ratio is the conservative figure.
    smooth = plant.with_viscous_friction_only()
    w_ivp_s = solve_ivp_run(rig, smooth, ctrl, refs[:n_ivp], seed=0)
    w_numba_s = median_wall(smooth)
    print(
        f"viscous friction only: numba {T / w_numba_s:.0f} x real time, solve_ivp "
        f"{T_ivp / w_ivp_s:.1f} x real time, ratio {(T / w_numba_s) / (T_ivp / w_ivp_s):.0f}"
    )
    print(
        f"\nJIT compile time of the simulator (fresh process, empty cache): {compile_time():.2f} s"
    )


if __name__ == "__main__":
    main()
