"""The valves of both plants: the paper's linearized flows and the rig's ISO 6358 orifices.

Paper plant, Eqs. (7)-(10): ideal valves whose mass flows are linear in the command and the
chamber pressure (:func:`valve_flows_paper`).

Virtual rig: a 5/3 proportional valve per cylinder whose spool follows the command through
second-order dynamics (:func:`spool_acceleration`) and opens its main orifices beyond a
dead band (:func:`opening`, :func:`port_opening`). Each chamber port is an ISO 6358 orifice
to supply or to exhaust (:func:`flow`: choked, subsonic, and linear for pressure ratios
above ``laminar_ratio``), plus a constant centre leakage to both (:func:`port_inflow`,
:func:`chamber_flows_rig`). Its conductances are chosen by
:mod:`pneutrack.plant.calibration` so that its linearization reproduces Table 1.

All functions are compiled (numba) and callable from Python too; the calibration uses these
same functions, so each flow law has one home.

References
----------
Paper, Eqs. (7)-(10). ISO 6358-1:2013, pneumatic fluid power, flow-rate characteristics.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pneutrack import iso6358
from pneutrack.plant.packed import (
    I_BCRIT,
    I_CLEAK,
    I_DB,
    I_INV_1MB,
    I_INV_SPAN,
    I_KP0,
    I_KP_U,
    I_KQA,
    I_KQB,
    I_LAM,
    I_LAM_SLOPE,
    I_P10,
    I_P20,
    I_PATM,
    I_PS,
    I_RHO,
    I_WN,
    I_ZETA,
)

__all__ = [
    "phi",
    "flow",
    "opening",
    "port_inflow",
    "port_opening",
    "chamber_flows_rig",
    "valve_flows_paper",
    "spool_acceleration",
]

Array = NDArray[np.float64]


_phi_core = njit(cache=True, inline="always")(iso6358.phi_core)


@njit(cache=True, inline="always")
def phi(pr: float, pp: Array) -> float:  # pragma: no cover - compiled
    """ISO 6358 flow function of the pressure ratio ``pr`` = P_down / P_up in [0, 1].

    :func:`pneutrack.iso6358.phi_core` (its one home), compiled, with its constants read
    from the packed parameters.
    """
    return float(_phi_core(pr, pp[I_BCRIT], pp[I_INV_1MB], pp[I_LAM], pp[I_LAM_SLOPE]))


@njit(cache=True, inline="always")
def flow(c: float, p_from: float, p_to: float, pp: Array) -> float:  # pragma: no cover
    """Mass flow [kg/s] through sonic conductance ``c`` [m^3/(s Pa)], ISO 6358.

    Notes
    -----
    ``G = c rho0 P_up phi(P_down / P_up)``, rho0 = 1.185 sqrt(293.15 / T) kg/m^3, positive
    from ``p_from`` to ``p_to`` and negative if the pressures say the flow is reversed.
    """
    if p_from >= p_to:
        return float(c * pp[I_RHO] * p_from * phi(p_to / p_from, pp))
    return float(-c * pp[I_RHO] * p_to * phi(p_from / p_to, pp))


@njit(cache=True, inline="always")
def opening(s: float, pp: Array) -> float:  # pragma: no cover - compiled
    """Signed main-orifice opening in [-1, 1] of a spool at ``s`` [V].

    ``o = sgn(s) min(1, max(0, |s| - d) / (u_max - d))``, d the dead band.
    """
    db = pp[I_DB]
    a = abs(s)
    if a <= db:
        return 0.0
    o = (a - db) * pp[I_INV_SPAN]
    if o > 1.0:
        o = 1.0
    return float(o if s > 0 else -o)


@njit(cache=True, inline="always")
def port_inflow(o: float, c_max: float, p: float, pp: Array) -> float:  # pragma: no cover
    """Net mass flow [kg/s] into a rig chamber at pressure ``p`` through its valve port.

    Parameters
    ----------
    o : float
        Port opening in [-1, 1]: > 0 open to supply, < 0 open to exhaust.
    c_max : float
        Main-orifice conductance at full opening [m^3/(s Pa)].
    p : float
        Chamber pressure [Pa].
    pp : ndarray (NPP,)
        Packed parameters.

    Notes
    -----
    Besides the main orifice, the port leaks to supply and to exhaust through C_l::

        G = G(C_sup, P_s, P) - G(C_exh, P, P_atm)          (G of :func:`flow`)
        C_sup = C_l + c_max max(o, 0),   C_exh = C_l + c_max max(-o, 0)
    """
    cl = pp[I_CLEAK]
    sup = cl + (c_max * o if o > 0.0 else 0.0)
    exh = cl + (-c_max * o if o < 0.0 else 0.0)
    return float(flow(sup, pp[I_PS], p, pp) - flow(exh, p, pp[I_PATM], pp))


@njit(cache=True, inline="always")
def port_opening(s: float, rod: int, pp: Array) -> float:  # pragma: no cover - compiled
    """Opening in [-1, 1] of a chamber's port (> 0 to supply) for spool position s [V].

    A 5/3 valve at opening o (:func:`opening`) opens the cap port (``rod`` = 0) to
    supply and the rod port (``rod`` = 1) to exhaust for o > 0, the reverse for o < 0:
    the cap port's opening is o, the rod port's -o.
    """
    o = opening(s, pp)
    return -o if rod else o


@njit(cache=True)
def chamber_flows_rig(
    s: float, c_max: float, p1: float, p2: float, pp: Array
) -> tuple[float, float]:  # pragma: no cover
    """Net mass flows [kg/s] into the cap (1) and rod (2) chambers of one rig cylinder.

    Parameters
    ----------
    s : float
        Spool position [V].
    c_max : float
        Main-orifice conductance at full opening [m^3/(s Pa)].
    p1, p2 : float
        Cap and rod chamber pressures [Pa].
    pp : ndarray (NPP,)
        Packed parameters.

    Notes
    -----
    ``G_1 = port_inflow(port_opening(s, cap), P_1)``, ``G_2`` likewise for the rod port:
    for o > 0 supply -> cap and rod -> exhaust, for o < 0 cap -> exhaust and supply -> rod.
    These are the rig's counterparts of the paper's linearized Eqs. (7)-(10). (The
    right-hand side evaluates the same two functions per chamber.)
    """
    g1 = port_inflow(port_opening(s, 0, pp), c_max, p1, pp)
    g2 = port_inflow(port_opening(s, 1, pp), c_max, p2, pp)
    return g1, g2


@njit(cache=True, inline="always")
def valve_flows_paper(
    pp: Array, X: Array, ua: float, ub: float
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Mass flows [kg/s] into chambers a1, a2, b1, b2 of the paper plant, Eqs. (7)-(10).

    Notes
    -----
    The paper's linearized valve flows, with pressures as deviations from P10, P20::

        G_a1 =  k_qa u_a - k_p0 (P_a1 - P10)       Eq. (7)
        G_a2 = -k_qa u_a - k_p0 (P_a2 - P20)       Eq. (8), the paper's G_a2 is the outflow
        G_b1 =  k_qb u_b - k_p0 (P_b1 - P10)       Eq. (9)
        G_b2 = -k_qb u_b - k_p0 (P_b2 - P20)       Eq. (10), likewise

    Here every G is the inflow, so Eqs. (2) and (4) read ``+ R T G``. With
    ``pp[I_KP_U]`` set (the identification's model only) k_p0 becomes
    ``k_p0 (1 + pp[I_KP_U] |u|)`` per valve: an orifice's pressure sensitivity grows with
    its opening.
    """
    kp0 = pp[I_KP0]
    kpa = kp0
    kpb = kp0
    if pp[I_KP_U] != 0.0:  # the identification's leakage growing with the opening
        kpa = kp0 * (1.0 + pp[I_KP_U] * abs(ua))
        kpb = kp0 * (1.0 + pp[I_KP_U] * abs(ub))
    ga1 = pp[I_KQA] * ua - kpa * (X[2] - pp[I_P10])  # Eq. (7)
    ga2 = -(pp[I_KQA] * ua + kpa * (X[3] - pp[I_P20]))  # Eq. (8)
    gb1 = pp[I_KQB] * ub - kpb * (X[4] - pp[I_P10])  # Eq. (9)
    gb2 = -(pp[I_KQB] * ub + kpb * (X[5] - pp[I_P20]))  # Eq. (10)
    return ga1, ga2, gb1, gb2


@njit(cache=True, inline="always")
def spool_acceleration(pp: Array, s: float, sdot: float, u: float) -> float:  # pragma: no cover
    """Second-order spool: ``s'' = wn^2 (u - s) - 2 zeta wn s'`` [V/s^2]."""
    wn = pp[I_WN]
    return float(wn * wn * (u - s) - 2.0 * pp[I_ZETA] * wn * sdot)
