"""The two plants: the paper's model (Eqs. 1-10) and the virtual rig.

State vector (both plants, SI units)::

    X = (x, v, P_a1, P_a2, P_b1, P_b2, s_a, sdot_a, s_b, sdot_b)

x [m] position, v [m/s] velocity, P [Pa] absolute chamber pressures (a force cylinder,
b position cylinder, 1 cap side, 2 rod side), s [V] valve spool positions in command volts
(the paper plant has ideal valves: s follows the command and the spool states are unused).
Besides X a plant carries one discrete mode, ``stuck`` (0 sliding, 1 stuck), for friction.

Mechanics (both plants)::

    V_a1 = V0 - A1 (x - x0)   V_a2 = V0 + A2 (x - x0)
    V_b1 = V0 + A1 (x - x0)   V_b2 = V0 - A2 (x - x0)
    dP_a1/dt = kappa/V_a1 ( P_a1 A1 v + R T G_a1)        Eq. (1)   (G: mass flow into the chamber)
    dP_a2/dt = kappa/V_a2 (-P_a2 A2 v + R T G_a2)        Eq. (2)   (the paper's G_a2 is the outflow)
    dP_b1/dt = kappa/V_b1 (-P_b1 A1 v + R T G_b1)        Eq. (3)
    dP_b2/dt = kappa/V_b2 ( P_b2 A2 v + R T G_b2)        Eq. (4)
    M dv/dt  = F_b - F_a - F_fric,  F_a = A1 P_a1 - A2 P_a2,  F_b = A1 P_b1 - A2 P_b2   Eq. (5)
    F        = F_a + F_b                                                                Eq. (6)

F of Eq. (6) is the sum of both cylinders' net pressure forces. The two cylinders push
against each other through the load cell; with the moving mass and friction negligible
F_a = F_b, so F is twice the compressive force in the coupling. We keep Eq. (6) as the force
output because the paper's model and design use it.

Paper plant: valve flows of Eqs. (7)-(10) in deviation form, e.g.
``G_a1 = k_qa u_a - k_p0 (P_a1 - P10)``, ``G_a2(in) = -(k_qa u_a + k_p0 (P_a2 - P20))``;
friction ``B v + F_c sgn(v)`` (stuck while |F_b - F_a| <= F_c).

Virtual rig: ISO 6358 orifice flow per valve port from supply and to exhaust (choked,
subsonic, and linear for pressure ratios above ``laminar_ratio``), a constant centre leakage
from supply into and from each chamber to exhaust, second-order spool dynamics with a dead
band, Stribeck friction with stiction. Both plants have hard (inelastic) end stops at 0
and L. The paper plant's chamber pressures are unconstrained, as in the paper's equations;
the rig's stay within [P_floor, P_s] by construction of the flows and a final clamp.

Friction without chattering: the stick/slip mode changes only between integration steps
(Karnopp). A sliding step whose velocity reverses ends at v = 0 and sticks if the driving
force is below the breakaway force; a stuck plant holds x and v = 0 and integrates only the
pressures until |F_b - F_a| exceeds the breakaway force.

References
----------
Paper, Eqs. (1)-(10). ISO 6358-1:2013 (sonic conductance C, critical ratio b).
D. Karnopp, "Computer simulation of stick-slip friction in mechanical dynamic systems", 1985.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pneutrack.errors import ParameterError
from pneutrack.params import Rig

__all__ = [
    "PAPER",
    "RIG",
    "PLANTS",
    "NX",
    "Plant",
    "Equilibrium",
    "ValveCalibration",
    "calibrate_valves",
    "make_plant",
    "rhs",
    "plant_step",
    "force",
]

Array = NDArray[np.float64]

PAPER = 0
RIG = 1
PLANTS = {"paper": PAPER, "rig": RIG}
NX = 10

# Indices into the packed parameter vector ``pp`` (compile-time constants for numba).
I_A1, I_A2, I_B, I_FC, I_FS, I_VS, I_M, I_L, I_X0, I_V0 = range(10)
I_KAPPA, I_R, I_T, I_KP0, I_KQA, I_KQB, I_P10, I_P20, I_PS, I_PATM = range(10, 20)
I_BCRIT, I_LAM, I_UMAX, I_DB, I_WN, I_ZETA, I_CA, I_CB, I_CLEAK, I_RHO = range(20, 30)
I_PFLOOR, I_VISCOUS_ONLY = range(30, 32)
# Precomputed reciprocals (divisions dominate the rig's right-hand side).
I_INV_PS, I_INV_PATM, I_INV_1MB, I_LAM_SLOPE, I_INV_M, I_INV_VS, I_INV_SPAN = range(32, 39)
NPP = 39

RHO0 = 1.185  # kg/m^3, ISO 6358 reference density at 293.15 K, 100 kPa
T0_ISO = 293.15  # K


@njit(cache=True, inline="always")
def _phi(pr: float, pp: Array) -> float:  # pragma: no cover - compiled
    """ISO 6358 flow function of the pressure ratio pr = P_down / P_up in [0, 1].

    1 when choked (pr <= b), sqrt(1 - ((pr - b)/(1 - b))^2) when subsonic, and linear in
    (1 - pr) above ``laminar_ratio`` (continuous there, finite slope at pr = 1).
    """
    b = pp[I_BCRIT]
    if pr <= b:
        return 1.0
    if pr < pp[I_LAM]:
        z = (pr - b) * pp[I_INV_1MB]
        return math.sqrt(1.0 - z * z)
    return float((1.0 - pr) * pp[I_LAM_SLOPE])


@njit(cache=True, inline="always")
def _flow(c: float, p_from: float, p_to: float, pp: Array) -> float:  # pragma: no cover
    """Mass flow [kg/s] from p_from to p_to through sonic conductance c (negative if reversed)."""
    if p_from >= p_to:
        return float(c * pp[I_RHO] * p_from * _phi(p_to / p_from, pp))
    return float(-c * pp[I_RHO] * p_to * _phi(p_from / p_to, pp))


@njit(cache=True, inline="always")
def _opening(s: float, pp: Array) -> float:  # pragma: no cover - compiled
    """Signed main-orifice opening in [-1, 1] for spool position s [V] (dead band removed)."""
    db = pp[I_DB]
    a = abs(s)
    if a <= db:
        return 0.0
    o = (a - db) * pp[I_INV_SPAN]
    if o > 1.0:
        o = 1.0
    return float(o if s > 0 else -o)


@njit(cache=True)
def _chamber_flows_rig(
    s: float, c_max: float, p1: float, p2: float, pp: Array
) -> tuple[float, float]:  # pragma: no cover
    """Net mass flows into the cap (1) and rod (2) chambers of one cylinder [kg/s]."""
    o = _opening(s, pp)
    cl = pp[I_CLEAK]
    sup1 = cl + (c_max * o if o > 0 else 0.0)
    exh1 = cl + (-c_max * o if o < 0 else 0.0)
    sup2 = cl + (-c_max * o if o < 0 else 0.0)
    exh2 = cl + (c_max * o if o > 0 else 0.0)
    ps = pp[I_PS]
    pa = pp[I_PATM]
    g1 = _flow(sup1, ps, p1, pp) - _flow(exh1, p1, pa, pp)
    g2 = _flow(sup2, ps, p2, pp) - _flow(exh2, p2, pa, pp)
    return g1, g2


@njit(cache=True, inline="always")
def force(X: Array, pp: Array) -> float:  # pragma: no cover - compiled
    """Output force F of Eq. (6) [N]."""
    return float(pp[I_A1] * (X[2] + X[4]) - pp[I_A2] * (X[3] + X[5]))


@njit(cache=True, inline="always")
def _drive(X: Array, pp: Array) -> float:  # pragma: no cover - compiled
    """Net pressure force on the moving mass, F_b - F_a [N] (Eq. 5 without friction)."""
    return float(pp[I_A1] * (X[4] - X[2]) - pp[I_A2] * (X[5] - X[3]))


@njit(cache=True, inline="always")
def _breakaway(kind: int, pp: Array) -> float:  # pragma: no cover - compiled
    if pp[I_VISCOUS_ONLY] != 0.0:
        return 0.0
    return float(pp[I_FS] if kind == RIG else pp[I_FC])


@njit(cache=True, inline="always")
def rhs(kind: int, pp: Array, X: Array, u: Array, mode: int, dX: Array) -> None:  # pragma: no cover
    """Time derivative of X for valve commands u (2,) [V], in place into dX.

    ``mode``: 0 sliding with friction sign sgn(v) (or sgn of the drive when v = 0),
    1 stuck (x and v frozen), 2 sliding with friction sign fixed by the caller through
    the sign of ``dX[0]`` on entry (+1 or -1).
    """
    sign_in = dX[0]
    A1 = pp[I_A1]
    A2 = pp[I_A2]
    x = X[0]
    v = X[1]
    dx = x - pp[I_X0]
    V0 = pp[I_V0]
    va1 = V0 - A1 * dx
    va2 = V0 + A2 * dx
    vb1 = V0 + A1 * dx
    vb2 = V0 - A2 * dx
    if mode == 1:
        v = 0.0
    umax = pp[I_UMAX]
    ua = min(max(u[0], -umax), umax)
    ub = min(max(u[1], -umax), umax)
    # Mass flows into each chamber (a1, a2, b1, b2), kept in dX[2:6] until used below.
    if kind == PAPER:
        kp0 = pp[I_KP0]
        dX[2] = pp[I_KQA] * ua - kp0 * (X[2] - pp[I_P10])
        dX[3] = -(pp[I_KQA] * ua + kp0 * (X[3] - pp[I_P20]))
        dX[4] = pp[I_KQB] * ub - kp0 * (X[4] - pp[I_P10])
        dX[5] = -(pp[I_KQB] * ub + kp0 * (X[5] - pp[I_P20]))
        dX[6] = 0.0
        dX[7] = 0.0
        dX[8] = 0.0
        dX[9] = 0.0
    else:
        cl = pp[I_CLEAK]
        ps = pp[I_PS]
        pa = pp[I_PATM]
        for j in range(4):
            cyl = j // 2
            o = _opening(X[6 + 2 * cyl], pp)
            if j % 2 == 1:
                o = -o  # the rod port opens to supply when the cap port opens to exhaust
            c_max = pp[I_CA + cyl]
            sup = cl + (c_max * o if o > 0.0 else 0.0)
            exh = cl + (-c_max * o if o < 0.0 else 0.0)
            p = X[2 + j]
            dX[2 + j] = _flow(sup, ps, p, pp) - _flow(exh, p, pa, pp)
        wn = pp[I_WN]
        z = pp[I_ZETA]
        dX[6] = X[7]
        dX[7] = wn * wn * (ua - X[6]) - 2.0 * z * wn * X[7]
        dX[8] = X[9]
        dX[9] = wn * wn * (ub - X[8]) - 2.0 * z * wn * X[9]
    ga1 = dX[2]
    ga2 = dX[3]
    gb1 = dX[4]
    gb2 = dX[5]
    k = pp[I_KAPPA]
    rt = pp[I_R] * pp[I_T]
    dX[2] = k / va1 * (X[2] * A1 * v + rt * ga1)
    dX[3] = k / va2 * (-X[3] * A2 * v + rt * ga2)
    dX[4] = k / vb1 * (-X[4] * A1 * v + rt * gb1)
    dX[5] = k / vb2 * (X[5] * A2 * v + rt * gb2)
    if mode == 1:
        dX[0] = 0.0
        dX[1] = 0.0
        return
    fd = _drive(X, pp)
    if mode == 2:
        sg = sign_in
    elif v > 0.0:
        sg = 1.0
    elif v < 0.0:
        sg = -1.0
    else:
        sg = 0.0
    if pp[I_VISCOUS_ONLY] != 0.0:
        coul = 0.0
    elif kind == RIG:
        r2 = (v * pp[I_INV_VS]) ** 2
        # exp underflows (and takes libm's slow path) long before r2 = 700: cut at 40.
        coul = pp[I_FC] + ((pp[I_FS] - pp[I_FC]) * math.exp(-r2) if r2 < 40.0 else 0.0)
    else:
        coul = pp[I_FC]
    dX[0] = v
    dX[1] = (fd - pp[I_B] * v - coul * sg) * pp[I_INV_M]


@njit(cache=True)
def _rk4(
    kind: int, pp: Array, X: Array, u: Array, h: float, inner: int, sg: float, work: Array
) -> None:  # pragma: no cover - compiled
    """One classical RK4 step in place, friction mode ``inner`` and sign ``sg`` held.

    The four stages share one (inlined) call site of :func:`rhs`.
    """
    n = X.shape[0]
    xt = work[4]
    acc = work[0]
    k = work[1]
    for i in range(n):
        xt[i] = X[i]
        acc[i] = 0.0
    for stage in range(4):
        k[0] = sg
        rhs(kind, pp, xt, u, inner, k)
        wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
        step = h if stage == 2 else 0.5 * h
        for i in range(n):
            acc[i] += wgt * k[i]
            if stage < 3:
                xt[i] = X[i] + step * k[i]
    for i in range(n):
        X[i] += h / 6.0 * acc[i]
    if inner == 1:
        X[1] = 0.0


@njit(cache=True)
def plant_step(
    kind: int, pp: Array, X: Array, u: Array, h: float, mode: int, work: Array
) -> int:  # pragma: no cover - compiled
    """Advance X by one RK4 step of length h with u held; return the new friction mode.

    A sliding step whose velocity reverses is redone up to the interpolated instant of
    v = 0 (so the stick event is located to O(h^2), not O(h)); the rest of the step
    continues stuck, or sliding the other way if the drive exceeds the breakaway force.
    ``work`` is scratch of shape (6, NX).
    """
    n = X.shape[0]
    fb = _breakaway(kind, pp)
    fd = _drive(X, pp)
    if pp[I_VISCOUS_ONLY] != 0.0:
        mode = 0
    if mode == 1:
        if abs(fd) > fb:
            mode = 0
        else:
            X[1] = 0.0
    if mode == 1:
        save = work[5]
        for i in range(n):
            save[i] = X[i]
        _rk4(kind, pp, X, u, h, 1, 0.0, work)
        fd1 = _drive(X, pp)
        if abs(fd1) > fb:
            # Breakaway within the step: stay stuck up to the interpolated instant at
            # which |F_b - F_a| reaches the breakaway force, then slide.
            target = fb if fd1 > 0.0 else -fb
            theta = (target - fd) / (fd1 - fd) if fd1 != fd else 0.0
            theta = min(max(theta, 0.0), 1.0)
            for i in range(n):
                X[i] = save[i]
            if theta > 0.0:
                _rk4(kind, pp, X, u, theta * h, 1, 0.0, work)
            _rk4(kind, pp, X, u, (1.0 - theta) * h, 2, 1.0 if fd1 > 0.0 else -1.0, work)
            mode = 0
    else:
        v0 = X[1]
        if v0 > 0.0:
            sg = 1.0
        elif v0 < 0.0:
            sg = -1.0
        else:
            sg = 1.0 if fd > 0.0 else -1.0
        save = work[5]
        for i in range(n):
            save[i] = X[i]
        _rk4(kind, pp, X, u, h, 2, sg, work)
        v1 = X[1]
        if v1 * sg <= 0.0 and pp[I_VISCOUS_ONLY] == 0.0:
            theta = 1.0
            if v0 * sg > 0.0:
                theta = v0 / (v0 - v1)
            for i in range(n):
                X[i] = save[i]
            _rk4(kind, pp, X, u, theta * h, 2, sg, work)
            X[1] = 0.0
            fd = _drive(X, pp)
            rest = (1.0 - theta) * h
            if abs(fd) <= fb:
                mode = 1
                if rest > 0.0:
                    _rk4(kind, pp, X, u, rest, 1, 0.0, work)
            else:
                mode = 0
                if rest > 0.0:
                    _rk4(kind, pp, X, u, rest, 2, 1.0 if fd > 0.0 else -1.0, work)
    # Flush decaying velocities to zero before they turn subnormal (subnormal arithmetic
    # is ~100x slower, and a spool at rest decays toward 0 as exp(-zeta wn t)).
    for i in (1, 7, 9):
        if abs(X[i]) < 1e-150:
            X[i] = 0.0
    # Hard, inelastic end stops.
    if X[0] < 0.0:
        X[0] = 0.0
        if X[1] < 0.0:
            X[1] = 0.0
    elif X[0] > pp[I_L]:
        X[0] = pp[I_L]
        if X[1] > 0.0:
            X[1] = 0.0
    if kind == RIG:
        lo = pp[I_PFLOOR]
        hi = pp[I_PS]
        for i in range(2, 6):
            if X[i] < lo:
                X[i] = lo
            elif X[i] > hi:
                X[i] = hi
    return mode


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
        fixed point of :func:`make_plant`).
    """

    C_a: float
    C_b: float
    C_leak: float
    port_gains: dict[str, dict[str, float]]
    k_p: dict[str, float]
    k_q: dict[str, float] = field(default_factory=dict)


