"""Compiled right-hand side and integrator of both plants: Eqs. (1)-(6), friction, RK4.

State vector (both plants, SI units)::

    X = (x, v, P_a1, P_a2, P_b1, P_b2, s_a, sdot_a, s_b, sdot_b)

x [m] position, v [m/s] velocity, P [Pa] absolute chamber pressures (a force cylinder,
b position cylinder, 1 cap side, 2 rod side), s [V] valve spool positions in command volts
(the paper plant has ideal valves: s follows the command and the spool states are unused).
Besides X a plant carries one discrete mode (0 sliding, 1 stuck) for friction.

Friction: ``B v + F_c sgn(v)`` (paper, Eq. 5; stuck while |F_b - F_a| <= F_c), Stribeck
with stiction (rig). Friction without chattering: the stick/slip mode changes only between
integration steps (Karnopp). A sliding step whose velocity reverses ends at v = 0 and
sticks if the driving force is below the breakaway force; a stuck plant holds x and v = 0
and integrates only the pressures until |F_b - F_a| exceeds the breakaway force.

The force the load cell reads is Eq. (6) or the force in the rod coupling
(:func:`load_cell_force`, ``[sensors] load_cell``).

Both plants have hard (inelastic) end stops at 0 and L. Neither plant bounds its chamber
pressures: the valves and the piston alone set them, so a chamber that the piston
compresses may rise above the supply pressure (the rig's orifices then flow back to the
supply) and the gas in a closed chamber is conserved. The exact solution keeps every
pressure positive (at P = 0 the compression term vanishes and no flow leaves the
chamber); a pressure <= 0 or a NaN means the integration diverged, and the sampled loop
reports it (:func:`pneutrack.sampled.advance`).

References
----------
Paper, Eqs. (1)-(6). D. Karnopp, "Computer simulation of stick-slip friction in mechanical
dynamic systems", J. Dyn. Sys., Meas., Control 107 (1985).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pneutrack.plant.packed import (
    I_A1,
    I_A2,
    I_B,
    I_CA,
    I_COUPLING_FA,
    I_FC,
    I_FS,
    I_INV_M,
    I_INV_VS,
    I_KAPPA,
    I_L,
    I_LOAD_CELL,
    I_R,
    I_STRIBECK,
    I_T,
    I_UMAX,
    I_V0,
    I_VISCOUS_ONLY,
    I_X0,
    PAPER,
    RIG,
)
from pneutrack.plant.valves import port_inflow, port_opening, spool_acceleration, valve_flows_paper

__all__ = ["force", "friction_force", "load_cell_force", "state_derivative", "rhs", "plant_step"]

Array = NDArray[np.float64]


@njit(cache=True, inline="always")
def force(X: Array, pp: Array) -> float:  # pragma: no cover - compiled
    """Output force of Eq. (6) [N]: ``F = A1 P_a1 - A2 P_a2 + A1 P_b1 - A2 P_b2``.

    F = F_a + F_b is the sum of both cylinders' net pressure forces. The two cylinders push
    against each other through the load cell in the coupling of their rods: at rest
    without friction F_a = F_b, and F is twice the compressive force in the coupling; with
    two identical halves (equal masses, equal friction) it is twice that force in every
    state. :func:`load_cell_force` is what the rig's load cell reads.
    """
    return float(pp[I_A1] * (X[2] + X[4]) - pp[I_A2] * (X[3] + X[5]))


@njit(cache=True, inline="always")
def _drive(X: Array, pp: Array) -> float:  # pragma: no cover - compiled
    """Net pressure force on the moving mass [N], Eq. (5) without friction::

    F_b - F_a = A1 P_b1 - A2 P_b2 - A1 P_a1 + A2 P_a2
    """
    return float(pp[I_A1] * (X[4] - X[2]) - pp[I_A2] * (X[5] - X[3]))


@njit(cache=True, inline="always")
def _coulomb(kind: int, pp: Array, v: float) -> float:  # pragma: no cover - compiled
    """Magnitude of the velocity-independent part of the friction [N] at velocity ``v``.

    ``F_c`` (paper plant, Eq. 5); ``F_c + (F_s - F_c) exp(-(v / v_s)^2)`` (rig, Stribeck,
    and the paper plant with ``pp[I_STRIBECK]`` set: the identification's model);
    0 for the viscous-only variants used by linearization.
    """
    if pp[I_VISCOUS_ONLY] != 0.0:
        return 0.0
    if kind == RIG or pp[I_STRIBECK] != 0.0:
        r2 = (v * pp[I_INV_VS]) ** 2
        # exp underflows (and takes libm's slow path) long before r2 = 700: cut at 40.
        return float(pp[I_FC] + ((pp[I_FS] - pp[I_FC]) * math.exp(-r2) if r2 < 40.0 else 0.0))
    return float(pp[I_FC])


@njit(cache=True, inline="always")
def _breakaway(kind: int, pp: Array) -> float:  # pragma: no cover - compiled
    """Force [N] that |F_b - F_a| must exceed to unstick: F_s (rig), F_c (paper), 0 (viscous)."""
    if pp[I_VISCOUS_ONLY] != 0.0:
        return 0.0
    return float(pp[I_FS] if (kind == RIG or pp[I_STRIBECK] != 0.0) else pp[I_FC])


@njit(cache=True, inline="always")
def friction_force(kind: int, pp: Array, X: Array) -> float:  # pragma: no cover - compiled
    """Friction f [N] of Eq. (5) on the moving mass at state X: M dv/dt = (F_b - F_a) - f.

    Sliding (v != 0): ``f = B v + F_coul(v) sgn(v)`` (:func:`_coulomb`). At rest the friction
    holds the drive D = F_b - F_a up to the breakaway force: f = D while |D| <= breakaway
    (the stuck plant of :func:`plant_step`), else ``F_coul(0) sgn(D)``, the friction the
    next step slides against.
    """
    v = X[1]
    if v > 0.0:
        return float(pp[I_B] * v + _coulomb(kind, pp, v))
    if v < 0.0:
        return float(pp[I_B] * v - _coulomb(kind, pp, v))
    d = _drive(X, pp)
    if abs(d) <= _breakaway(kind, pp):
        return d
    return float(_coulomb(kind, pp, 0.0) if d > 0.0 else -_coulomb(kind, pp, 0.0))


@njit(cache=True, inline="always")
def load_cell_force(kind: int, pp: Array, X: Array) -> float:  # pragma: no cover - compiled
    """What the load cell reads at state X [N], on the scale of Eq. (6); ``[sensors] load_cell``.

    ``'eq6'``: F of Eq. (6), :func:`force`. ``'coupling'``: twice the compressive force C in
    the coupling of the two rods, where the load cell sits (paper, Fig. 1)::

        2 C = F + (2 phi_a - 1) f          phi_a = [sensors] coupling_friction_a

    Notes
    -----
    Cylinder a's pressure force F_a = A1 P_a1 - A2 P_a2 pushes its rod towards -x, cylinder
    b's F_b = A1 P_b1 - A2 P_b2 towards +x, both into the coupling. The moving parts on
    either side of it (piston and rod of a, of b) have masses m_a, m_b and frictions f_a,
    f_b; their free bodies read ``m_a dv/dt = C - F_a - f_a`` and
    ``m_b dv/dt = F_b - C - f_b`` (they add up to Eq. 5), so
    ``2 C = F + (m_a - m_b) dv/dt + (f_a - f_b)``. The cylinders are of one type (paper,
    Sec. 2): m_a = m_b = M/2, so the inertia drops out; the friction f
    (:func:`friction_force`, also while stuck, where it balances the drive) splits as
    f_a = phi_a f, f_b = (1 - phi_a) f, and the same split is assumed for an end-stop
    reaction. 2 C equals F at any friction-free rest, the scale the controller is designed
    on (the physical rod force is half the reading); with phi_a = 1/2 it equals F in every
    state, so friction reaches the reading only through unequal seals.
    """
    F = force(X, pp)
    if pp[I_LOAD_CELL] == 0.0:
        return F
    return float(F + (2.0 * pp[I_COUPLING_FA] - 1.0) * friction_force(kind, pp, X))


@njit(cache=True, inline="always")
def state_derivative(
    kind: int, pp: Array, X: Array, u: Array, stuck: bool, sign: float, dX: Array
) -> None:  # pragma: no cover - compiled
    """Time derivative of the state, Eqs. (1)-(6), in place.

    Parameters
    ----------
    kind : int
        ``PAPER`` (valve flows of Eqs. 7-10, ideal valves) or ``RIG`` (ISO 6358 valves with
        spool dynamics, Stribeck friction).
    pp : ndarray (NPP,)
        Packed parameters.
    X : ndarray (NX,)
        State.
    u : ndarray (2,)
        Valve commands (u_a, u_b) [V], clipped to +-u_max.
    stuck : bool
        Friction holds the pistons: x and v are frozen (dx/dt = dv/dt = 0, and v = 0 in
        Eqs. 1-4); only the pressures (and spools) evolve.
    sign : float
        Direction ``s`` of the Coulomb friction while sliding, +1, -1 or 0; the caller
        chooses it (sgn(v), or the direction of motion held over an integration step).
    dX : ndarray (NX,)
        Output.

    Notes
    -----
    With the chamber volumes ``V_a1 = V0 - A1 (x - x0)``, ``V_a2 = V0 + A2 (x - x0)``,
    ``V_b1 = V0 + A1 (x - x0)``, ``V_b2 = V0 - A2 (x - x0)`` and G the mass flow *into*
    each chamber (the paper's G_a2, G_b2 are outflows: its ``- G`` is our ``+ G``)::

        dP_a1/dt = kappa/V_a1 ( P_a1 A1 v + R T G_a1)                      Eq. (1)
        dP_a2/dt = kappa/V_a2 (-P_a2 A2 v + R T G_a2)                      Eq. (2)
        dP_b1/dt = kappa/V_b1 (-P_b1 A1 v + R T G_b1)                      Eq. (3)
        dP_b2/dt = kappa/V_b2 ( P_b2 A2 v + R T G_b2)                      Eq. (4)
        dx/dt = v,   M dv/dt = (F_b - F_a) - B v - F_coul(v) s             Eq. (5)

    T is T_atm in every chamber (the paper's operating point). G from Eqs. (7)-(10)
    (paper) or the rig's orifices (:mod:`pneutrack.plant.valves`); F_coul = F_c (paper)
    or Stribeck (rig, :func:`_coulomb`); the rig's spools follow
    ``s'' = wn^2 (u - s) - 2 zeta wn s'``. The output force is Eq. (6), :func:`force`.
    """
    A1 = pp[I_A1]
    A2 = pp[I_A2]
    dx = X[0] - pp[I_X0]
    V0 = pp[I_V0]
    va1 = V0 - A1 * dx
    va2 = V0 + A2 * dx
    vb1 = V0 + A1 * dx
    vb2 = V0 - A2 * dx
    v = 0.0 if stuck else X[1]
    umax = pp[I_UMAX]
    ua = min(max(u[0], -umax), umax)
    ub = min(max(u[1], -umax), umax)
    if kind == PAPER:
        ga1, ga2, gb1, gb2 = valve_flows_paper(pp, X, ua, ub)  # Eqs. (7)-(10)
        dX[6] = 0.0
        dX[7] = 0.0
        dX[8] = 0.0
        dX[9] = 0.0
    else:
        ga1 = ga2 = gb1 = gb2 = 0.0
        for j in range(4):  # chambers a1, a2, b1, b2 (a loop: one inlined port model)
            c = j // 2  # valve a or b
            g = port_inflow(port_opening(X[6 + 2 * c], j % 2, pp), pp[I_CA + c], X[2 + j], pp)
            if j == 0:
                ga1 = g
            elif j == 1:
                ga2 = g
            elif j == 2:
                gb1 = g
            else:
                gb2 = g
        dX[6] = X[7]
        dX[7] = spool_acceleration(pp, X[6], X[7], ua)
        dX[8] = X[9]
        dX[9] = spool_acceleration(pp, X[8], X[9], ub)
    k = pp[I_KAPPA]
    rt = pp[I_R] * pp[I_T]
    dX[2] = k / va1 * (X[2] * A1 * v + rt * ga1)  # Eq. (1)
    dX[3] = k / va2 * (-X[3] * A2 * v + rt * ga2)  # Eq. (2)
    dX[4] = k / vb1 * (-X[4] * A1 * v + rt * gb1)  # Eq. (3)
    dX[5] = k / vb2 * (X[5] * A2 * v + rt * gb2)  # Eq. (4)
    if stuck:
        dX[0] = 0.0
        dX[1] = 0.0
        return
    dX[0] = v
    dX[1] = (_drive(X, pp) - pp[I_B] * v - _coulomb(kind, pp, v) * sign) * pp[I_INV_M]  # Eq. (5)


@njit(cache=True, inline="always")
def rhs(kind: int, pp: Array, X: Array, u: Array, mode: int, dX: Array) -> None:  # pragma: no cover
    """dX/dt of :func:`state_derivative` in plant mode ``mode``, in place into dX.

    ``mode`` is the plant's friction mode: 0 sliding, the Coulomb friction opposing the
    velocity (sign sgn(v), 0 at v = 0); 1 stuck.
    """
    v = X[1]
    sign = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    state_derivative(kind, pp, X, u, mode == 1, sign, dX)


@njit(cache=True)
def _rk4(
    kind: int, pp: Array, X: Array, u: Array, h: float, stuck: bool, sign: float, work: Array
) -> None:  # pragma: no cover - compiled
    """One classical RK4 step of length h in place, friction state (``stuck``, ``sign``) held.

    ``X <- X + h/6 (k1 + 2 k2 + 2 k3 + k4)``, k_i = :func:`state_derivative` at the stages.
    The four stages share one (inlined) call site. ``work`` is scratch (>= 5, NX).
    """
    n = X.shape[0]
    xt = work[4]
    acc = work[0]
    k = work[1]
    for i in range(n):
        xt[i] = X[i]
        acc[i] = 0.0
    for stage in range(4):
        state_derivative(kind, pp, xt, u, stuck, sign, k)
        wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
        step = h if stage == 2 else 0.5 * h
        for i in range(n):
            acc[i] += wgt * k[i]
            if stage < 3:
                xt[i] = X[i] + step * k[i]
    for i in range(n):
        X[i] += h / 6.0 * acc[i]
    if stuck:
        X[1] = 0.0


_FRICTION_STATES = np.array([False, True])
"""The friction states :func:`plant_step` hands :func:`_rk4`, read from an array at run
time: a constant ``True`` or ``False`` is typed as a literal, and numba compiled ``_rk4``
(with its four inlined right-hand sides) once for each (about 4 s apiece on a fresh
install, ``benchmarks/bench_overhead.py``)."""


@njit(cache=True)
def plant_step(
    kind: int, pp: Array, X: Array, u: Array, h: float, mode: int, work: Array
) -> int:  # pragma: no cover - compiled
    """Advance X by one RK4 step of length h with u held; return the new friction mode.

    Parameters
    ----------
    kind : int
        ``PAPER`` or ``RIG``.
    pp : ndarray (NPP,)
        Packed parameters.
    X : ndarray (NX,)
        State, advanced in place.
    u : ndarray (2,)
        Valve commands [V], held over the step.
    h : float
        Step [s].
    mode : int
        Friction mode at the start: 0 sliding, 1 stuck.
    work : ndarray (6, NX)
        Scratch.

    Returns
    -------
    int
        Friction mode at the end of the step.

    Notes
    -----
    Sliding, the friction opposes the velocity at the start of the step (or the drive
    F_b - F_a if v = 0) and keeps that sign over the step. A step whose velocity reverses
    is redone up to the interpolated instant of v = 0 (so the stick event is located to
    O(h^2), not O(h)); the rest of the step continues stuck, or sliding the other way if
    the drive exceeds the breakaway force. Stuck, the step breaks away at the interpolated
    instant at which |F_b - F_a| reaches the breakaway force. Then the end stops (x in
    [0, L], inelastic) apply. The chamber pressures are the integrator's, unbounded
    (module docstring): no gas is added or removed after the step.
    """
    n = X.shape[0]
    stuck, sliding = _FRICTION_STATES[1], _FRICTION_STATES[0]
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
        _rk4(kind, pp, X, u, h, stuck, 0.0, work)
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
                _rk4(kind, pp, X, u, theta * h, stuck, 0.0, work)
            _rk4(kind, pp, X, u, (1.0 - theta) * h, sliding, 1.0 if fd1 > 0.0 else -1.0, work)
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
        _rk4(kind, pp, X, u, h, sliding, sg, work)
        v1 = X[1]
        if v1 * sg <= 0.0 and pp[I_VISCOUS_ONLY] == 0.0:
            theta = 1.0
            if v0 * sg > 0.0:
                theta = v0 / (v0 - v1)
            for i in range(n):
                X[i] = save[i]
            _rk4(kind, pp, X, u, theta * h, sliding, sg, work)
            X[1] = 0.0
            fd = _drive(X, pp)
            rest = (1.0 - theta) * h
            if abs(fd) <= fb:
                mode = 1
                if rest > 0.0:
                    _rk4(kind, pp, X, u, rest, stuck, 0.0, work)
            else:
                mode = 0
                if rest > 0.0:
                    _rk4(kind, pp, X, u, rest, sliding, 1.0 if fd > 0.0 else -1.0, work)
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
    return mode
