"""The virtual rig's valve calibration and the equilibria of both plants.

References
----------
Paper, Eqs. (7)-(10), Table 1. ISO 6358-1:2013.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pneutrack.errors import ParameterError
from pneutrack.params import Rig
from pneutrack.plant.packed import I_CA, I_CB, I_PATM, I_PS, RIG, pack_parameters
from pneutrack.plant.valves import chamber_flows_rig, flow

__all__ = ["ValveCalibration", "calibrate_valves", "small_signal_gains", "calibrated_rig"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ValveCalibration:
    """Sonic conductances of the virtual rig's valves and the port gains they give.

    Attributes
    ----------
    C_a, C_b : float
        Main-orifice sonic conductance at full opening of valves a and b [m^3/(s Pa)].
    C_leak : float
        Centre leakage conductance of each port to supply and to exhaust [m^3/(s Pa)].
    port_gains : dict
        One-sided flow gains [(kg/s)/V] at the calibration pressures (cap, rod):
        ``supply->cap``, ``cap->exhaust``, ``supply->rod``, ``rod->exhaust`` per valve.
    k_p : dict
        Flow-pressure coefficient per chamber [(kg/s)/Pa] at the calibration point.
    k_q : dict
        Flow gain per chamber [(kg/s)/V] at the calibration point (empty before the
        fixed point of :func:`calibrated_rig`).
    """

    C_a: float
    C_b: float
    C_leak: float
    port_gains: dict[str, dict[str, float]]
    k_p: dict[str, float]
    k_q: dict[str, float] = field(default_factory=dict)


@njit(cache=True)
def _unit_gains(
    pp: Array, P1: float, P2: float
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """Per unit conductance: psi(P_s, P1), psi(P1, P_atm), psi(P_s, P2), psi(P2, P_atm)
    [kg/s per m^3/(s Pa)] and the leakage's k_p(P1), k_p(P2) (central differences)."""
    ps = pp[I_PS]
    pa = pp[I_PATM]
    kp = np.empty(2)
    for i, P in enumerate((P1, P2)):
        h = 1e-3 * P
        kp[i] = -(
            (flow(1.0, ps, P + h, pp) - flow(1.0, P + h, pa, pp))
            - (flow(1.0, ps, P - h, pp) - flow(1.0, P - h, pa, pp))
        ) / (2 * h)
    return (
        flow(1.0, ps, P1, pp),
        flow(1.0, P1, pa, pp),
        flow(1.0, ps, P2, pp),
        flow(1.0, P2, pa, pp),
        kp[0],
        kp[1],
    )


def calibrate_valves(
    rig: Rig, P_cap: float | None = None, P_rod: float | None = None
) -> ValveCalibration:
    """Choose the rig's conductances so its linearization reproduces Table 1.

    The gains are evaluated at chamber pressures ``P_cap`` and ``P_rod`` (default Table 1's
    P10 and P20); :func:`calibrated_rig` iterates with the rig's own equilibrium pressures.

    Raises
    ------
    ParameterError
        The centre leakage gives no flow-pressure coefficient.

    Notes
    -----
    At centre the flow into a chamber at pressure P changes with the command at one rate
    for u > 0 and another for u < 0: supply->cap and rod->exhaust open for u > 0,
    cap->exhaust and supply->rod for u < 0. Per volt of command,
    ``g_sup(P) = psi(P_s, P) / (u_max - dead_band)`` and ``g_exh(P) = psi(P, P_atm) / (...)``
    with ``psi(P_up, P_down)`` the ISO 6358 flow per unit conductance
    (:func:`pneutrack.plant.valves.flow` with c = 1). C_a is chosen so that the mean of the
    four one-sided gains of valve a at (P10, P20) equals k_qa (likewise b); a
    central-difference linearization sees, for each chamber, the mean of its two one-sided
    gains. The centre leakage C_leak makes the mean flow-pressure coefficient at P10 and
    P20 equal k_p0: ``k_p(P) = C_leak (-d psi(P_s, P)/dP + d psi(P, P_atm)/dP)``.
    """
    p = rig.paper
    P1 = p.P10 if P_cap is None else P_cap
    P2 = p.P20 if P_rod is None else P_rod
    span = rig.valve.u_max - rig.valve.dead_band
    sc, ce, sr, re, kp1, kp2 = _unit_gains(pack_parameters(rig, RIG), P1, P2)
    g = {
        "supply->cap": sc / span,
        "cap->exhaust": ce / span,
        "supply->rod": sr / span,
        "rod->exhaust": re / span,
    }
    mean_g = sum(g.values()) / 4.0
    C_a = p.k_qa / mean_g
    C_b = p.k_qb / mean_g
    kp_mean = 0.5 * (kp1 + kp2)
    if not kp_mean > 0:
        raise ParameterError(
            "valve calibration: the centre leakage gives no flow-pressure coefficient"
        )
    C_leak = p.k_p0 / kp_mean
    gains: dict[str, dict[str, float]] = {
        "a": {k: C_a * val for k, val in g.items()},
        "b": {k: C_b * val for k, val in g.items()},
    }
    kp = {"cap": C_leak * kp1, "rod": C_leak * kp2}
    return ValveCalibration(C_a=C_a, C_b=C_b, C_leak=C_leak, port_gains=gains, k_p=kp)