def _psi(p_from: float, p_to: float, rig: Rig) -> float:
    """Flow per unit conductance [kg/(s m^3/(s Pa))] (pure-Python twin of ``_flow``)."""
    v = rig.valve
    rho = RHO0 * math.sqrt(T0_ISO / rig.paper.T_atm)
    if p_from < p_to:
        return -_psi(p_to, p_from, rig)
    pr = p_to / p_from
    if pr <= v.b:
        phi = 1.0
    elif pr < v.laminar_ratio:
        phi = math.sqrt(1.0 - ((pr - v.b) / (1.0 - v.b)) ** 2)
    else:
        zl = (v.laminar_ratio - v.b) / (1.0 - v.b)
        phi = math.sqrt(1.0 - zl * zl) * (1.0 - pr) / (1.0 - v.laminar_ratio)
    return rho * p_from * phi


def calibrate_valves(
    rig: Rig, P_cap: float | None = None, P_rod: float | None = None
) -> ValveCalibration:
    """Choose the rig's conductances so its linearization reproduces Table 1.

    The gains are evaluated at chamber pressures ``P_cap`` and ``P_rod`` (default Table 1's
    P10 and P20); :func:`make_plant` iterates with the rig's own equilibrium pressures.

    Notes
    -----
    At centre the flow into a chamber at pressure P changes with the command at one rate
    for u > 0 and another for u < 0: supply->cap and rod->exhaust open for u > 0,
    cap->exhaust and supply->rod for u < 0. Per volt of command,
    ``g_sup(P) = psi(P_s, P) / (u_max - dead_band)`` and ``g_exh(P) = psi(P, P_atm) / (...)``.
    C_a is chosen so that the mean of the four one-sided gains of valve a at (P10, P20)
    equals k_qa (likewise b); a central-difference linearization sees, for each chamber,
    the mean of its two one-sided gains. The centre leakage C_leak makes the mean
    flow-pressure coefficient at P10 and P20 equal k_p0:
    ``k_p(P) = C_leak (-d psi(P_s, P)/dP + d psi(P, P_atm)/dP)``.
    """
    p = rig.paper
    s = rig.supply
    P1 = p.P10 if P_cap is None else P_cap
    P2 = p.P20 if P_rod is None else P_rod
    span = rig.valve.u_max - rig.valve.dead_band
    ps, pa = s.P_s, s.P_atm
    g = {
        "supply->cap": _psi(ps, P1, rig) / span,
        "cap->exhaust": _psi(P1, pa, rig) / span,
        "supply->rod": _psi(ps, P2, rig) / span,
        "rod->exhaust": _psi(P2, pa, rig) / span,
    }
    mean_g = sum(g.values()) / 4.0
    C_a = p.k_qa / mean_g
    C_b = p.k_qb / mean_g

    def kp_unit(P: float) -> float:
        h = 1e-3 * P
        return -(
            (_psi(ps, P + h, rig) - _psi(P + h, pa, rig))
            - (_psi(ps, P - h, rig) - _psi(P - h, pa, rig))
        ) / (2 * h)

    kp_mean = 0.5 * (kp_unit(P1) + kp_unit(P2))
    if not kp_mean > 0:
        raise ParameterError(
            "valve calibration: the centre leakage gives no flow-pressure coefficient"
        )
    C_leak = p.k_p0 / kp_mean
    gains: dict[str, dict[str, float]] = {
        "a": {k: C_a * val for k, val in g.items()},
        "b": {k: C_b * val for k, val in g.items()},
    }
    kp = {"cap": C_leak * kp_unit(P1), "rod": C_leak * kp_unit(P2)}
    return ValveCalibration(C_a=C_a, C_b=C_b, C_leak=C_leak, port_gains=gains, k_p=kp)


