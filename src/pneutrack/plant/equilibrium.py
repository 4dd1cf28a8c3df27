"""Equilibria of both plants holding (x0, F0): the paper's in closed form, the rig's by Newton.

At rest (v = 0) Eqs. (1)-(4) require every mass flow to vanish, and Eq. (5) without
friction F_b = F_a; with Eq. (6) F = F_a + F_b = F0, so each cylinder carries F0 / 2::

    G_1(P_1, u) = 0,   G_2(P_2, u) = 0,   A1 P_1 - A2 P_2 = F0 / 2      per cylinder

The paper plant's flows, Eqs. (7)-(10), are linear and give :func:`equilibrium_paper` in
closed form. The rig's orifice flows (:func:`pneutrack.plant.valves.chamber_flows_rig`)
are solved per cylinder by a damped Newton method (:func:`equilibrium_rig`), in Python
around the compiled flow law.

References
----------
Paper, Eqs. (1)-(10).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from pneutrack.params import RigParams
from pneutrack.plant.packed import (
    I_A1,
    I_A2,
    I_CA,
    I_DB,
    I_INV_SPAN,
    I_KP0,
    I_P10,
    I_P20,
    I_UMAX,
)
from pneutrack.plant.valves import chamber_flows_rig

__all__ = ["equilibrium_paper", "equilibrium_rig", "EQ_OK", "EQ_NONE", "EQ_BEYOND_UMAX"]

Array = NDArray[np.float64]

# Status of :func:`equilibrium_rig`.
EQ_OK, EQ_NONE, EQ_BEYOND_UMAX = 0, 1, 2

P_SCALE = 1e5  # Pa: the unknowns are solved as z = (P_1 / P_SCALE, P_2 / P_SCALE, u / U_SCALE)
U_SCALE = 1e-3  # V
TOL = 1e-9  # an equilibrium is accepted when every scaled residual is within TOL
_TOL_STOP = 1e-14  # Newton stops earlier only if the step stalls at round-off
_MAX_ITER = 50
_MAX_HALVINGS = 40


def equilibrium_paper(rig: RigParams) -> tuple[Array, Array]:
    """Closed-form equilibrium of the paper plant (Eqs. 5-10 at rest).

    Returns
    -------
    P : ndarray (4,)
        P_a1, P_a2, P_b1, P_b2 [Pa].
    u0 : ndarray (2,)
        Holding commands u_a, u_b [V].

    Notes
    -----
    With u_a held, G_a1 = G_a2 = 0 gives P_a1 = P10 + d, P_a2 = P20 - d, d = k_qa u_a / k_p0;
    A1 P_a1 - A2 P_a2 = F0/2 then gives d = (F0/2 - A1 P10 + A2 P20) / (A1 + A2). Likewise b.
    """
    p = rig.paper
    d = (0.5 * p.F0 - p.A1 * p.P10 + p.A2 * p.P20) / (p.A1 + p.A2)
    P = np.array([p.P10 + d, p.P20 - d, p.P10 + d, p.P20 - d])
    u0 = np.array([d * p.k_p0 / p.k_qa, d * p.k_p0 / p.k_qb])
    return P, u0


def residual(pp: Array, c_max: float, F0: float, z: Array, r: Array) -> float:
    """Scaled equilibrium equations of one rig cylinder at z, into r (3,); returns max |r|.

    ``r = (G_1 / (k_p0 1e5 Pa), G_2 / (k_p0 1e5 Pa), (A1 P_1 - A2 P_2 - F0/2) / 100 N)``:
    a residual of 1e-9 is a flow imbalance of k_p0 times 1e-4 Pa and a force of 1e-7 N.
    Infinite if a residual is not finite.
    """
    p1 = z[0] * P_SCALE
    p2 = z[1] * P_SCALE
    u = z[2] * U_SCALE
    g1, g2 = chamber_flows_rig(u, c_max, p1, p2, pp)
    r[0] = g1 / (pp[I_KP0] * 1e5)
    r[1] = g2 / (pp[I_KP0] * 1e5)
    r[2] = (pp[I_A1] * p1 - pp[I_A2] * p2 - 0.5 * F0) / 100.0
    worst = 0.0
    for i in range(3):
        if not math.isfinite(r[i]):
            return math.inf
        worst = max(worst, abs(r[i]))
    return worst


def _solve3(J: Array, b: Array, x: Array) -> bool:
    """Solve J x = b (3x3) by Gaussian elimination with partial pivoting (J, b overwritten).

    False if J is singular (a zero pivot: inside the dead band the command column is zero)
    or the solution is not finite.
    """
    for c in range(3):
        piv = c
        for i in range(c + 1, 3):
            if abs(J[i, c]) > abs(J[piv, c]):
                piv = i
        if J[piv, c] == 0.0 or not math.isfinite(J[piv, c]):
            return False
        if piv != c:
            for k in range(3):
                J[c, k], J[piv, k] = J[piv, k], J[c, k]
            b[c], b[piv] = b[piv], b[c]
        for i in range(c + 1, 3):
            f = J[i, c] / J[c, c]
            for k in range(c, 3):
                J[i, k] -= f * J[c, k]
            b[i] -= f * b[c]
    for c in range(2, -1, -1):
        s = b[c]
        for k in range(c + 1, 3):
            s -= J[c, k] * x[k]
        x[c] = s / J[c, c]
        if not math.isfinite(x[c]):
            return False
    return True


def newton(pp: Array, c_max: float, F0: float, u_start: float, z: Array) -> float:
    """Damped Newton on one cylinder's equilibrium from (P10, P20, u_start); z (3,) out.

    Jacobian by central differences of :func:`residual`; each step is halved until the sum
    of squared residuals decreases. The command is kept where it acts on the flows, on the
    side of ``u_start``: d <= u <= d + 1 / INV_SPAN (= u_max) for u_start > 0, the mirror
    for u_start < 0, |u| <= u_max from centre (d the dead band; inside it, or beyond
    saturation, the Jacobian is singular). Stops at max |r| <= 1e-14, when no step
    decreases the residual, when the step is below round-off, or after 50 iterations.

    Returns
    -------
    float
        max |r| at the returned z (scaled residuals, see :func:`residual`).
    """
    r = np.empty(3)
    rt = np.empty(3)
    rm = np.empty(3)
    zt = np.empty(3)
    dz = np.empty(3)
    J = np.empty((3, 3))
    u_sat = pp[I_DB] + 1.0 / pp[I_INV_SPAN]
    if u_start > 0.0:
        lo, hi = pp[I_DB] / U_SCALE, u_sat / U_SCALE
    elif u_start < 0.0:
        lo, hi = -u_sat / U_SCALE, -pp[I_DB] / U_SCALE
    else:
        lo, hi = -u_sat / U_SCALE, u_sat / U_SCALE
    z[0] = pp[I_P10] / P_SCALE
    z[1] = pp[I_P20] / P_SCALE
    z[2] = u_start / U_SCALE
    norm = residual(pp, c_max, F0, z, r)
    for _ in range(_MAX_ITER):
        if norm <= _TOL_STOP:
            break
        for j in range(3):
            h = 1e-7 * max(1.0, abs(z[j]))
            for i in range(3):
                zt[i] = z[i]
            zt[j] = z[j] + h
            residual(pp, c_max, F0, zt, rt)
            zt[j] = z[j] - h
            residual(pp, c_max, F0, zt, rm)
            for i in range(3):
                J[i, j] = (rt[i] - rm[i]) / (2.0 * h)
        for i in range(3):
            rm[i] = -r[i]
        if not _solve3(J, rm, dz):
            break
        ss = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        lam = 1.0
        accepted = False
        nt = norm
        for _ in range(_MAX_HALVINGS):
            for i in range(3):
                zt[i] = z[i] + lam * dz[i]
            zt[2] = min(max(zt[2], lo), hi)
            nt = residual(pp, c_max, F0, zt, rt)
            if nt < math.inf and rt[0] * rt[0] + rt[1] * rt[1] + rt[2] * rt[2] < ss:
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            break
        moved = False
        for i in range(3):
            if abs(zt[i] - z[i]) > 1e-15 * max(1.0, abs(z[i])):
                moved = True
            z[i] = zt[i]
            r[i] = rt[i]
        norm = nt
        if not moved:
            break
    return norm


def equilibrium_rig(pp: Array, F0: float, P: Array, u0: Array, info: Array) -> int:
    """Solve, per rig cylinder, G_1 = G_2 = 0 and A1 P_1 - A2 P_2 = F0/2 for (P_1, P_2, u).

    Parameters
    ----------
    pp : ndarray (NPP,)
        Packed parameters with the valve conductances set.
    F0 : float
        Force at the operating point [N].
    P : ndarray (4,)
        Out: P_a1, P_a2, P_b1, P_b2 [Pa].
    u0 : ndarray (2,)
        Out: holding commands u_a, u_b [V].
    info : ndarray (2,)
        Out, if not ``EQ_OK``: the failing cylinder (0 a, 1 b) and the smallest max |r|
        reached (``EQ_NONE``) or the command found (``EQ_BEYOND_UMAX``).

    Returns
    -------
    int
        ``EQ_OK``, ``EQ_NONE`` (no start point reached max |r| <= 1e-9) or
        ``EQ_BEYOND_UMAX`` (|u| >= u_max).

    Notes
    -----
    Newton (:func:`newton`) starts at (P10, P20) and the valve centre, then just outside
    the dead band on either side, u = -(d + 0.01) V and +(d + 0.01) V (inside the band the
    command has no effect and the Jacobian is singular), and keeps u on the side it
    started; the first start that converges gives the equilibrium. These are the start
    points and the acceptance test (max |r| <= 1e-9) of the former fsolve solver
    (:mod:`pneutrack.plant.reference`).
    """
    z = np.empty(3)
    edge = pp[I_DB] + 0.01
    for j in range(2):
        c_max = pp[I_CA + j]
        best = math.inf
        for k in range(3):
            u_start = 0.0 if k == 0 else (-edge if k == 1 else edge)
            norm = newton(pp, c_max, F0, u_start, z)
            best = min(best, norm)
            if norm <= TOL:
                break
        if not best <= TOL:
            info[0] = j
            info[1] = best
            return EQ_NONE
        P[2 * j] = z[0] * P_SCALE
        P[2 * j + 1] = z[1] * P_SCALE
        u0[j] = z[2] * U_SCALE
        if abs(u0[j]) >= pp[I_UMAX]:
            info[0] = j
            info[1] = u0[j]
            return EQ_BEYOND_UMAX
    return EQ_OK
