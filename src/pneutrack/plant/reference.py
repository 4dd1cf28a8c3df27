"""The previous rig calibration, with scipy's fsolve: a reference to verify the compiled one.

:func:`make_plant_fsolve` is the rig plant of :func:`pneutrack.plant.make_plant` as it was
computed before the fixed point was compiled: the same fixed point in Python, each pass
solving each cylinder's equilibrium with ``scipy.optimize.fsolve`` (MINPACK hybrd,
``xtol=1e-13``) from the same start points and accepting it at the same residual. It
shares the flow law, the small-signal gains and the calibration formulas with the
compiled path, so a comparison isolates the root finder and the compiled iteration.

Not on any production path: nothing in the package imports this module. The plant's
tests and the calibration benchmark import it to compare in the same run. Importing it
imports scipy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import fsolve

from pneutrack.errors import ParameterError
from pneutrack.params import RigParams
from pneutrack.plant import RIG, Plant, _assemble
from pneutrack.plant.calibration import (
    ValveCalibration,
    calibrate_valves,
    calibration_result,
    small_signal_gains,
)
from pneutrack.plant.equilibrium import P_SCALE, TOL, U_SCALE
from pneutrack.plant.packed import I_CA, I_CB, pack_parameters
from pneutrack.plant.valves import chamber_flows_rig

__all__ = ["equilibrium_rig_fsolve", "calibrated_rig_fsolve", "make_plant_fsolve"]

Array = NDArray[np.float64]

_SCALE = np.array([P_SCALE, P_SCALE, U_SCALE])


def equilibrium_rig_fsolve(rig: RigParams, pp: Array) -> tuple[Array, Array]:
    """Solve, per cylinder, G_1 = G_2 = 0 and A1 P_1 - A2 P_2 = F0/2 for (P_1, P_2, u)."""
    p = rig.paper
    P = np.zeros(4)
    u0 = np.zeros(2)
    for j, c_max in enumerate((pp[I_CA], pp[I_CB])):

        def eqs(z: Array, c_max: float = c_max) -> Array:
            p1, p2, u = z * _SCALE
            g1, g2 = chamber_flows_rig(u, c_max, p1, p2, pp)
            return np.array(
                [
                    g1 / (p.k_p0 * 1e5),
                    g2 / (p.k_p0 * 1e5),
                    (p.A1 * p1 - p.A2 * p2 - 0.5 * p.F0) / 100.0,
                ]
            )

        edge = rig.valve.dead_band + 0.01
        for u_start in (0.0, -edge, edge):
            z0 = np.array([p.P10, p.P20, u_start]) / _SCALE
            sol, info, ier, msg = fsolve(eqs, z0, full_output=True, xtol=1e-13)
            if ier == 1 and np.max(np.abs(eqs(sol))) <= TOL:
                break
        if ier != 1 or np.max(np.abs(eqs(sol))) > TOL:
            raise ParameterError(
                f"virtual rig: no equilibrium holds x0 = {p.x0} m, F0 = {p.F0} N ({msg.strip()}); "
                "check [supply] P_s and [paper] P10, P20"
            )
        p1, p2, u = sol * _SCALE
        if abs(u) >= rig.valve.u_max:
            raise ParameterError(
                f"virtual rig: holding F0 = {p.F0} N needs u = {u:.3g} V beyond u_max"
            )
        P[2 * j], P[2 * j + 1] = p1, p2
        u0[j] = u
    return P, u0


def calibrated_rig_fsolve(rig: RigParams) -> tuple[ValveCalibration, Array, Array, Array]:
    """:func:`pneutrack.plant.calibration.calibrated_rig` with fsolve, in Python."""
    p = rig.paper
    cal = calibrate_valves(rig)
    C_a, C_b, C_leak = cal.C_a, cal.C_b, cal.C_leak
    for _ in range(20):
        pp = pack_parameters(rig, RIG, C_a, C_b, C_leak)
        P, u0 = equilibrium_rig_fsolve(rig, pp)
        kq, kp = small_signal_gains(pp, P, u0)
        fa = p.k_qa / kq[:2].mean()
        fb = p.k_qb / kq[2:].mean()
        fl = p.k_p0 / kp.mean()
        if max(abs(fa - 1), abs(fb - 1), abs(fl - 1)) < 1e-7:
            break
        C_a, C_b, C_leak = C_a * fa, C_b * fb, C_leak * fl
    else:
        raise ParameterError(
            "virtual rig: valve calibration did not converge; check [supply] and [valve]"
        )
    return calibration_result(rig, (C_a, C_b, C_leak), P, kq, kp), pp, P, u0


def make_plant_fsolve(rig: RigParams) -> Plant:
    """The ``'rig'`` plant of ``rig`` calibrated by :func:`calibrated_rig_fsolve`."""
    cal, pp, P, u0 = calibrated_rig_fsolve(rig)
    return _assemble(rig, "rig", RIG, pp, cal, P, u0)