def small_signal_gains(pp: Array, P: Array, u0: Array) -> tuple[Array, Array]:
    """Flow gains k_q [(kg/s)/V] and flow-pressure coefficients k_p [(kg/s)/Pa] per chamber.

    Central differences of the rig's port flows at chamber pressures P (4,) and spool
    positions u0 (2,), in the paper's sign convention (Eqs. 7-10: inflow for the cap
    chambers a1, b1, outflow for the rod chambers a2, b2). Order (a1, a2, b1, b2).
    """
    kq = np.zeros(4)
    kp = np.zeros(4)
    for j, c_max in enumerate((pp[I_CA], pp[I_CB])):
        p1, p2, u = P[2 * j], P[2 * j + 1], u0[j]
        hu, hp = 1e-6, 1e-2
        gp = _chamber_flows_rig(u + hu, c_max, p1, p2, pp)
        gm = _chamber_flows_rig(u - hu, c_max, p1, p2, pp)
        kq[2 * j] = (gp[0] - gm[0]) / (2 * hu)
        kq[2 * j + 1] = -(gp[1] - gm[1]) / (2 * hu)
        kp[2 * j] = -(
            _chamber_flows_rig(u, c_max, p1 + hp, p2, pp)[0]
            - _chamber_flows_rig(u, c_max, p1 - hp, p2, pp)[0]
        ) / (2 * hp)
        kp[2 * j + 1] = -(
            _chamber_flows_rig(u, c_max, p1, p2 + hp, pp)[1]
            - _chamber_flows_rig(u, c_max, p1, p2 - hp, pp)[1]
        ) / (2 * hp)
    return kq, kp


