"""Fixed-step sampled closed-loop simulator (compiled with numba).

One control sample k, at t_k = k Ts::

    y_k    = measure(X(t_k))                 load cell ([sensors] load_cell) and potentiometer:
                                             ideal (paper) or noisy 12-bit A/D (rig)
    w_k    = (F_ref_k - F0, x_ref_k - x0, y_k - (F0, x0))
    u_k    = controller.step(w_k)            the same kernels the real-time loop runs
                                             (reference shaping, when on, first)
    u_da   = D/A(u_k)                        ideal (paper) or 12-bit around the 5 V centre (rig)
    X(t_k+1) = RK4^substeps(X(t_k), u held)  zero-order hold on [t_k, t_k+1)
                                             (or u_{k-1} with a one-sample computation delay)

Row k of the result holds t_k, the references, the true F and x at t_k, the measurements,
the command u_k and the chamber pressures at t_k. The true F is the load cell's reading
before noise and quantization (:func:`pneutrack.plant.kernels.load_cell_force`): F of
Eq. (6) with ``[sensors] load_cell = "eq6"`` (the default), twice the rod force in the
coupling with ``"coupling"``; Eq. (6) itself is always A1 (P_a1 + P_b1) - A2 (P_a2 + P_b2)
of the pressure columns.

The converter arithmetic (:mod:`pneutrack.sensors`) and the hold-and-integrate step
(:mod:`pneutrack.sampled`) are the compiled functions that the counts-level virtual rig
(:class:`pneutrack.rig.virtual.VirtualRig`) also uses, so both produce the same numbers
to round-off.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pneutrack._types import CHANNELS, Array
from pneutrack.discrete import StateSpaceController, controller_step, controller_step_fc
from pneutrack.errors import ParameterError, SimulationDiverged
from pneutrack.friction import FC_MODE, FC_TRIALS, MODE_NAMES
from pneutrack.plant import I_LOAD_CELL, PAPER, Plant, force, load_cell_force
from pneutrack.results import SimResult
from pneutrack.sampled import STATUS_OK, STATUS_TEXT, advance, hold
from pneutrack.sensors import dac, measure, sensor_model, sensor_noise
from pneutrack.shaping import shape_references

__all__ = ["simulate"]


def _friction_meta(controller: StateSpaceController) -> dict[str, object] | None:
    """Friction compensation's settings and where it ended (mode, trials), or None."""
    if controller.friction is None:
        return None
    fc = controller.friction_state
    return {
        **controller.friction.to_dict(),
        "final_mode": MODE_NAMES[int(fc[FC_MODE])],
        "trials": int(fc[FC_TRIALS]),
    }


@njit(cache=True)
def _loop(
    kind: int,
    pp: Array,
    X: Array,
    mode: int,
    S: Array,
    n_c: int,
    u_max: float,
    xc: Array,
    sh: Array,
    fc: Array,
    refs: Array,
    noise: Array,
    op: Array,
    sc: Array,
    nsub: int,
    h: float,
    delay: int,
    u_prev: Array,
    out: Array,
) -> tuple[int, int]:  # pragma: no cover - compiled
    n = refs.shape[0]
    work = np.zeros((6, X.shape[0]))
    y = np.zeros(2)
    w = np.zeros(4)
    u = np.zeros(2)
    ua = np.zeros(2)
    scratch = np.zeros(n_c + 2)
    c = np.zeros(2)
    Ts = h * nsub
    # The load-cell model is tested once, not per sample inside load_cell_force: that test
    # in the loop made the default (Eq. 6) loop 2-3 % slower.
    eq6 = pp[I_LOAD_CELL] == 0.0
    for k in range(n):
        F = force(X, pp) if eq6 else load_cell_force(kind, pp, X)
        measure(F, X[0], noise[k, 0], noise[k, 1], sc, y)
        w[0] = refs[k, 0] - op[0]
        w[1] = refs[k, 1] - op[1]
        w[2] = y[0] - op[0]
        w[3] = y[1] - op[1]
        raw_x = w[1]
        if sh.shape[0] > 0:
            shape_references(sh, w)
        if fc.shape[0] > 0:
            controller_step_fc(S, n_c, u_max, xc, w, raw_x, u, scratch, fc, c)
        else:
            controller_step(S, n_c, u_max, xc, w, u, scratch)
        row = out[k]
        row[0] = k * Ts
        row[1] = refs[k, 0]
        row[2] = refs[k, 1]
        row[3] = F
        row[4] = X[0]
        row[5] = y[0]
        row[6] = y[1]
        row[7] = u[0]
        row[8] = u[1]
        row[9] = X[2]
        row[10] = X[3]
        row[11] = X[4]
        row[12] = X[5]
        hold(dac(u[0], sc), dac(u[1], sc), delay, u_prev, ua)
        mode, status = advance(kind, pp, X, mode, ua, h, nsub, work)
        if status != STATUS_OK:
            return k + 1, status
    return n, STATUS_OK


