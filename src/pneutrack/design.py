"""The paper's controller design: derived quantities, transfer functions, minimal realizations.

:func:`design` turns a :class:`~pneutrack.params.RigParams` into a frozen :class:`Design` that holds
every derived quantity and transfer function of Section 4 (SI units throughout):

* internal model ``Hm = diag(beta/(s+beta), alpha/(s+c)^3)``, ``c = alpha^(1/3)`` (Eqs. 17, 28),
* stabilizing filter ``J = diag(3beta/(s+3beta), 3alpha/(s+c3)^3)``, ``c3 = (3alpha)^(1/3)``
  (Eq. 29),
* reference model ``H_YR = diag(H_a, H_b)`` built with ``C_f = omega_f^2/(s+omega_f)^2`` (Eq. 31),
* prefilter ``K = Hm^-1 H_YR`` (Eq. 25), non-interaction controller
  ``Cn = H^-1 Hm (I - Hm)^-1`` (Eq. 18) in closed form, and ``C1, C2`` of Eq. (27).

Three controllers share one interface, a linear time-invariant map from
``w = (F_ref - F0, x_ref - x0, F - F0, x - x0)`` [N, m, N, m] to ``u = (u_a, u_b)`` [V]:

========================  ===============================================  =====
name                      law                                              order
========================  ===============================================  =====
``'p'`` (Fig. 6)          ``u_a = K_PF (F_ref - F)``, ``u_b = K_PX (x_ref - x)``   0
``'noninteracting'``      ``u = Cn (r - y)`` (Fig. 3)                          3
``'proposed'``            ``u = Cn (v - y)``, ``v = (I - J)^-1 (K r - J Hm^-1 y)``  11
========================  ===============================================  =====

The proposed controller realizes ``(I - J)^-1`` once per channel (C1 and C2 of Eq. 27
share it; two separate integrators per channel would leave an unobservable mode), so
every realization is minimal; :func:`realization_report` verifies it with a PBH rank test.
Realizations are built from low-order blocks (order <= 3, :func:`pneutrack.lti.miso`),
each in a frequency-scaled observer canonical form, connected in series; no polynomial of
degree above 3 is ever put in companion form, which keeps the position channel
(coefficients up to ~1e10) accurate.

Where the rest lives: the coefficients of H(s) (Eq. 11) in :mod:`pneutrack.linear`; closed
loops and their checks in :mod:`pneutrack.loops`; sampling into the controller that the
simulator and the real-time loop step in :mod:`pneutrack.discrete`.

:func:`design` is cached per rig (a :class:`Design` is frozen), so asking again for the same
rig costs nothing.

References
----------
Paper, Sections 4.1-4.3, Eqs. (11)-(31); Figs. 3-6.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pneutrack._types import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, CONTROLLERS, Array, CArray
from pneutrack.errors import DesignError
from pneutrack.linear import eq11
from pneutrack.lti import (
    SS,
    TF,
    balance,
    blockdiag,
    discretize,
    miso,
    padd,
    pbh_minimal,
    pmul,
    series,
    static,
    tf,
)
from pneutrack.params import RigParams

if TYPE_CHECKING:
    import control

__all__ = [
    "Design",
    "Realization",
    "RealizationReport",
    "design",
    "realize",
    "assemble",
    "discrete_realization",
    "realization_report",
    "continuous_controller",
    "check_name",
]


def check_name(name: str) -> None:
    """Raise :class:`DesignError` unless ``name`` is one of :data:`CONTROLLERS`."""
    if name not in CONTROLLERS:
        raise DesignError(f"unknown controller {name!r}: allowed {', '.join(CONTROLLERS)}")


@dataclass(frozen=True, eq=False)
class Design:
    """Every derived quantity and transfer function of the paper's Section 4 (SI units).

    Diagonal transfer matrices (Hm, J, H_YR, K, C1, C2) are stored as their two diagonal
    entries ``(force channel a, position channel b)``; ``Cn`` as a full 2x2 nested tuple
    ``((Cn11, Cn12), (Cn21, Cn22))`` with rows (u_a, u_b) and columns (F, x) errors.

    Attributes
    ----------
    rig : RigParams
        The rig the design was computed from.
    eta : float
        kappa R T_atm / V0 [Pa/kg], Eq. (11).
    K_E : float
        Pneumatic stiffness kappa (A1^2 P10 + A2^2 P20) / V0 [N/m], Eq. (11).
    leak : float
        eta k_p0 [rad/s]: the plant's leak pole is at -leak (cancelled by a zero of Cn).
    beta : float
        K_PF eta k_qa (A1 + A2) [rad/s], Eq. (28).
    alpha : float
        K_PX eta k_qb (A1 + A2) [rad^3/s^3], Eq. (28).
    c, c3 : float
        alpha^(1/3) and (3 alpha)^(1/3) [rad/s], Eqs. (28), (29).
    omega_f : float
        Corner of C_f [rad/s], Eq. (31).
    h : ndarray (3,)
        [h2, h1, h0] with (s + beta)(s + omega_f)^2 = s^3 + h2 s^2 + h1 s + h0, Eq. (31).
    g : ndarray (5,)
        [g4, g3, g2, g1, g0] with (s + c)^3 (s + omega_f)^2 = s^5 + g4 s^4 + ... + g0, Eq. (31).
    N : ndarray (3,)
        M s^2 + (eta k_p0 M + B) s + (eta k_p0 B + 2 K_E), the plant's second-order factor.
    Hm, J, C_f, H_YR, K, Cn, C1, C2
        Transfer functions of Eqs. (17)-(18), (25)-(29), (31).
    """

    rig: RigParams
    eta: float
    K_E: float
    leak: float
    beta: float
    alpha: float
    c: float
    c3: float
    omega_f: float
    K_PF: float
    K_PX: float
    k_qa: float
    k_qb: float
    h: Array
    g: Array
    N: Array
    Hm: tuple[TF, TF]
    J: tuple[TF, TF]
    C_f: TF
    H_YR: tuple[TF, TF]
    K: tuple[TF, TF]
    Cn: tuple[tuple[TF, TF], tuple[TF, TF]]
    C1: tuple[TF, TF]
    C2: tuple[TF, TF]

    def derived(self) -> dict[str, float | list[float]]:
        """eta, K_E, beta, alpha, h, g as plain floats/lists (JSON ready, SI)."""
        return {
            "eta": self.eta,
            "K_E": self.K_E,
            "beta": self.beta,
            "alpha": self.alpha,
            "h": [float(v) for v in self.h],
            "g": [float(v) for v in self.g],
        }


@functools.lru_cache(maxsize=128)
def design(rig: RigParams) -> Design:
    """Compute the paper's design from ``rig.paper`` and ``rig.design``.

    Parameters
    ----------
    rig : RigParams

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        A derived quantity is not finite or not positive. Whether a loop closed with the
        design is stable is checked by :func:`pneutrack.loops.closed_loop_check`, which
        :func:`pneutrack.discrete.build_controller` runs before it returns a controller.

    Notes
    -----
    With g = eta (A1 + A2), e = eta k_p0, c = alpha^(1/3), c3 = (3 alpha)^(1/3),
    q(s) = s^2 + 3 c s + 3 c^2 and q3(s) = s^2 + 3 c3 s + 3 c3^2 (the paper's J, with the
    factors ``[design] J_factor_F = J_factor_x = 3``)::

        beta  = K_PF g k_qa,  alpha = K_PX g k_qb                               (28)
        Hm_a  = beta/(s+beta),    Hm_b = alpha/(s+c)^3                          (17, 28)
        J_a   = 3beta/(s+3beta),  J_b  = 3alpha/(s+c3)^3                        (29)
        H_a   = (h2 s^2+h1 s+h0)/((s+beta)(s+w)^2)
        H_b   = (g2 s^2+g1 s+g0)/((s+c)^3 (s+w)^2)                              (31)
        K_a   = (h2 s^2+h1 s+h0)/(beta (s+w)^2),  K_b = (g2 s^2+g1 s+g0)/(alpha (s+w)^2)  (25)
        Cn11  = (K_PF/2) (s+e)/s,              Cn12 = -(K_PX/2)(k_qb/k_qa) N(s)/q(s)
        Cn21  = (K_PF/2)(k_qa/k_qb) (s+e)/s,   Cn22 =  (K_PX/2) N(s)/q(s)       (18)
        C1_a  = K_a (s+3beta)/s,               C1_b = K_b (s+c3)^3/(s q3)       (27)
        C2_a  = 3 (s+beta)/s,                  C2_b = 3 (s+c)^3/(s q3)          (27)

    With other factors k_F, k_x (beyond the paper; ``pneutrack tune`` offers them), every 3
    of J, C1 and C2 above becomes k_F on the force channel and k_x on the position channel,
    and c3 = (k_x alpha)^(1/3): C1 = K (I - J)^-1 and C2 = (I - J)^-1 J Hm^-1 as before, since
    (s + c3)^3 - k_x alpha = s q3(s) for any k_x.

    Cn follows from H^-1 = [[(s+e)/(2 g k_qa), -s N/(2 g k_qa)], [(s+e)/(2 g k_qb),
    s N/(2 g k_qb)]] and Hm (I - Hm)^-1 = diag(beta/s, alpha/(s q)); the plant's pole at
    s = 0 (H is not in RH-infinity) cancels against the s of s N, so every entry is proper
    (docs/derivations.md, items 1-2).

    References
    ----------
    Paper, Eqs. (11), (17), (18), (25)-(31).
    """
    p = rig.paper
    dp = rig.design
    h11 = eq11(p)
    gain, e = h11.g, h11.e
    beta = dp.K_PF * gain * p.k_qa
    alpha = dp.K_PX * gain * p.k_qb
    c = alpha ** (1.0 / 3.0)
    kF, kx = dp.J_factor_F, dp.J_factor_x  # the paper's 3 and 3 (Eq. 29)
    c3 = (kx * alpha) ** (1.0 / 3.0)
    w = dp.omega_f
    for label, val in (("eta", p.eta), ("K_E", p.K_E), ("beta", beta), ("alpha", alpha)):
        if not (math.isfinite(val) and val > 0):
            raise DesignError(f"derived {label} = {val!r} must be finite and > 0")

    wf2 = pmul([1.0, w], [1.0, w])  # (s + w)^2
    cube = pmul([1.0, c], [1.0, c], [1.0, c])  # (s + c)^3
    cube3 = pmul([1.0, c3], [1.0, c3], [1.0, c3])  # (s + c3)^3
    q = np.array([1.0, 3.0 * c, 3.0 * c * c])
    sq3 = np.array([1.0, 3.0 * c3, 3.0 * c3 * c3, 0.0])  # (s+c3)^3 - kx alpha, exact integrator
    den_a = pmul([1.0, beta], wf2)
    den_b = pmul(cube, wf2)
    h = den_a[1:].copy()
    g = den_b[1:].copy()
    hlow, glow = den_a[1:], den_b[3:]
    Nc = h11.N
    ratio = p.k_qa / p.k_qb

    Hm = (tf([beta], [1.0, beta]), tf([alpha], cube))
    J = (tf([kF * beta], [1.0, kF * beta]), tf([kx * alpha], cube3))
    C_f = tf([w * w], wf2)
    H_YR = (tf(hlow, den_a), tf(glow, den_b))
    K = (tf(hlow, beta * wf2), tf(glow, alpha * wf2))
    ka = 0.5 * dp.K_PF
    kb = 0.5 * dp.K_PX
    Cn = (
        (tf(ka * np.array([1.0, e]), [1.0, 0.0]), tf(-kb / ratio * Nc, q)),
        (tf(ka * ratio * np.array([1.0, e]), [1.0, 0.0]), tf(kb * Nc, q)),
    )
    C1 = (
        tf(pmul(hlow, [1.0, kF * beta]), pmul(beta * wf2, [1.0, 0.0])),
        tf(pmul(glow, cube3), pmul(alpha * wf2, sq3)),
    )
    C2 = (tf([kF, kF * beta], [1.0, 0.0]), tf(kx * cube, sq3))
    d = Design(
        rig=rig,
        eta=p.eta,
        K_E=p.K_E,
        leak=e,
        beta=beta,
        alpha=alpha,
        c=c,
        c3=c3,
        omega_f=w,
        K_PF=dp.K_PF,
        K_PX=dp.K_PX,
        k_qa=p.k_qa,
        k_qb=p.k_qb,
        h=h,
        g=g,
        N=Nc,
        Hm=Hm,
        J=J,
        C_f=C_f,
        H_YR=H_YR,
        K=K,
        Cn=Cn,
        C1=C1,
        C2=C2,
    )
    return d


def _channel_scalar(d: Design, ch: int, name: str, with_d: bool) -> SS:
    """One channel's map (r_i, y_i[, d_i]) -> scalar Cn-stage output (before the output mix).

    Force channel (ch = 0) and position channel (ch = 1) of the controller ``name``:

    * 'p': ``e = r - y`` and the gain K_PF or K_PX (order 0);
    * 'noninteracting': ``e = r - y`` into ``(K_PF/2)(s+e)/s`` or ``(K_PX/2) N/q`` (order 1, 2);
    * 'proposed': the prefilter K_i (order 2), then the shared-denominator pair
      ``e = (I-J_i)^-1 K_i r - ((I-J_i)^-1 J_i Hm_i^-1 + 1) y`` = ``C1_i r - (C2_i + 1) y``
      (order 1 or 3: one (I-J_i)^-1 per channel), then the Cn stage.

    ``with_d`` adds an input d_i summed into the Cn stage's input (``v + d - y``), the
    disturbance of Eq. (21) at the input of H0.
    """
    if name == "p":
        gain = d.K_PF if ch == 0 else d.K_PX
        return static(np.array([[gain, -gain] + ([gain] if with_d else [])]))
    if ch == 0:
        cn = miso([0.5 * d.K_PF * np.array([1.0, d.leak])], np.array([1.0, 0.0]))
    else:
        cn = miso([0.5 * d.K_PX * d.N], d.Cn[1][1].den)
    if name == "noninteracting":
        err = static(np.array([[1.0, -1.0] + ([1.0] if with_d else [])]))
        return series(err, cn)
    # proposed
    if ch == 0:
        beta = d.beta
        Wden = np.array([1.0, 0.0])
        W_r = np.array([1.0, 3.0 * beta])  # (I - J_a)^-1 numerator
        W_y = -np.array([4.0, 3.0 * beta])  # -(C2_a + 1) numerator: -(3(s+beta) + s)
    else:
        Wden = d.C2[1].den  # s q3(s)
        W_r = pmul([1.0, d.c3], [1.0, d.c3], [1.0, d.c3])
        W_y = -padd(d.C2[1].num, Wden)
    Kst = miso([d.K[ch].num], d.K[ch].den)
    pre = blockdiag(Kst, static(np.eye(2 if with_d else 1)))
    E = miso([W_r, W_y], Wden)
    if with_d:
        E = SS(E.A, np.hstack([E.B, np.zeros((E.n, 1))]), E.C, np.hstack([E.D, [[1.0]]]))
    return series(series(pre, E), cn)


@functools.lru_cache(maxsize=256)
def assemble(d: Design, name: str, with_d: bool = False) -> SS:
    """Whole controller from w = (F_ref, x_ref, F, x)[, d_a, d_b] (deviations) to u.

    Cached per (design, name, with_d): a :class:`Design` is frozen and compared by
    identity, and :func:`design` returns the same object for the same rig. The returned
    :class:`~pneutrack.lti.SS` is shared; do not modify its arrays.
    """
    check_name(name)
    ga = _channel_scalar(d, 0, name, with_d)
    gb = _channel_scalar(d, 1, name, with_d)
    if name == "p":
        da, db = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    else:
        da = np.array([1.0, d.k_qa / d.k_qb])  # column 1 of Cn / Cn11
        db = np.array([-d.k_qb / d.k_qa, 1.0])  # column 2 of Cn / Cn22
    na, nb = ga.n, gb.n
    m = 6 if with_d else 4
    cols_a = [0, 2, 4] if with_d else [0, 2]
    cols_b = [1, 3, 5] if with_d else [1, 3]
    A = np.zeros((na + nb, na + nb))
    A[:na, :na] = ga.A
    A[na:, na:] = gb.A
    B = np.zeros((na + nb, m))
    B[:na, cols_a] = ga.B
    B[na:, cols_b] = gb.B
    C = np.hstack([np.outer(da, ga.C[0]), np.outer(db, gb.C[0])])
    D = np.zeros((2, m))
    D[:, cols_a] += np.outer(da, ga.D[0])
    D[:, cols_b] += np.outer(db, gb.D[0])
    return balance(SS(A, B, C, D), _input_scale(d, m))


@functools.lru_cache(maxsize=256)
def discrete_realization(d: Design, name: str, method: str) -> SS:
    """:func:`assemble`'s realization of ``name`` sampled at the rig's Ts by ``method``.

    Cached per (design, name, method): the one sampled controller that both the sampled
    closed loop (:func:`pneutrack.loops.sampled_closed_loop`) and the controller that runs
    (:func:`pneutrack.discrete.build_controller`) are built from. Do not modify its arrays.
    """
    return discretize(assemble(d, name), d.rig.timing.Ts, method)


def _input_scale(d: Design, m: int) -> Array:
    """Volt-equivalent size of each controller input: 1/K_PF [N], 1/K_PX [m]."""
    return np.resize(np.array([1.0 / d.K_PF, 1.0 / d.K_PX]), m)


# ----------------------------------------------------------------------------------------
# Public realizations
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Realization:
    """A continuous-time controller realization ``dx = A x + B w``, ``u = C x + D w``.

    Attributes
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    A, B, C, D : ndarray, shapes (n, n), (n, 4), (2, n), (2, 4)
        On w = (F_ref - F0, x_ref - x0, F - F0, x - x0) [N, m, N, m] to u [V].
    """

    name: str
    A: Array
    B: Array
    C: Array
    D: Array

    @property
    def order(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    def eval(self, s: CArray) -> CArray:
        """Frequency response at ``s`` (k,), shape (k, 2, 4)."""
        return SS(self.A, self.B, self.C, self.D).eval(s)


def realize(d: Design, name: str) -> Realization:
    """Minimal continuous-time realization of controller ``name``.

    Parameters
    ----------
    d : Design
    name : {'p', 'noninteracting', 'proposed'}

    Returns
    -------
    Realization
        Orders: 'p' 0, 'noninteracting' 3 (force 1, position 2), 'proposed' 11
        (force 4 = K_a 2 + (I-J_a)^-1 1 + Cn 1; position 7 = K_b 2 + (I-J_b)^-1 3 + Cn 2).
        Each is minimal: the blocks are coprime and no pole of one cancels a zero of the
        next (verified by the PBH test of :func:`realization_report`).

    Raises
    ------
    DesignError
        Unknown ``name``.

    Notes
    -----
    Per channel i the proposed controller is ``u = cn_i Cn_ii (v_i - y_i)`` with
    ``v_i - y_i = (I - J_i)^-1 K_i r_i - ((I - J_i)^-1 J_i Hm_i^-1 + 1) y_i`` (Eqs. 25-27;
    Figs. 4, 5), where cn_a = (1, k_qa/k_qb) and cn_b = (-k_qb/k_qa, 1) are the (constant)
    directions of Cn's columns (Eq. 18).

    References
    ----------
    Paper, Eqs. (18), (25)-(29); Figs. 3-6.
    """
    G = assemble(d, name)
    return Realization(name, G.A, G.B, G.C, G.D)


@dataclass(frozen=True)
class RealizationReport:
    """Order and minimality of a controller realization (:func:`realization_report`).

    Attributes
    ----------
    order : int
    minimal : bool
        PBH rank test passed.
    pbh_margin : float
        Smallest sigma_min/sigma_max of the PBH matrices; > 1e-9 means minimal.
    poles : ndarray (order,), complex
        Controller poles [rad/s], sorted.
    """

    order: int
    minimal: bool
    pbh_margin: float
    poles: CArray

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form; poles as [re, im] pairs."""
        return {
            "order": self.order,
            "minimal": self.minimal,
            "pbh_margin": self.pbh_margin,
            "poles": [[float(z.real), float(z.imag)] for z in self.poles],
        }


def realization_report(d: Design, name: str) -> RealizationReport:
    """Order and minimality (PBH rank test) of :func:`realize`'s result."""
    r = realize(d, name)
    ok, margin = pbh_minimal(SS(r.A, r.B, r.C, r.D))
    poles = np.sort_complex(np.linalg.eigvals(r.A)) if r.order else np.zeros(0, complex)
    return RealizationReport(r.order, ok, margin, np.asarray(poles, dtype=np.complex128))


def continuous_controller(d: Design, name: str) -> control.StateSpace:
    """The continuous-time controller ``name`` as a python-control StateSpace.

    Inputs are named ``F_ref, x_ref, F, x`` (deviations from (F0, x0), SI), outputs
    ``u_a, u_b`` [V]. See :func:`realize`.
    """
    import control

    r = realize(d, name)
    return control.ss(
        r.A, r.B, r.C, r.D,
        inputs=list(CONTROLLER_INPUTS), outputs=list(CONTROLLER_OUTPUTS), name=name,
    )  # fmt: skip
