"""Benchmark: cost of one sample of the proposed controller (order 11, 4 inputs, 2 outputs).

Run ``python benchmarks/bench_controller.py``. Prints medians over many repeats of:

1. ``StateSpaceController.step(w)`` called from Python (the real-time loop's path);
2. the same update written in plain numpy (``x = A x + B w``, ``u = clip(C x + D w)``);
3. the compiled kernel ``controller_step`` called from Python directly;
4. ``controller_step`` inside a numba-compiled loop (the simulator's path), per step.

Targets (issue 3): <= 2 us per Python call, <= 0.2 us per step inside the compiled loop.
Last, the step from Python with every option beyond the paper on (anti-windup, shaping,
friction compensation), as a ratio to the plain step measured in the same run.
Figures are printed, never asserted.
"""

from __future__ import annotations

import platform
import statistics
import timeit
from collections.abc import Callable

import numba
import numpy as np
from numba import njit

from pneutrack.discrete import _controller_step_generic, build_controller, controller_step
from pneutrack.params import RigParams

REPEATS = 200
NUMBER = 2000
N_LOOP = 100_000


@njit(cache=False)
def compiled_loop(S, n, u_max, xc, W, u, scratch):  # type: ignore[no-untyped-def]
    """Call the kernel once per row of W, as the simulator's compiled loop does."""
    acc = 0.0
    for k in range(W.shape[0]):
        controller_step(S, n, u_max, xc, W[k], u, scratch)
        acc += u[0]
    return acc


@njit(cache=False)
def compiled_loop_reference(S, n, u_max, xc, W, u, scratch):  # type: ignore[no-untyped-def]
    """The same loop over the row-by-row reference kernel (the original implementation)."""
    acc = 0.0
    for k in range(W.shape[0]):
        _controller_step_generic(S, n, u_max, xc, W[k], u, scratch)
        acc += u[0]
    return acc


def per_call(
    fn: Callable[[], object], number: int = NUMBER, repeats: int = REPEATS
) -> tuple[float, float]:
    """(median, min) seconds per call over ``repeats`` batches of ``number`` calls."""
    t = [x / number for x in timeit.repeat(fn, number=number, repeat=repeats)]
    return statistics.median(t), min(t)


def fmt(label: str, med: float, best: float) -> str:
    return f"  {label:<46s} median {med * 1e9:8.1f} ns   min {best * 1e9:8.1f} ns"


def bench_one(rig: RigParams, aw: bool, w: np.ndarray, W: np.ndarray) -> None:
    """Print the four figures for the proposed controller with or without anti-windup."""
    ctrl = build_controller(rig, "proposed", anti_windup=aw)
    n = ctrl.order
    print(f"\nproposed controller, order {n}, Ts = {ctrl.Ts} s, anti_windup = {aw}")
    ctrl.step(w)  # compile / warm up
    med, best = per_call(lambda: ctrl.step(w))
    tgt = "   (target <= 2000 ns)" if not aw else ""
    print(fmt("StateSpaceController.step(w) from Python", med, best) + tgt)

    S, xc, u, scratch, umax = ctrl.S, ctrl._xc, ctrl._u, ctrl._scratch, ctrl.u_max
    med, best = per_call(lambda: controller_step(S, n, umax, xc, w, u, scratch))
    print(fmt("controller_step(...) called from Python", med, best))

    A, B, C, D, L = ctrl.A, ctrl.B, ctrl.C, ctrl.D, ctrl.L
    x = np.zeros(n)

    def numpy_step() -> np.ndarray:
        nonlocal x
        v = C @ x + D @ w
        us = np.clip(v, -umax, umax)
        x = A @ x + B @ w + L @ (us - v)
        return us

    med, best = per_call(numpy_step)
    print(fmt("plain numpy step (A@x + B@w, clip)", med, best))

    xc2, u2, sc2 = np.zeros(n), np.zeros(2), np.zeros(n + 2)
    for label, loop in (
        ("inside a compiled loop, per step", compiled_loop),
        ("  same, row-by-row reference kernel", compiled_loop_reference),
    ):
        loop(S, n, umax, xc2, W[:10], u2, sc2)  # compile
        t = timeit.repeat(lambda loop=loop: loop(S, n, umax, xc2, W, u2, sc2), number=1, repeat=31)
        med, best = statistics.median(t) / W.shape[0], min(t) / W.shape[0]
        tgt = "   (target <= 200 ns)" if not aw and loop is compiled_loop else ""
        print(fmt(label, med, best) + tgt)


def main() -> None:
    rig = RigParams()
    print(
        f"pneutrack controller benchmark  (python {platform.python_version()}, "
        f"numpy {np.__version__}, numba {numba.__version__}, {platform.machine()})"
    )
    rng = np.random.default_rng(0)
    w = rng.normal(size=4) * np.array([1.0, 1e-5, 1.0, 1e-5])
    W = rng.normal(size=(N_LOOP, 4)) * np.array([1.0, 1e-5, 1.0, 1e-5])
    for aw in (False, True):
        bench_one(rig, aw, w, W)
    plain = build_controller(rig, "proposed")
    full = build_controller(
        rig, "proposed", anti_windup=True, shaping=True, friction_comp=True
    )  # fmt: skip
    print("\nStateSpaceController.step(w) from Python, interleaved batches:")
    meds = {}
    plain.step(w)  # compile / warm up both paths
    full.step(w)
    for label, c in (("paper's controller", plain), ("all options beyond the paper", full)):
        meds[label] = per_call(lambda c=c: c.step(w))
        print(fmt(label, *meds[label]))
    ratio = meds["all options beyond the paper"][0] / meds["paper's controller"][0]
    print(f"  ratio of medians: {ratio:.2f}")


if __name__ == "__main__":
    main()