def simulate(
    plant: Plant,
    controller: StateSpaceController,
    references: Array,
    *,
    seed: int = 0,
    ideal_sensors: bool | None = None,
    substeps: int | None = None,
    delay_samples: int | None = None,
    reset: bool = True,
) -> SimResult:
    """Run the sampled closed loop from the plant's equilibrium.

    Parameters
    ----------
    plant : Plant
        From :func:`pneutrack.plant.make_plant`; starts at its equilibrium.
    controller : StateSpaceController
        Stepped once per sample; reset to zero state first unless ``reset`` is False.
    references : ndarray, shape (n, 2)
        Absolute (F_ref [N], x_ref [m]) at t_k = k Ts.
    seed : int
        Seed of the sensor noise (rig sensors only).
    ideal_sensors : bool, optional
        Default: ideal for the paper plant, 12-bit noisy converters for the rig.
    substeps : int, optional
        RK4 steps per sample; default ``rig.timing.substeps``.
    delay_samples : int, optional
        0 or 1; default ``rig.timing.delay_samples`` for the rig, 0 for the paper plant.

    Raises
    ------
    SimulationDiverged
        NaN or a pressure outside (0, 100 bar); ``.partial`` holds the samples so far.
    """
    rig = plant.rig
    refs = np.ascontiguousarray(np.asarray(references, dtype=np.float64))
    if refs.ndim != 2 or refs.shape[1] != 2 or refs.shape[0] < 1:
        raise ParameterError(f"references must have shape (n, 2) with n >= 1, got {refs.shape}")
    if not np.all(np.isfinite(refs)):
        raise ParameterError("references contain NaN or infinite values")
    if abs(controller.Ts - rig.timing.Ts) > 1e-12 * rig.timing.Ts:
        raise ParameterError(
            f"controller Ts = {controller.Ts} s differs from [timing] Ts = {rig.timing.Ts} s"
        )
    ideal = plant.kind == PAPER if ideal_sensors is None else ideal_sensors
    nsub = rig.timing.substeps if substeps is None else int(substeps)
    if nsub < 1:
        raise ParameterError(f"substeps = {nsub}: allowed >= 1")
    delay = (
        (rig.timing.delay_samples if plant.kind != PAPER else 0)
        if delay_samples is None
        else delay_samples
    )
    if delay not in (0, 1):
        raise ParameterError(f"delay_samples = {delay}: allowed 0 or 1")
    sm = sensor_model(rig, ideal)
    n = refs.shape[0]
    noise = sensor_noise(sm, n, seed)
    if reset:
        controller.reset()
    X = plant.equilibrium.X.copy()
    op = np.array([rig.paper.F0, rig.paper.x0])
    out = np.zeros((n, len(CHANNELS)))
    u_prev = np.array(
        [dac(plant.equilibrium.u0[0], sm.vector), dac(plant.equilibrium.u0[1], sm.vector)]
    )
    rows, status = _loop(
        plant.kind, plant.pp, X, 1, controller.S, controller.order, controller.u_max,
        controller._xc, controller.shaper_state, controller.friction_state, refs, noise, op,
        sm.vector, nsub, rig.timing.Ts / nsub, delay, u_prev, out,
    )  # fmt: skip
    meta = {
        "plant": plant.name,
        "controller": controller.name,
        "anti_windup": controller.anti_windup,
        "shaping": controller.shaping.to_dict() if controller.shaping is not None else None,
        "friction_comp": _friction_meta(controller),
        "seed": seed,
        "Ts": rig.timing.Ts,
        "substeps": nsub,
        "delay_samples": delay,
        "ideal_sensors": ideal,
        "load_cell": rig.sensors.load_cell,
        "status": "ok" if status == STATUS_OK else STATUS_TEXT[status],
    }
    result = SimResult(out[:rows], meta)
    if status != STATUS_OK:
        t = (rows - 1) * rig.timing.Ts
        raise SimulationDiverged(
            f"simulation diverged at t = {t:.4f} s: {STATUS_TEXT[status]} "
            f"(plant {plant.name!r}, controller {controller.name!r})",
            partial=result,
        )
    return result
