"""Benchmark: ``identify`` on the shipped plan's logs (83.5 s at 1 kHz) from the virtual rig.

Run ``python benchmarks/bench_identify.py [--reps 3]``. Simulates the four experiments of
``pneutrack identify --plan`` with the P controller on the default virtual rig, then
prints, medians over ``--reps`` repetitions:

1. the baseline: one evaluation of the fit's model over every log (the compiled replay of
   all segments), and the closed-loop simulation of the logs themselves;
2. the whole fit from a base file 25-100 % off (what ``identify`` spends), its number of
   evaluations, its time per second of log, and its errors against the true values;

both for the rig model (the default) and the paper model (``--model paper``).

Target (issue 12): 60 s of logs identified in <= 60 s on the 2-core machine. Figures are
printed, never asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pneutrack._types import CHANNELS
from pneutrack.discrete import build_controller
from pneutrack.experiments import plan_scenarios
from pneutrack.identify.fit import FitData, base_theta, fit
from pneutrack.identify.model import (
    MODELS,
    PARAMS,
    initial_states,
    model_pp,
    replay,
    segment_states,
)
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.sim import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    rig = RigParams()
    plant = make_plant(rig, "rig")
    c = {n: i for i, n in enumerate(CHANNELS)}
    logs: list[FitData] = []
    t_sim = []
    for rep in range(args.reps):
        t0 = time.perf_counter()
        runs = [
            (sc.name, simulate(plant, build_controller(rig, ctrl), sc.references(rig)).data)
            for sc, ctrl in plan_scenarios(rig=rig)
        ]
        t_sim.append(time.perf_counter() - t0)
        if rep == 0:
            logs = [
                FitData(name, rig.timing.Ts, np.ascontiguousarray(d[:, [c["u_a"], c["u_b"]]]),
                        d[:, c["x_meas"]].copy(), d[:, c["F_meas"]].copy())
                for name, d in runs
            ]  # fmt: skip
    seconds = sum(d.x.shape[0] for d in logs) * rig.timing.Ts
    base = rig.with_overrides(
        paper={"k_qa": rig.paper.k_qa * 1.3, "k_qb": rig.paper.k_qb * 0.75,
               "k_p0": rig.paper.k_p0 * 2.0, "B": 150.0, "F_c": 15.0},
        friction={"F_s": 25.0, "v_s": 0.02},
    )  # fmt: skip
    true = base_theta(rig)
    print(f"identify benchmark: {len(logs)} logs, {seconds:.1f} s of samples at 1 kHz")
    print(f"  closed-loop simulation of the logs      median {statistics.median(t_sim):7.3f} s")
    for model, (kind, _) in MODELS.items():
        pp = model_pp(rig, true, model)
        t_eval = []
        for _ in range(max(5, args.reps)):
            t0 = time.perf_counter()
            for d in logs:
                seg = segment_states(d.x, d.F, d.Ts, 500, rig.sensors.lsb("x"))
                X0 = np.zeros((seg.m, 10))
                initial_states(pp, seg.x0, seg.v0, seg.F0, np.zeros(seg.m), np.zeros((0, 4)),
                               X0)  # fmt: skip
                out = np.zeros((d.x.shape[0], 6))
                replay(kind, pp, d.u, 0.0, 0.0, seg.starts, seg.lengths, X0, 1, rig.timing.Ts,
                       10, out)  # fmt: skip
            t_eval.append(time.perf_counter() - t0)
        t_fit, nfev = [], 0
        for _ in range(args.reps):
            t0 = time.perf_counter()
            r = fit(base, logs, model=model)
            t_fit.append(time.perf_counter() - t0)
            nfev = r.nfev
        med_eval, med_fit = statistics.median(t_eval), statistics.median(t_fit)
        print(f"model {model!r}:")
        print(f"  one evaluation of the fit's model       median {med_eval * 1e3:7.1f} ms")
        print(f"  whole fit ({nfev} evaluations)           median {med_fit:7.2f} s "
              f"= {med_fit / med_eval:.0f} model evaluations")  # fmt: skip
        print(f"  fit time per second of log: {med_fit / seconds:.3f} s/s "
              f"(target <= 1 s/s: 60 s of logs in <= 60 s)")  # fmt: skip
        errs = ", ".join(
            f"{n} {100 * (r.value(n) / true[PARAMS.index(n)] - 1):+.1f} %" for n in PARAMS[:7]
        )
        print(f"  error against the true values: {errs}")


if __name__ == "__main__":
    main()