def small_signal_gains(pp: Array, P: Array, u0: Array) -> tuple[Array, Array]:
    """Flow gains k_q [(kg/s)/V] and flow-pressure coefficients k_p [(kg/s)/Pa] per chamber.

    Central differences of the rig's port flows at chamber pressures P (4,) and spool
    positions u0 (2,), in the paper's sign convention (Eqs. 7-10: inflow for the cap
    chambers a1, b1, outflow for the rod chambers a2, b2). Order (a1, a2, b1, b2).

    Notes
    -----
    Steps: 1e-5 V in u (the flows are linear in u between the kinks at centre and at the
    dead-band edges, so only round-off matters, ~1e-11 relative) and 1e-5 P in P
    (round-off ~1e-11, truncation ~6e-11 relative). The former 1e-2 Pa step left ~5e-9
    relative round-off in k_p, which the fixed point of :func:`calibrated_rig` passed on
    to C_leak and u0, so that a change of P in its last bit moved them by ~3e-9.
    """
    kq = np.zeros(4)
    kp = np.zeros(4)
    hu = 1e-5
    for j, c_max in enumerate((pp[I_CA], pp[I_CB])):
        p1, p2, u = P[2 * j], P[2 * j + 1], u0[j]
        gp = chamber_flows_rig(u + hu, c_max, p1, p2, pp)
        gm = chamber_flows_rig(u - hu, c_max, p1, p2, pp)
        kq[2 * j] = (gp[0] - gm[0]) / (2 * hu)
        kq[2 * j + 1] = -(gp[1] - gm[1]) / (2 * hu)
        h1 = 1e-5 * p1
        h2 = 1e-5 * p2
        kp[2 * j] = -(
            chamber_flows_rig(u, c_max, p1 + h1, p2, pp)[0]
            - chamber_flows_rig(u, c_max, p1 - h1, p2, pp)[0]
        ) / (2 * h1)
        kp[2 * j + 1] = -(
            chamber_flows_rig(u, c_max, p1, p2 + h2, pp)[1]
            - chamber_flows_rig(u, c_max, p1, p2 - h2, pp)[1]
        ) / (2 * h2)
    return kq, kp


def calibrated_rig(rig: Rig) -> tuple[ValveCalibration, Array, Array, Array]:
    """Calibrate the rig's conductances at its own equilibrium (fixed-point iteration).

    Start from :func:`calibrate_valves` at Table 1's pressures; then, at the equilibrium
    that holds (x0, F0), rescale C_a, C_b and C_leak so that the mean small-signal gains
    seen there equal k_qa, k_qb and k_p0 exactly. The equilibrium moves little with the
    conductances, so a few passes converge (the residual is checked).
    """
    p = rig.paper
    cal = calibrate_valves(rig)
    C_a, C_b, C_leak = cal.C_a, cal.C_b, cal.C_leak
    for _ in range(20):
        pp = pack_parameters(rig, RIG, C_a, C_b, C_leak)
        P, u0 = _equilibrium_rig(rig, pp)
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
    final = calibrate_valves(rig, 0.5 * (P[0] + P[2]), 0.5 * (P[1] + P[3]))
    names = ("a1", "a2", "b1", "b2")
    cal = ValveCalibration(
        C_a=float(C_a),
        C_b=float(C_b),
        C_leak=float(C_leak),
        port_gains={
            "a": {k: v * C_a / final.C_a for k, v in final.port_gains["a"].items()},
            "b": {k: v * C_b / final.C_b for k, v in final.port_gains["b"].items()},
        },
        k_p={n: float(v) for n, v in zip(names, kp, strict=True)},
        k_q={n: float(v) for n, v in zip(names, kq, strict=True)},
    )
    return cal, pp, P, u0


def equilibrium_paper(rig: Rig) -> tuple[Array, Array]:
    """Closed form: G = 0 in every chamber and F_a = F_b = F0 / 2 (Eqs. 5-10 at rest).

    With u_a held, G_a1 = G_a2 = 0 gives P_a1 = P10 + d, P_a2 = P20 - d, d = k_qa u_a / k_p0;
    A1 P_a1 - A2 P_a2 = F0/2 then gives d = (F0/2 - A1 P10 + A2 P20) / (A1 + A2).
    """
    p = rig.paper
    d = (0.5 * p.F0 - p.A1 * p.P10 + p.A2 * p.P20) / (p.A1 + p.A2)
    P = np.array([p.P10 + d, p.P20 - d, p.P10 + d, p.P20 - d])
    u0 = np.array([d * p.k_p0 / p.k_qa, d * p.k_p0 / p.k_qb])
    return P, u0


_SCALE = np.array([1e5, 1e5, 1e-3])  # unknowns of the rig equilibrium: P_1, P_2 [Pa], u [V]


def _equilibrium_rig(rig: Rig, pp: Array) -> tuple[Array, Array]:
    """Solve, per cylinder, G_1 = G_2 = 0 and A1 P_1 - A2 P_2 = F0/2 for (P_1, P_2, u)."""
    from scipy.optimize import fsolve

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

        # Start at centre, then just outside the dead band on either side (inside it the
        # command has no effect and the Jacobian is singular).
        edge = rig.valve.dead_band + 0.01
        for u_start in (0.0, -edge, edge):
            z0 = np.array([p.P10, p.P20, u_start]) / _SCALE
            sol, info, ier, msg = fsolve(eqs, z0, full_output=True, xtol=1e-13)
            if ier == 1 and np.max(np.abs(eqs(sol))) <= 1e-9:
                break
        if ier != 1 or np.max(np.abs(eqs(sol))) > 1e-9:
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
