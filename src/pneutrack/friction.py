"""Friction compensation: fine positioning by balanced drive pulses (an addition to the paper).

Why the paper's controller hunts on a rig with stiction
-------------------------------------------------------
The disturbance observer's integrator (the pole at s = 0 of (I - J)^-1) ramps the valve
demand while the piston sticks short of the target, until the drive ``D = F_b - F_a`` on
the pistons reaches the breakaway force F_s. Friction then drops to the Coulomb level
F_c; the excess F_s - F_c accelerates the piston, and with the viscous B the slip runs at
about (F_s - F_c) / B (9 cm/s for the default rig) for tens of milliseconds, far past a
target a few tenths of a millimetre away, and the cycle repeats on the other side. A
dead zone on the integrator alone cannot end this: every breakaway from rest slips
further than the dead zone is wide.

What this does
--------------
Once the position reference has stood still for ``T_enter`` (0.3 s), the shaped reference
has arrived, the valves have not saturated and the piston sticks (the last ``n_avg``
readings within one A/D count) off its target (beyond ``band``), the position half of the
command is taken over by a sequence of *trials*; the force half stays the paper's
controller's. In the valve flow units of Eq. (11), with ``g = eta (A1 + A2)``::

    dF/dt = -e F + 2 g alpha      alpha = (k_qa u_a + k_qb u_b) / 2     (force part)
    dD/dt = -e D + 2 g beta - ... beta  = (k_qb u_b - k_qa u_a) / 2     (drive part)

so a command ``u_a = (alpha - beta) / k_qa``, ``u_b = (alpha + beta) / k_qb`` changes the
drive by ``beta`` without touching the force the load cell reads. The controller's own
``alpha`` is kept; ``beta`` becomes, per trial,

* a **balanced pulse** toward the target: ``+beta_p`` then ``-beta_p`` for as many
  samples, at most ``amp`` of the largest drive flow ``beta_max = u_max min(k_qa, k_qb)``,
  of area ``Q`` (in ``beta_max`` x samples). The drive rises by about ``2 g beta_max Ts Q``
  and returns to where it was, so a pulse that does not reach the breakaway force leaves
  the piston and the drive as they were, and one that exceeds it by a little moves the
  piston by a little: the drive falls back at full rate before friction has dropped to
  the Coulomb level (no runaway slip);
* then ``rest`` samples at ``beta = 0`` (the drive relaxes to its holding value through
  the valve leakage, pole -e), after which the mean of the last ``n_avg`` position
  readings decides the next trial.

The pulse area adapts (pulse-width control, Yang and Tomizuka 1988): it grows by
``growth`` after a trial that did not move the piston, by 3 % after one that moved it
less than 30 % of the remaining error, and shrinks by ``growth`` in the direction that
overshot the target. Within ``band`` (one A/D count) of the target the piston is left
stuck (``beta = 0``): the drive stays below breakaway and nothing hunts; beyond
``band_exit`` (three counts) the trials resume. A new position reference ends the mode at
once and the paper's controller takes over again; its state followed the applied command
through the anti-windup gain all along (observer form), so the return is bumpless.

Friction values
---------------
Only the breakaway force F_s of the rig file (``[friction] F_s``) is used, to size the
first pulse (``Q0``: 60 % of F_s) and the largest (``Q_max``: 3 F_s); the adaptation finds
the actual breakaway, so an estimate 30 % off in either direction works (tested).

References
----------
S. Yang and M. Tomizuka, "Adaptive pulse width control for precise positioning under the
influence of stiction and Coulomb friction", J. Dyn. Sys., Meas., Control 110 (1988).
B. Armstrong-Helouvry, P. Dupont and C. Canudas de Wit, "A survey of models, analysis
tools and compensation methods for the control of machines with friction", Automatica 30
(1994), Sec. 6 (integral action near the set point, impulsive control).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pneutrack._types import Array
from pneutrack.errors import DesignError
from pneutrack.linear import eq11
from pneutrack.params import RigParams

__all__ = [
    "FrictionCompensation",
    "friction_override",
    "FC_LEN",
    "FC_MODE",
    "FC_TRIALS",
    "MODE_NAMES",
]

#: Longest position average (samples).
NAVG_MAX = 32
# Parameters.
_Q0, _QMAX, _GROWTH, _BAND, _BAND_EXIT, _N_ENTER, _REST, _NAVG = 0, 1, 2, 3, 4, 5, 6, 7
_KQA, _KQB, _BMAX, _AMP, _LSB, _UMAX = 8, 9, 10, 11, 12, 13
# State.
FC_MODE = 14  #: 0 off (the paper's controller), 1 trials, 2 holding
_NCONST, _RPREV, _STARTED, _DIR, _XPREV, _HAS_XPREV = 15, 16, 17, 18, 19, 20
_QP, _QN, _PHASE, _NON, _QT, _AT, _SGN = 21, 22, 23, 24, 25, 26, 27
FC_TRIALS = 28  #: number of pulses so far
_XI, _XN, _XBUF = 29, 30, 31
FC_LEN = _XBUF + NAVG_MAX
#: Names of the modes in FC_MODE.
MODE_NAMES = ("off", "trials", "holding")


@njit(cache=True)
def _pulse_value(fc: Array, j: int) -> float:  # pragma: no cover - compiled
    """Sample ``j`` of the current trial in units of beta_max (0 in the rest phase)."""
    non = int(fc[_NON])
    q = fc[_QT]
    a = fc[_AT]
    if j < non:
        return float(fc[_SGN] * min(a, q - j * a))
    if j < 2 * non:
        i = j - non
        return float(-fc[_SGN] * min(a, q - i * a))
    return 0.0


@njit(cache=True)
def _start_trial(fc: Array, q: float, sgn: float, a: float) -> None:  # pragma: no cover
    """A pulse of area ``q`` (beta_max x samples, amplitude ``a``) in direction ``sgn``."""
    fc[_QT] = q
    fc[_AT] = a
    fc[_SGN] = sgn
    fc[_NON] = math.ceil(q / a - 1e-12) if q > 0.0 else 0.0
    fc[_PHASE] = 0.0


@njit(cache=True)
def _x_mean(fc: Array, navg: int) -> float:  # pragma: no cover - compiled
    """Mean of the last ``navg`` position readings (the ring)."""
    s = 0.0
    for i in range(navg):
        s += fc[_XBUF + i]
    return s / navg


@njit(cache=True)
def friction_override(
    fc: Array, raw_x: float, w: Array, v0: float, v1: float, c: Array
) -> None:  # pragma: no cover - compiled
    """Replace the drive part of the controller's command ``(v0, v1)`` (module docstring).

    ``raw_x`` is the unshaped position reference deviation, ``w`` the controller input
    (shaped references, measurements); ``c`` (2,) receives the command before saturation,
    ``(v0, v1)`` itself while the mode is off.
    """
    lsb = fc[_LSB]
    navg = int(fc[_NAVG])
    # The last navg position readings (a ring).
    xi = int(fc[_XI])
    fc[_XBUF + xi] = w[3]
    fc[_XI] = (xi + 1) % navg
    if fc[_XN] < navg:
        fc[_XN] += 1.0
    if fc[_STARTED] == 0.0 or raw_x != fc[_RPREV]:  # a new reference: T_enter from here
        fc[_NCONST] = 0.0
        fc[FC_MODE] = 0.0
        fc[_PHASE] = -1.0
    else:
        fc[_NCONST] += 1.0
    fc[_RPREV] = raw_x
    fc[_STARTED] = 1.0
    umax = fc[_UMAX]
    if fc[FC_MODE] == 0.0 and (abs(w[1] - raw_x) > 0.1 * lsb or abs(v0) > umax or abs(v1) > umax):
        fc[_NCONST] = 0.0
    c[0] = v0
    c[1] = v1
    if fc[FC_MODE] == 0.0 and fc[_NCONST] < fc[_N_ENTER]:
        return
    if fc[FC_MODE] == 0.0:
        if fc[_XN] < navg:
            return
        lo = fc[_XBUF]
        hi = fc[_XBUF]
        for i in range(1, navg):
            lo = min(lo, fc[_XBUF + i])
            hi = max(hi, fc[_XBUF + i])
        if hi - lo > 1.01 * lsb or abs(raw_x - _x_mean(fc, navg)) <= fc[_BAND]:
            return  # moving, or stuck on target: nothing to finish yet
        fc[FC_MODE] = 1.0
        _start_trial(fc, 0.0, 1.0, 1.0)  # a rest phase first
        fc[_HAS_XPREV] = 0.0
    kqa = fc[_KQA]
    kqb = fc[_KQB]
    bmax = fc[_BMAX]
    alpha = 0.5 * (kqa * v0 + kqb * v1)
    ua = umax * kqa
    ub = umax * kqb
    b_lo = max(alpha - ua, -ub - alpha)
    b_hi = min(alpha + ua, ub - alpha)
    a_now = max(0.05, min(fc[_AMP], min(b_hi, -b_lo) / bmax))
    trial_len = 2.0 * fc[_NON] + fc[_REST]
    if fc[_PHASE] < 0.0 or fc[_PHASE] >= trial_len:
        xav = _x_mean(fc, navg)
        e = raw_x - xav
        if fc[FC_MODE] == 2.0 and abs(e) > fc[_BAND_EXIT]:
            fc[FC_MODE] = 1.0
        if fc[FC_MODE] == 1.0:
            if abs(e) <= fc[_BAND]:
                fc[FC_MODE] = 2.0
            else:
                d = 1.0 if e > 0.0 else -1.0
                qd = _QP if d > 0.0 else _QN
                qo = _QN if d > 0.0 else _QP
                if fc[_HAS_XPREV] != 0.0:
                    dx = xav - fc[_XPREV]
                    moved = abs(dx) > 0.5 * lsb
                    if fc[_DIR] == d:
                        if not moved:
                            fc[qd] = min(fc[qd] * fc[_GROWTH], fc[_QMAX])
                        elif abs(dx) < 0.3 * abs(e):
                            fc[qd] *= 1.03
                    elif fc[_DIR] == -d:  # overshot: gentler in the direction that did it
                        fc[qo] /= fc[_GROWTH]
                fc[_DIR] = d
                fc[_XPREV] = xav
                fc[_HAS_XPREV] = 1.0
                _start_trial(fc, fc[qd], d, a_now)
                fc[FC_TRIALS] += 1.0
        if fc[FC_MODE] == 2.0:
            _start_trial(fc, 0.0, 1.0, 1.0)
            fc[_PHASE] = fc[_REST] - 1.0  # one sample of rest, then decide again
    j = int(fc[_PHASE])
    beta = _pulse_value(fc, j) * bmax
    fc[_PHASE] = j + 1.0
    beta = min(max(beta, b_lo), b_hi)
    c[0] = (alpha - beta) / kqa
    c[1] = (alpha + beta) / kqb


@dataclass(frozen=True)
class FrictionCompensation:
    """Settings of the fine-positioning mode (module docstring).

    Parameters
    ----------
    F_s : float
        Breakaway force estimate [N] (the rig file's ``[friction] F_s``); sizes the pulses.
    x_lsb : float
        Position A/D count [m]: the band and the test for a stuck piston.
    k_qa, k_qb, g : float
        Valve flow gains [(kg/s)/V] and eta (A1 + A2) [N/kg] of Eq. (11) (:func:`eq11`).
    T_enter : float
        Time the position reference must stand still before the mode starts [s].
    amp : float
        Largest pulse amplitude as a fraction of beta_max, in (0, 1].
    growth : float
        Factor on the pulse area after a trial that did not move the piston, > 1.
    band, band_exit : float
        Hold within ``band``, resume trials beyond ``band_exit`` [A/D counts].
    rest, n_avg : int
        Rest samples after a pulse; position readings averaged for a decision.
    """

    F_s: float
    x_lsb: float
    k_qa: float
    k_qb: float
    g: float
    T_enter: float = 0.3
    amp: float = 0.7
    growth: float = 1.15
    band: float = 1.0
    band_exit: float = 3.0
    rest: int = 25
    n_avg: int = 8

    def __post_init__(self) -> None:
        checks = (
            ("F_s", self.F_s > 0),
            ("x_lsb", self.x_lsb > 0),
            ("k_qa", self.k_qa > 0),
            ("k_qb", self.k_qb > 0),
            ("g", self.g > 0),
            ("T_enter", self.T_enter > 0),
            ("amp", 0 < self.amp <= 1),
            ("growth", self.growth > 1),
            ("band", self.band > 0),
            ("band_exit", self.band_exit > self.band),
        )
        for key, ok in checks:
            v = getattr(self, key)
            num = isinstance(v, int | float) and not isinstance(v, bool)
            if not num or not math.isfinite(v) or not ok:
                raise DesignError(f"friction compensation {key} = {v!r}: out of range")
        if not 1 <= self.n_avg <= NAVG_MAX or self.rest < self.n_avg:
            raise DesignError(
                f"friction compensation n_avg = {self.n_avg!r}, rest = {self.rest!r}: "
                f"need 1 <= n_avg <= {NAVG_MAX} and rest >= n_avg"
            )

    @classmethod
    def derive(cls, rig: RigParams) -> FrictionCompensation:
        """Defaults from the rig file: its breakaway force and its position A/D count."""
        s = rig.sensors
        q = eq11(rig.paper)
        return cls(
            F_s=rig.friction.F_s,
            x_lsb=s.lsb("x"),
            k_qa=q.k_qa,
            k_qb=q.k_qb,
            g=q.g,
        )

    def state(self, Ts: float, u_max: float) -> Array:
        """A fresh packed parameter-and-state vector (FC_LEN,) for :func:`friction_override`."""
        bmax = u_max * min(self.k_qa, self.k_qb)
        rate = 2.0 * self.g * bmax  # drive rate [N/s] at beta_max
        fc = np.zeros(FC_LEN)
        fc[_Q0] = 0.6 * self.F_s / (rate * Ts)
        fc[_QMAX] = 3.0 * self.F_s / (rate * Ts)
        fc[_GROWTH] = self.growth
        fc[_BAND] = self.band * self.x_lsb
        fc[_BAND_EXIT] = self.band_exit * self.x_lsb
        fc[_N_ENTER] = round(self.T_enter / Ts)
        fc[_REST] = self.rest
        fc[_NAVG] = self.n_avg
        fc[_KQA], fc[_KQB], fc[_BMAX], fc[_AMP] = self.k_qa, self.k_qb, bmax, self.amp
        fc[_LSB], fc[_UMAX] = self.x_lsb, u_max
        fc[_QP] = fc[_QN] = fc[_Q0]
        fc[_PHASE] = -1.0
        return fc

    def to_dict(self) -> dict[str, float | int]:
        """The settings as plain numbers (JSON ready)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}