def _calibrated_rig(rig: Rig) -> tuple[ValveCalibration, Array, Array, Array]:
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
        cal = replace(cal, C_a=C_a, C_b=C_b, C_leak=C_leak)
        pp = _pack(rig, RIG, cal)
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


@dataclass(frozen=True)
class Equilibrium:
    """A steady state of a plant holding (x0, F0).

    Attributes
    ----------
    X : ndarray (NX,)
        Full state at rest.
    u0 : ndarray (2,)
        Valve commands that hold it [V] (small offsets from centre).
    pressures : dict
        P_a1, P_a2, P_b1, P_b2 [Pa], to compare with Table 1's P10, P20.
    """

    X: Array
    u0: Array
    pressures: dict[str, float]


@dataclass(frozen=True)
class Plant:
    """A plant ready to integrate: kind, packed parameters, calibration and equilibrium.

    Build with :func:`make_plant`. ``pp`` is the packed parameter vector the compiled
    kernels read; ``viscous_only`` variants (friction B v only) serve linearization.
    """

    name: str
    kind: int
    rig: Rig
    pp: Array
    calibration: ValveCalibration | None
    equilibrium: Equilibrium

    def with_viscous_friction_only(self) -> Plant:
        """Copy whose friction is B v only (Coulomb and stiction off), for linearization."""
        pp = self.pp.copy()
        pp[I_VISCOUS_ONLY] = 1.0
        return Plant(self.name, self.kind, self.rig, pp, self.calibration, self.equilibrium)

    def derivative(self, X: Array, u: Array) -> Array:
        """dX/dt at state X (NX,) for command u (2,) [V] (sliding friction mode)."""
        dX = np.zeros(NX)
        rhs(
            self.kind,
            self.pp,
            np.asarray(X, dtype=np.float64),
            np.asarray(u, dtype=np.float64),
            0,
            dX,
        )
        return dX

    def force(self, X: Array) -> float:
        """F of Eq. (6) [N] at state X."""
        return float(force(np.asarray(X, dtype=np.float64), self.pp))


def _pack(rig: Rig, kind: int, cal: ValveCalibration | None) -> Array:
    p, s, v, f = rig.paper, rig.supply, rig.valve, rig.friction
    pp = np.zeros(NPP)
    pp[I_A1], pp[I_A2], pp[I_B], pp[I_FC] = p.A1, p.A2, p.B, p.F_c
    pp[I_FS] = f.F_s if kind == RIG else p.F_c
    pp[I_VS], pp[I_M], pp[I_L], pp[I_X0], pp[I_V0] = f.v_s, p.M, p.L, p.x0, p.V0
    pp[I_KAPPA], pp[I_R], pp[I_T], pp[I_KP0] = p.kappa, p.R, p.T_atm, p.k_p0
    pp[I_KQA], pp[I_KQB], pp[I_P10], pp[I_P20] = p.k_qa, p.k_qb, p.P10, p.P20
    pp[I_PS], pp[I_PATM], pp[I_BCRIT], pp[I_LAM] = s.P_s, s.P_atm, v.b, v.laminar_ratio
    pp[I_UMAX], pp[I_DB] = v.u_max, v.dead_band
    pp[I_WN], pp[I_ZETA] = 2.0 * math.pi * v.bandwidth_hz, v.damping
    if cal is not None:
        pp[I_CA], pp[I_CB], pp[I_CLEAK] = cal.C_a, cal.C_b, cal.C_leak
    pp[I_RHO] = RHO0 * math.sqrt(T0_ISO / p.T_atm)
    pp[I_PFLOOR] = 0.05 * s.P_atm
    pp[I_INV_PS], pp[I_INV_PATM] = 1.0 / s.P_s, 1.0 / s.P_atm
    pp[I_INV_1MB] = 1.0 / (1.0 - v.b)
    zl = (v.laminar_ratio - v.b) / (1.0 - v.b)
    pp[I_LAM_SLOPE] = math.sqrt(1.0 - zl * zl) / (1.0 - v.laminar_ratio)
    pp[I_INV_M], pp[I_INV_VS] = 1.0 / p.M, 1.0 / f.v_s
    pp[I_INV_SPAN] = 1.0 / (v.u_max - v.dead_band)
    return pp


def _equilibrium_paper(rig: Rig) -> tuple[Array, Array]:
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
            g1, g2 = _chamber_flows_rig(u, c_max, p1, p2, pp)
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


def make_plant(rig: Rig, name: str = "rig") -> Plant:
    """Build the ``'paper'`` or ``'rig'`` plant of ``rig`` at its equilibrium.

    Raises
    ------
    ParameterError
        Unknown plant name, or no equilibrium holds (x0, F0).
    """
    if name not in PLANTS:
        raise ParameterError(f"unknown plant {name!r}: allowed {', '.join(PLANTS)}")
    kind = PLANTS[name]
    cal: ValveCalibration | None = None
    if kind == PAPER:
        pp = _pack(rig, kind, cal)
        P, u0 = _equilibrium_paper(rig)
    else:
        cal, pp, P, u0 = _calibrated_rig(rig)
    X = np.zeros(NX)
    X[0] = rig.paper.x0
    X[2:6] = P
    X[6], X[8] = u0
    pressures = dict(zip(("P_a1", "P_a2", "P_b1", "P_b2"), (float(q) for q in P), strict=True))
    return Plant(name, kind, rig, pp, cal, Equilibrium(X, u0, pressures))
