"""The paper's controllers: derived design, minimal realizations, sampled controllers, checks.

:func:`design` turns a :class:`~pneutrack.params.Rig` into a frozen :class:`Design` that holds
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

The proposed controller realizes ``(I - J)^-1`` once per channel (NOTES.md, trap 2), so
every realization is minimal; :func:`realization_report` verifies it with a PBH rank test.
Realizations are built from low-order blocks (order <= 3), each in a frequency-scaled
observer canonical form, connected in series; no polynomial of degree above 3 is ever put
in companion form, which keeps the position channel (coefficients up to ~1e10) accurate.

:func:`build_controller` samples a realization (Tustin by default, or ZOH) into the
:class:`~pneutrack.discrete.StateSpaceController` that both the simulator and the real-time
loop step. :func:`closed_loop_check` closes the loop with the linear plant of Eq. (11),
continuous and sampled, and refuses (:class:`~pneutrack.errors.DesignError`) any design
whose interconnection is not internally stable.

python-control is imported only inside the functions that return its objects, so
``import pneutrack.design`` does not load it.

References
----------
Paper, Sections 4.1-4.3, Eqs. (11)-(31); Figs. 3-6.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from pneutrack.discrete import INPUTS, OUTPUTS, StateSpaceController
from pneutrack.errors import DesignError
from pneutrack.params import PaperParams, Rig

if TYPE_CHECKING:
    import control

__all__ = [
    "CONTROLLERS",
    "METHODS",
    "TF",
    "Design",
    "Realization",
    "ClosedLoop",
    "LoopCheck",
    "design",
    "realize",
    "continuous_controller",
    "build_controller",
    "plant_ss",
    "closed_loop",
    "sampled_closed_loop",
    "closed_loop_check",
    "realization_report",
    "export_design",
    "describe_design",
    "eval_diag",
    "eval_matrix",
]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

CONTROLLERS = ("p", "noninteracting", "proposed")
"""Names accepted by :func:`build_controller` and friends."""

METHODS = ("tustin", "zoh")
"""Discretization methods accepted by :func:`build_controller`."""


# ----------------------------------------------------------------------------------------
# Rational functions
# ----------------------------------------------------------------------------------------


def _trim(c: Array) -> Array:
    c = np.atleast_1d(np.asarray(c, dtype=np.float64))
    nz = np.flatnonzero(c)
    return c[nz[0] :] if nz.size else np.zeros(1)


@dataclass(frozen=True, eq=False)
class TF:
    """A real SISO rational function ``num(s) / den(s)``, coefficients highest power first.

    Attributes
    ----------
    num, den : ndarray
        Polynomial coefficients in SI units (powers of s in rad/s).
    """

    num: Array
    den: Array

    def __post_init__(self) -> None:
        object.__setattr__(self, "num", _trim(self.num))
        object.__setattr__(self, "den", _trim(self.den))
        if not np.any(self.den):
            raise DesignError("transfer function with a zero denominator")

    def __call__(self, s: complex | CArray) -> CArray:
        """Value at the complex frequencies ``s`` (any shape)."""
        s_ = np.asarray(s, dtype=np.complex128)
        return np.asarray(np.polyval(self.num, s_) / np.polyval(self.den, s_), dtype=np.complex128)

    @property
    def is_proper(self) -> bool:
        """deg num <= deg den."""
        return len(self.num) <= len(self.den)

    @property
    def poles(self) -> CArray:
        """Roots of the denominator [rad/s]."""
        return np.asarray(np.roots(self.den), dtype=np.complex128)

    def to_control(self) -> control.TransferFunction:
        """As a python-control SISO transfer function."""
        import control

        return control.tf(self.num, self.den)

    def __str__(self) -> str:
        return f"({_poly_str(self.num)}) / ({_poly_str(self.den)})"


def _poly_str(c: Array) -> str:
    n = len(c) - 1
    terms = []
    for k, a in enumerate(c):
        p = n - k
        if a == 0 and len(c) > 1:
            continue
        mono = "" if p == 0 else ("s" if p == 1 else f"s^{p}")
        coef = f"{a:.6g}"
        if mono and coef == "1":
            coef = ""
        elif mono and coef == "-1":
            coef = "-"
        terms.append(f"{coef}{'*' if coef and coef != '-' and mono else ''}{mono}")
    return " + ".join(terms).replace("+ -", "- ") if terms else "0"


def _tf(num: Sequence[float] | Array, den: Sequence[float] | Array) -> TF:
    return TF(np.asarray(num, dtype=np.float64), np.asarray(den, dtype=np.float64))


def _pmul(*ps: Sequence[float] | Array) -> Array:
    out: Array = np.ones(1)
    for p in ps:
        out = np.asarray(np.polymul(out, np.asarray(p, dtype=np.float64)), dtype=np.float64)
    return out


def _padd(a: Array, b: Array) -> Array:
    return np.asarray(np.polyadd(a, b), dtype=np.float64)


def eval_diag(entries: tuple[TF, TF], s: CArray) -> CArray:
    """Diagonal transfer matrix ``diag(entries)`` at ``s`` (k,), shape (k, 2, 2)."""
    s_ = np.asarray(s, dtype=np.complex128)
    out = np.zeros((len(s_), 2, 2), dtype=np.complex128)
    out[:, 0, 0] = entries[0](s_)
    out[:, 1, 1] = entries[1](s_)
    return out


def eval_matrix(entries: tuple[tuple[TF, TF], tuple[TF, TF]], s: CArray) -> CArray:
    """2x2 transfer matrix at ``s`` (k,), shape (k, 2, 2)."""
    s_ = np.asarray(s, dtype=np.complex128)
    out = np.zeros((len(s_), 2, 2), dtype=np.complex128)
    for i in range(2):
        for j in range(2):
            out[:, i, j] = entries[i][j](s_)
    return out


# ----------------------------------------------------------------------------------------
# The design
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Design:
    """Every derived quantity and transfer function of the paper's Section 4 (SI units).

    Diagonal transfer matrices (Hm, J, H_YR, K, C1, C2) are stored as their two diagonal
    entries ``(force channel a, position channel b)``; ``Cn`` as a full 2x2 nested tuple
    ``((Cn11, Cn12), (Cn21, Cn22))`` with rows (u_a, u_b) and columns (F, x) errors.

    Attributes
    ----------
    rig : Rig
        The rig the design was computed from.
    eta : float
        kappa R T_atm / V0 [Pa/kg], Eq. (11).
    K_E : float
        Pneumatic stiffness kappa (A1^2 P10 + A2^2 P20) / V0 [N/m], Eq. (11).
    leak : float
        eta k_p0 [rad/s]: the plant's leak pole is at -leak (NOTES.md, trap 3).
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

    rig: Rig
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

    def derived(self) -> dict[str, Any]:
        """eta, K_E, beta, alpha, h, g as plain floats/lists (JSON ready, SI)."""
        return {
            "eta": self.eta,
            "K_E": self.K_E,
            "beta": self.beta,
            "alpha": self.alpha,
            "h": [float(v) for v in self.h],
            "g": [float(v) for v in self.g],
        }


def design(rig: Rig) -> Design:
    """Compute the paper's design from ``rig.paper`` and ``rig.design``.

    Parameters
    ----------
    rig : Rig

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        A derived quantity is not finite, or the closed loop of H (Eq. 11) with the
        non-interacting or the proposed controller is not internally stable.

    Notes
    -----
    With g = eta (A1 + A2), e = eta k_p0, c = alpha^(1/3), c3 = (3 alpha)^(1/3),
    q(s) = s^2 + 3 c s + 3 c^2 and q3(s) = s^2 + 3 c3 s + 3 c3^2::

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

    Cn follows from H^-1 = [[(s+e)/(2 g k_qa), -s N/(2 g k_qa)], [(s+e)/(2 g k_qb),
    s N/(2 g k_qb)]] and Hm (I - Hm)^-1 = diag(beta/s, alpha/(s q)); the plant's pole at
    s = 0 (NOTES.md, trap 1) cancels against the s of s N, so every entry is proper.

    References
    ----------
    Paper, Eqs. (11), (17), (18), (25)-(31).
    """
    p: PaperParams = rig.paper
    dp = rig.design
    gain = p.eta * (p.A1 + p.A2)
    e = p.eta * p.k_p0
    beta = dp.K_PF * gain * p.k_qa
    alpha = dp.K_PX * gain * p.k_qb
    c = alpha ** (1.0 / 3.0)
    c3 = (3.0 * alpha) ** (1.0 / 3.0)
    w = dp.omega_f
    for label, val in (("eta", p.eta), ("K_E", p.K_E), ("beta", beta), ("alpha", alpha)):
        if not (math.isfinite(val) and val > 0):
            raise DesignError(f"derived {label} = {val!r} must be finite and > 0")

    wf2 = _pmul([1.0, w], [1.0, w])  # (s + w)^2
    cube = _pmul([1.0, c], [1.0, c], [1.0, c])  # (s + c)^3
    cube3 = _pmul([1.0, c3], [1.0, c3], [1.0, c3])  # (s + c3)^3
    q = np.array([1.0, 3.0 * c, 3.0 * c * c])
    sq3 = np.array([1.0, 3.0 * c3, 3.0 * c3 * c3, 0.0])  # (s+c3)^3 - 3 alpha, exact integrator
    den_a = _pmul([1.0, beta], wf2)
    den_b = _pmul(cube, wf2)
    h = den_a[1:].copy()
    g = den_b[1:].copy()
    hlow, glow = den_a[1:], den_b[3:]
    Nc = np.array([p.M, e * p.M + p.B, e * p.B + 2.0 * p.K_E])
    ratio = p.k_qa / p.k_qb

    Hm = (_tf([beta], [1.0, beta]), _tf([alpha], cube))
    J = (_tf([3.0 * beta], [1.0, 3.0 * beta]), _tf([3.0 * alpha], cube3))
    C_f = _tf([w * w], wf2)
    H_YR = (_tf(hlow, den_a), _tf(glow, den_b))
    K = (_tf(hlow, beta * wf2), _tf(glow, alpha * wf2))
    ka = 0.5 * dp.K_PF
    kb = 0.5 * dp.K_PX
    Cn = (
        (_tf(ka * np.array([1.0, e]), [1.0, 0.0]), _tf(-kb / ratio * Nc, q)),
        (_tf(ka * ratio * np.array([1.0, e]), [1.0, 0.0]), _tf(kb * Nc, q)),
    )
    C1 = (
        _tf(_pmul(hlow, [1.0, 3.0 * beta]), _pmul(beta * wf2, [1.0, 0.0])),
        _tf(_pmul(glow, cube3), _pmul(alpha * wf2, sq3)),
    )
    C2 = (_tf([3.0, 3.0 * beta], [1.0, 0.0]), _tf(3.0 * cube, sq3))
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
    for name in ("noninteracting", "proposed"):
        loop = _closed_loop(d, name)
        _require_continuous_stable(loop, name)
    return d


# ----------------------------------------------------------------------------------------
# State-space building blocks
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _SS:
    A: Array
    B: Array
    C: Array
    D: Array

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    def eval(self, s: CArray) -> CArray:
        s_ = np.asarray(s, dtype=np.complex128)
        out = np.empty((len(s_), self.C.shape[0], self.B.shape[1]), dtype=np.complex128)
        eye = np.eye(self.n)
        for k, sk in enumerate(s_):
            out[k] = self.D
            if self.n:
                out[k] += self.C @ np.linalg.solve(sk * eye - self.A, self.B)
        return out


def _static(D: Array) -> _SS:
    D = np.atleast_2d(np.asarray(D, dtype=np.float64))
    p, m = D.shape
    return _SS(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), D)


def _root_scale(den: Array) -> float:
    r = np.abs(np.roots(den))
    r = r[r > 0]
    return float(np.exp(np.mean(np.log(r)))) if r.size else 1.0


def _miso(nums: Sequence[Array], den: Array) -> _SS:
    """Observer canonical form of ``y = sum_i nums[i]/den u_i`` (proper), frequency scaled.

    With den = s^n + a_{n-1} s^{n-1} + ... + a_0 and each numerator split as
    ``nums[i] = D_i den + b_i(s)``, the observer form is
    ``A = [[-a_{n-1}, 1, 0, ...], [-a_{n-2}, 0, 1, ...], ..., [-a_0, 0, ..., 0]]``,
    ``B[:, i] = b_i``, ``C = [1, 0, ..., 0]``; the states are then scaled by
    ``w0^-(k)`` (w0 the geometric mean of the nonzero pole magnitudes) so that every entry
    of A is of order w0. Observable by construction; controllable iff the numerators and
    the denominator have no common root (checked by :func:`_pbh_minimal`).
    """
    den = _trim(den)
    lead = den[0]
    den = den / lead
    n = len(den) - 1
    m = len(nums)
    B = np.zeros((n, m))
    D = np.zeros((1, m))
    for i, num in enumerate(nums):
        num = _trim(np.asarray(num, dtype=np.float64)) / lead
        if len(num) > n + 1:
            raise DesignError("improper transfer function cannot be realized")
        num = np.concatenate([np.zeros(n + 1 - len(num)), num])
        D[0, i] = num[0]
        B[:, i] = num[1:] - num[0] * den[1:]
    if n == 0:
        return _static(D)
    A = np.zeros((n, n))
    A[:, 0] = -den[1:]
    A[: n - 1, 1:] = np.eye(n - 1)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    w0 = _root_scale(den)
    t = w0 ** np.arange(n, dtype=np.float64)  # x = T z, T = diag(t)
    A = A * t[None, :] / t[:, None]
    B = B / t[:, None]
    C = C * t[None, :]
    return _SS(A, B, C, D)


def _series(G1: _SS, G2: _SS) -> _SS:
    """``y = G2 (G1 u)``."""
    n1, n2 = G1.n, G2.n
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = G1.A
    A[n1:, :n1] = G2.B @ G1.C
    A[n1:, n1:] = G2.A
    B = np.vstack([G1.B, G2.B @ G1.D])
    C = np.hstack([G2.D @ G1.C, G2.C])
    D = G2.D @ G1.D
    return _SS(A, B, C, D)


def _blockdiag(G1: _SS, G2: _SS) -> _SS:
    n1, n2 = G1.n, G2.n
    p1, m1 = G1.D.shape
    p2, m2 = G2.D.shape
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = G1.A
    A[n1:, n1:] = G2.A
    B = np.zeros((n1 + n2, m1 + m2))
    B[:n1, :m1] = G1.B
    B[n1:, m1:] = G2.B
    C = np.zeros((p1 + p2, n1 + n2))
    C[:p1, :n1] = G1.C
    C[p1:, n1:] = G2.C
    D = np.zeros((p1 + p2, m1 + m2))
    D[:p1, :m1] = G1.D
    D[p1:, m1:] = G2.D
    return _SS(A, B, C, D)


def _channel_scalar(d: Design, ch: int, name: str, with_d: bool) -> _SS:
    """One channel's map (r_i, y_i[, d_i]) -> scalar Cn-stage output (before the output mix).

    Force channel (ch = 0) and position channel (ch = 1) of the controller ``name``:

    * 'p': ``e = r - y`` and the gain K_PF or K_PX (order 0);
    * 'noninteracting': ``e = r - y`` into ``(K_PF/2)(s+e)/s`` or ``(K_PX/2) N/q`` (order 1, 2);
    * 'proposed': the prefilter K_i (order 2), then the shared-denominator pair
      ``e = (I-J_i)^-1 K_i r - ((I-J_i)^-1 J_i Hm_i^-1 + 1) y`` = ``C1_i r - (C2_i + 1) y``
      (order 1 or 3: one (I-J_i)^-1 per channel, NOTES.md trap 2), then the Cn stage.

    ``with_d`` adds an input d_i summed into the Cn stage's input (``v + d - y``), the
    disturbance of Eq. (21) at the input of H0.
    """
    if name == "p":
        gain = d.K_PF if ch == 0 else d.K_PX
        return _static(np.array([[gain, -gain] + ([gain] if with_d else [])]))
    if ch == 0:
        cn = _miso([0.5 * d.K_PF * np.array([1.0, d.leak])], np.array([1.0, 0.0]))
    else:
        cn = _miso([0.5 * d.K_PX * d.N], d.Cn[1][1].den)
    if name == "noninteracting":
        err = _static(np.array([[1.0, -1.0] + ([1.0] if with_d else [])]))
        return _series(err, cn)
    # proposed
    if ch == 0:
        beta = d.beta
        Wden = np.array([1.0, 0.0])
        W_r = np.array([1.0, 3.0 * beta])  # (I - J_a)^-1 numerator
        W_y = -np.array([4.0, 3.0 * beta])  # -(C2_a + 1) numerator: -(3(s+beta) + s)
    else:
        Wden = d.C2[1].den  # s q3(s)
        W_r = _pmul([1.0, d.c3], [1.0, d.c3], [1.0, d.c3])
        W_y = -_padd(d.C2[1].num, Wden)
    Kst = _miso([d.K[ch].num], d.K[ch].den)
    pre = _blockdiag(Kst, _static(np.eye(2 if with_d else 1)))
    E = _miso([W_r, W_y], Wden)
    if with_d:
        E = _SS(E.A, np.hstack([E.B, np.zeros((E.n, 1))]), E.C, np.hstack([E.D, [[1.0]]]))
    return _series(_series(pre, E), cn)


def _assemble(d: Design, name: str, with_d: bool = False) -> _SS:
    """Whole controller from w = (F_ref, x_ref, F, x)[, d_a, d_b] (deviations) to u."""
    if name not in CONTROLLERS:
        raise DesignError(f"unknown controller {name!r}: allowed {', '.join(CONTROLLERS)}")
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
    return _balance(_SS(A, B, C, D), _input_scale(d, m))


def _input_scale(d: Design, m: int) -> Array:
    """Volt-equivalent size of each controller input: 1/K_PF [N], 1/K_PX [m]."""
    return np.resize(np.array([1.0 / d.K_PF, 1.0 / d.K_PX]), m)


def _balance(G: _SS, in_scale: Array, sweeps: int = 50) -> _SS:
    """Diagonal state scaling (powers of 2) that balances rows and columns (Osborne).

    Row i of ``[A, B diag(in_scale)]`` and column i of ``[A; C]`` (diagonal of A left
    out) are brought to equal 2-norms, the inputs being measured in ``in_scale`` units
    (volt-equivalent: 1/K_PF N, 1/K_PX m). The transfer function is unchanged exactly:
    scaling by powers of 2 is exact in floating point.
    """
    n = G.n
    if n == 0:
        return G
    A, B, C = G.A.copy(), G.B.copy(), G.C.copy()
    Bw = B * in_scale[None, :]
    for _ in range(sweeps):
        changed = False
        for i in range(n):
            r = math.hypot(float(np.linalg.norm(np.delete(A[i], i))), float(np.linalg.norm(Bw[i])))
            c = math.hypot(
                float(np.linalg.norm(np.delete(A[:, i], i))), float(np.linalg.norm(C[:, i]))
            )
            if r == 0.0 or c == 0.0:
                continue
            f = 2.0 ** round(0.5 * math.log2(r / c))
            if f != 1.0:
                changed = True
                A[i, :] /= f
                A[:, i] *= f
                B[i, :] /= f
                Bw[i, :] /= f
                C[:, i] *= f
        if not changed:
            break
    return _SS(A, B, C, G.D.copy())


def _pbh_minimal(G: _SS, rtol: float = 1e-9) -> tuple[bool, float]:
    """PBH test: rank [A - lam I, B] = rank [A - lam I; C] = n at every eigenvalue lam.

    Returns (minimal, worst ratio sigma_min / sigma_max over all tests).
    """
    n = G.n
    if n == 0:
        return True, 1.0
    worst = np.inf
    eye = np.eye(n)
    a = float(np.linalg.norm(G.A, 2)) or 1.0
    # Scale each input column and output row to the norm of A: the test then does not
    # depend on the units of w (N next to m) or u.
    Bs = G.B * (a / np.maximum(np.linalg.norm(G.B, axis=0), np.finfo(float).tiny))[None, :]
    Cs = G.C * (a / np.maximum(np.linalg.norm(G.C, axis=1), np.finfo(float).tiny))[:, None]
    for lam in np.linalg.eigvals(G.A):
        for M in (np.hstack([G.A - lam * eye, Bs]), np.vstack([G.A - lam * eye, Cs])):
            sv = np.linalg.svd(M, compute_uv=False)
            worst = min(worst, float(sv[n - 1] / sv[0]))
    return bool(worst > rtol), float(worst)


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
        return _SS(self.A, self.B, self.C, self.D).eval(s)


def realize(rig_or_design: Rig | Design, name: str) -> Realization:
    """Minimal continuous-time realization of controller ``name``.

    Parameters
    ----------
    rig_or_design : Rig or Design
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
    d = rig_or_design if isinstance(rig_or_design, Design) else design(rig_or_design)
    G = _assemble(d, name)
    return Realization(name, G.A, G.B, G.C, G.D)


def realization_report(rig_or_design: Rig | Design, name: str) -> dict[str, Any]:
    """Order and minimality (PBH rank test) of :func:`realize`'s result.

    Returns
    -------
    dict
        ``order``, ``minimal`` (bool), ``pbh_margin`` (smallest sigma_min/sigma_max of the
        PBH matrices; > 1e-9 means minimal), ``poles`` (list of [re, im]).
    """
    r = realize(rig_or_design, name)
    ok, margin = _pbh_minimal(_SS(r.A, r.B, r.C, r.D))
    poles = np.sort_complex(np.linalg.eigvals(r.A)) if r.order else np.zeros(0, complex)
    return {
        "order": r.order,
        "minimal": ok,
        "pbh_margin": margin,
        "poles": [[float(z.real), float(z.imag)] for z in poles],
    }


def continuous_controller(rig: Rig, name: str) -> control.StateSpace:
    """The continuous-time controller ``name`` as a python-control StateSpace.

    Inputs are named ``F_ref, x_ref, F, x`` (deviations from (F0, x0), SI), outputs
    ``u_a, u_b`` [V]. See :func:`realize`.
    """
    import control

    r = realize(rig, name)
    return control.ss(r.A, r.B, r.C, r.D, inputs=list(INPUTS), outputs=list(OUTPUTS), name=name)


def _discretize(G: _SS, Ts: float, method: str) -> _SS:
    """Tustin (bilinear, no prewarping) or zero-order-hold sampling of ``G``."""
    if method not in METHODS:
        raise DesignError(f"unknown discretization method {method!r}: allowed {', '.join(METHODS)}")
    if G.n == 0:
        return G
    from scipy.signal import cont2discrete

    Ad, Bd, Cd, Dd, _ = cont2discrete(
        (G.A, G.B, G.C, G.D), Ts, method="bilinear" if method == "tustin" else "zoh"
    )
    return _SS(np.asarray(Ad), np.asarray(Bd), np.asarray(Cd), np.asarray(Dd))


def build_controller(
    rig: Rig,
    name: str,
    *,
    method: str = "tustin",
    anti_windup: bool = False,
    check: bool = True,
) -> StateSpaceController:
    """The sampled controller ``name`` ready to step, at ``rig.timing.Ts``.

    Parameters
    ----------
    rig : Rig
    name : {'p', 'noninteracting', 'proposed'}
    method : {'tustin', 'zoh'}
        Tustin (bilinear, default) or zero-order hold on the controller's input.
    anti_windup : bool
        Observer-form anti-windup (:mod:`pneutrack.discrete`); an addition to the paper
        (NOTES.md, trap 5).
    check : bool
        Run :func:`closed_loop_check` first (default) and refuse a design that fails it.

    Returns
    -------
    StateSpaceController
        With ``u_max = rig.valve.u_max``.

    Raises
    ------
    DesignError
        Unknown name or method; the continuous or sampled closed loop is not stable.
    """
    if name not in CONTROLLERS:
        raise DesignError(f"unknown controller {name!r}: allowed {', '.join(CONTROLLERS)}")
    if method not in METHODS:
        raise DesignError(f"unknown discretization method {method!r}: allowed {', '.join(METHODS)}")
    d = design(rig)
    if check:
        closed_loop_check(d, name, method=method)
    G = _assemble(d, name)
    Gd = _discretize(G, rig.timing.Ts, method)
    return StateSpaceController(
        name=name,
        A=Gd.A,
        B=Gd.B,
        C=Gd.C,
        D=Gd.D,
        Ts=rig.timing.Ts,
        u_max=rig.valve.u_max,
        anti_windup=anti_windup,
        method=method if G.n else "static",
    )


# ----------------------------------------------------------------------------------------
# Plant and closed loops
# ----------------------------------------------------------------------------------------


def plant_ss(p: PaperParams) -> tuple[Array, Array, Array]:
    """Minimal (order 4) state-space realization of H(s), Eq. (11).

    States ``(F - F0, x - x0, dx/dt, d2x/dt2)`` [N, m, m/s, m/s^2], inputs (u_a, u_b) [V],
    outputs (F - F0, x - x0); D = 0::

        dF/dt   = -e F + g (k_qa u_a + k_qb u_b)
        M x''' + (e M + B) x'' + (e B + 2 K_E) x' = g (k_qb u_b - k_qa u_a)

    with g = eta (A1 + A2), e = eta k_p0. The x channel has its pole at s = 0
    (NOTES.md, trap 1).

    Returns
    -------
    A (4, 4), B (4, 2), C (2, 4)
    """
    g = p.eta * (p.A1 + p.A2)
    e = p.eta * p.k_p0
    a1 = e * p.M + p.B
    a0 = e * p.B + 2.0 * p.K_E
    A = np.zeros((4, 4))
    A[0, 0] = -e
    A[1, 2] = 1.0
    A[2, 3] = 1.0
    A[3, 2] = -a0 / p.M
    A[3, 3] = -a1 / p.M
    B = np.zeros((4, 2))
    B[0] = [g * p.k_qa, g * p.k_qb]
    B[3] = [-g * p.k_qa / p.M, g * p.k_qb / p.M]
    C = np.zeros((2, 4))
    C[0, 0] = 1.0
    C[1, 1] = 1.0
    return A, B, C


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """Interconnection of the plant (Eq. 11) and a controller, continuous or sampled.

    States: plant (first ``n_plant``, see :func:`plant_ss`), then controller
    (and, sampled with delay, the delayed commands). Inputs ``inputs``, outputs
    ``outputs`` (F, x deviations, then u_a, u_b).

    Attributes
    ----------
    A, B, C, D : ndarray
    Ts : float
        0 for continuous time.
    """

    name: str
    A: Array
    B: Array
    C: Array
    D: Array
    Ts: float
    n_plant: int
    n_controller: int
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    @property
    def poles(self) -> CArray:
        """Eigenvalues of A (rad/s, or z for sampled loops)."""
        return np.asarray(np.linalg.eigvals(self.A), dtype=np.complex128)

    def eval(self, s: CArray) -> CArray:
        """Frequency response at ``s`` (or at z for sampled loops), shape (k, p, m)."""
        return _SS(self.A, self.B, self.C, self.D).eval(s)

    def step(self, n_samples: int, Ts: float | None = None) -> Array:
        """Response to unit steps on each input, (n_samples, n_outputs, n_inputs).

        Sampled loops step their own recursion; continuous loops are sampled exactly
        (zero-order hold of a step is exact) at ``Ts``.
        """
        if self.Ts > 0:
            Ad, Bd = self.A, self.B
        else:
            if Ts is None:
                raise DesignError("a continuous closed loop needs Ts to compute a step response")
            G = _discretize(_SS(self.A, self.B, self.C, self.D), Ts, "zoh")
            Ad, Bd = G.A, G.B
        n, m = Bd.shape
        out = np.empty((n_samples, self.C.shape[0], m))
        X = np.zeros((n, m))
        for k in range(n_samples):
            out[k] = self.C @ X + self.D
            X = Ad @ X + Bd
        return out


def _closed_loop(d: Design, name: str, with_d: bool = False) -> ClosedLoop:
    Ap, Bp, Cp = plant_ss(d.rig.paper)
    G = _assemble(d, name, with_d)
    np_, nc = Ap.shape[0], G.n
    m = 4 if with_d else 2
    # u = Cc xc + Dr r + Dy y (+ Dd dd), y = Cp xp
    Dr, Dy = G.D[:, 0:2], G.D[:, 2:4]
    Br, By = G.B[:, 0:2], G.B[:, 2:4]
    A = np.block([[Ap + Bp @ Dy @ Cp, Bp @ G.C], [By @ Cp, G.A]])
    Bin = np.hstack([Dr, G.D[:, 4:6]]) if with_d else Dr
    Bc = np.hstack([Br, G.B[:, 4:6]]) if with_d else Br
    B = np.vstack([Bp @ Bin, Bc])
    C = np.vstack([np.hstack([Cp, np.zeros((2, nc))]), np.hstack([Dy @ Cp, G.C])])
    D = np.vstack([np.zeros((2, m)), Bin])
    ins = ("F_ref", "x_ref") + (("d_a", "d_b") if with_d else ())
    return ClosedLoop(name, A, B, C, D, 0.0, np_, nc, ins, ("F", "x", "u_a", "u_b"))


def closed_loop(rig_or_design: Rig | Design, name: str, *, disturbance: bool = False) -> ClosedLoop:
    """Continuous closed loop of H (Eq. 11, :func:`plant_ss`) with controller ``name``.

    Parameters
    ----------
    rig_or_design : Rig or Design
    name : {'p', 'noninteracting', 'proposed'}
    disturbance : bool
        Add inputs (d_a, d_b) summed into the Cn stage's input, ``u = Cn (v + d - y)``:
        the disturbance d of Fig. 4 at the input of H0. Nominally
        ``Y/d = H0 (I - J)`` for 'proposed' (Eq. 21) and ``Hm`` for 'noninteracting'.

    Returns
    -------
    ClosedLoop
        Inputs (F_ref, x_ref[, d_a, d_b]), outputs (F, x, u_a, u_b) as deviations;
        nominally ``Y/R = Hm`` ('noninteracting', Eq. 19) or ``H_YR`` ('proposed', Eq. 25).
    """
    d = rig_or_design if isinstance(rig_or_design, Design) else design(rig_or_design)
    if name not in CONTROLLERS:
        raise DesignError(f"unknown controller {name!r}: allowed {', '.join(CONTROLLERS)}")
    return _closed_loop(d, name, disturbance)


def sampled_closed_loop(
    rig_or_design: Rig | Design,
    name: str,
    *,
    method: str = "tustin",
    delay_samples: int | None = None,
) -> ClosedLoop:
    """Sampled loop: ZOH plant (Eq. 11) at Ts with the discrete controller, no saturation.

    ``u_k`` is computed from ``y_k`` and applied over ``[k Ts, (k+1) Ts)``, or
    ``delay_samples`` (default ``rig.timing.delay_samples``) samples later.

    Returns
    -------
    ClosedLoop
        With ``Ts > 0``; poles are z-plane eigenvalues.
    """
    d = rig_or_design if isinstance(rig_or_design, Design) else design(rig_or_design)
    if name not in CONTROLLERS:
        raise DesignError(f"unknown controller {name!r}: allowed {', '.join(CONTROLLERS)}")
    Ts = d.rig.timing.Ts
    nd = d.rig.timing.delay_samples if delay_samples is None else int(delay_samples)
    Ap, Bp, Cp = plant_ss(d.rig.paper)
    P = _discretize(_SS(Ap, Bp, Cp, np.zeros((2, 2))), Ts, "zoh")
    G = _discretize(_assemble(d, name), Ts, method)
    np_, nc = P.n, G.n
    Dr, Dy = G.D[:, 0:2], G.D[:, 2:4]
    Br, By = G.B[:, 0:2], G.B[:, 2:4]
    nt = np_ + nc + 2 * nd
    A = np.zeros((nt, nt))
    B = np.zeros((nt, 2))
    # controller
    A[np_ : np_ + nc, :np_] = By @ P.C
    A[np_ : np_ + nc, np_ : np_ + nc] = G.A
    B[np_ : np_ + nc] = Br
    Cu = np.hstack([Dy @ P.C, G.C, np.zeros((2, 2 * nd))])  # commanded u_k = Cu X + Dr r
    A[:np_, :np_] = P.A
    if nd == 0:
        A[:np_] += P.B @ Cu
        B[:np_] += P.B @ Dr
    else:  # delay line z_1..z_nd, the plant reads the oldest
        o = np_ + nc
        A[o : o + 2] = Cu
        B[o : o + 2] = Dr
        for k in range(1, nd):
            A[o + 2 * k : o + 2 * k + 2, o + 2 * (k - 1) : o + 2 * k] = np.eye(2)
        A[:np_, o + 2 * (nd - 1) : o + 2 * nd] += P.B
    C = np.vstack([np.hstack([P.C, np.zeros((2, nt - np_))]), Cu])
    D = np.vstack([np.zeros((2, 2)), Dr])
    return ClosedLoop(name, A, B, C, D, Ts, np_, nc, ("F_ref", "x_ref"), ("F", "x", "u_a", "u_b"))


@dataclass(frozen=True)
class LoopCheck:
    """Result of :func:`closed_loop_check`.

    Attributes
    ----------
    name, method : str
    order_plant, order_controller : int
    max_real_pole : float
        Largest real part of the continuous interconnection's poles [rad/s] (< 0).
    spectral_radius : float
        Largest |z| of the sampled loop (< 1).
    step_mismatch : float
        Max over samples of |y_sampled - y_continuous| for reference steps worth 1 V of
        proportional command (F_ref = 1/K_PF N, x_ref = 1/K_PX m), each output divided by
        its largest continuous response to either step, over ``horizon``.
    horizon : float
        Length of the compared step responses [s].
    """

    name: str
    method: str
    order_plant: int
    order_controller: int
    max_real_pole: float
    spectral_radius: float
    step_mismatch: float
    horizon: float


def _require_continuous_stable(loop: ClosedLoop, name: str) -> float:
    poles = loop.poles
    worst = float(np.max(poles.real)) if poles.size else -np.inf
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    if not (np.all(np.isfinite(poles)) and worst < -1e-9 * scale):
        raise DesignError(
            f"controller {name!r}: closed loop with H(s) is not internally stable "
            f"(pole with real part {worst:.6g} rad/s)"
        )
    return worst


def closed_loop_check(
    rig_or_design: Rig | Design,
    name: str,
    *,
    method: str = "tustin",
    horizon: float = 1.0,
    step_tol: float = 0.2,
) -> LoopCheck:
    """Check the continuous and the sampled closed loop of controller ``name`` with H.

    1. Every pole of the continuous interconnection (4 plant states + controller states)
       has a negative real part (internal stability, NOTES.md trap 1).
    2. The sampled loop (ZOH plant at Ts, discrete controller by ``method``, the rig's
       computation delay) has every eigenvalue strictly inside the unit circle.
    3. Its responses to unit reference steps stay within ``step_tol`` (relative to each
       output's peak) of the continuous loop's at the sample instants over ``horizon``.

    Raises
    ------
    DesignError
        Any of the three fails, or ``name``/``method`` is unknown.

    References
    ----------
    Paper, Eqs. (19), (25); NOTES.md, traps 1 and 3.
    """
    d = rig_or_design if isinstance(rig_or_design, Design) else design(rig_or_design)
    if name not in CONTROLLERS:
        raise DesignError(f"unknown controller {name!r}: allowed {', '.join(CONTROLLERS)}")
    if method not in METHODS:
        raise DesignError(f"unknown discretization method {method!r}: allowed {', '.join(METHODS)}")
    cl = _closed_loop(d, name)
    worst = _require_continuous_stable(cl, name)
    sl = sampled_closed_loop(d, name, method=method)
    rho = float(np.max(np.abs(sl.poles)))
    if not rho < 1.0:
        raise DesignError(
            f"controller {name!r} sampled at Ts = {sl.Ts!r} s ({method}) gives an unstable loop "
            f"(spectral radius {rho:.6g} >= 1); reduce [timing] Ts or the design gains"
        )
    ns = max(2, int(round(horizon / sl.Ts)) + 1)
    amp = np.array([1.0 / d.K_PF, 1.0 / d.K_PX])  # steps worth 1 V of proportional command
    yc = cl.step(ns, sl.Ts)[:, :2, :] * amp[None, None, :]
    yd = sl.step(ns)[:, :2, :] * amp[None, None, :]
    mism = 0.0
    for i in range(2):
        peak = float(np.max(np.abs(yc[:, i, :])))
        mism = max(mism, float(np.max(np.abs(yd[:, i, :] - yc[:, i, :]))) / peak)
    if not mism <= step_tol:
        raise DesignError(
            f"controller {name!r} sampled at Ts = {sl.Ts!r} s ({method}) departs from the "
            f"continuous loop by {mism:.3g} of the step peak (> {step_tol}); reduce [timing] Ts"
        )
    return LoopCheck(name, method, cl.n_plant, cl.n_controller, worst, rho, mism, horizon)


# ----------------------------------------------------------------------------------------
# Export and description
# ----------------------------------------------------------------------------------------


def export_design(
    rig: Rig, name: str, method: str = "tustin", anti_windup: bool = False
) -> dict[str, Any]:
    """The controller ``name`` as a JSON-ready dict (SI units, deviations from (F0, x0)).

    Shape::

        {"controller", "inputs": ["F_ref", "x_ref", "F", "x"], "outputs": ["u_a", "u_b"],
         "continuous": {"A", "B", "C", "D"},
         "discrete": {"Ts", "method", "A", "B", "C", "D", "u_max", "anti_windup", "L"},
         "derived": {"eta", "K_E", "beta", "alpha", "h": [h2, h1, h0], "g": [g4, ..., g0]}}

    ``anti_windup`` does not change (A, B, C, D); the saturation ``u_max`` [V] and the
    anti-windup gain ``L`` (n, 2) of ``x+ = A x + B w + L (sat(u) - u)`` (zeros when off)
    complete the discrete controller beyond the required keys.

    Raises
    ------
    DesignError
        Unknown name or method, or the design fails :func:`closed_loop_check`.
    """
    d = design(rig)
    ctrl = build_controller(rig, name, method=method, anti_windup=anti_windup)
    r = realize(d, name)
    return {
        "controller": name,
        "inputs": list(INPUTS),
        "outputs": list(OUTPUTS),
        "continuous": {"A": r.A.tolist(), "B": r.B.tolist(), "C": r.C.tolist(), "D": r.D.tolist()},
        "discrete": {
            "Ts": ctrl.Ts,
            "method": method,
            "A": ctrl.A.tolist(),
            "B": ctrl.B.tolist(),
            "C": ctrl.C.tolist(),
            "D": ctrl.D.tolist(),
            "u_max": ctrl.u_max,
            "anti_windup": ctrl.anti_windup,
            "L": ctrl.L.tolist(),
        },
        "derived": d.derived(),
    }


def describe_design(rig: Rig, name: str = "proposed") -> str:
    """Human-readable summary: derived quantities and every transfer function of Section 4.

    For the CLI command ``pneutrack design``. SI units; s in rad/s.

    Raises
    ------
    DesignError
        Unknown name, or the design fails :func:`closed_loop_check`.
    """
    d = design(rig)
    chk = closed_loop_check(d, name)
    rep = realization_report(d, name)
    ch = ("a (force)", "b (position)")
    lines = [
        f"pneutrack design: controller {name!r}",
        "",
        "Derived quantities (SI)",
        f"  eta             = {d.eta:.6g} Pa/kg   (Eq. 11)",
        f"  K_E             = {d.K_E:.6g} N/m   (Eq. 11)",
        f"  eta k_p0        = {d.leak:.6g} rad/s   (leak pole of H, cancelled by Cn; NOTES trap 3)",
        f"  beta            = {d.beta:.6g} rad/s   (Eq. 28)",
        f"  alpha           = {d.alpha:.6g} rad^3/s^3   (Eq. 28)",
        f"  alpha^(1/3)     = {d.c:.6g} rad/s   (Eq. 28)",
        f"  (3 alpha)^(1/3) = {d.c3:.6g} rad/s   (Eq. 29)",
        f"  omega_f         = {d.omega_f:.6g} rad/s   (Eq. 31)",
        "  h = [h2, h1, h0]         = [" + ", ".join(f"{v:.6g}" for v in d.h) + "]",
        "  g = [g4, g3, g2, g1, g0] = [" + ", ".join(f"{v:.6g}" for v in d.g) + "]",
        "",
        "Transfer functions (channel a: F/u_a loop, channel b: x/u_b loop)",
    ]
    for label, pair, eq in (
        ("Hm", d.Hm, "17, 28"),
        ("J", d.J, "29"),
        ("H_YR", d.H_YR, "31"),
        ("K", d.K, "25"),
        ("C1", d.C1, "27"),
        ("C2", d.C2, "27"),
    ):
        for k in range(2):
            lines.append(f"  {label + '_' + ch[k]:<19s} = {pair[k]}   (Eq. {eq})")
    lines.append(f"  {'C_f':<19s} = {d.C_f}   (Eq. 31)")
    for i in range(2):
        for j in range(2):
            lines.append(f"  {f'Cn{i + 1}{j + 1}':<19s} = {d.Cn[i][j]}   (Eq. 18)")
    lines += [
        "",
        f"Realization: order {rep['order']} ({'minimal' if rep['minimal'] else 'NOT minimal'}, "
        f"PBH margin {rep['pbh_margin']:.3g})",
        f"Closed loop with H(s): {chk.order_plant} + {chk.order_controller} states, "
        f"slowest pole real part {chk.max_real_pole:.6g} rad/s",
        f"Sampled at Ts = {rig.timing.Ts:g} s (tustin): spectral radius {chk.spectral_radius:.9f}, "
        f"step mismatch {chk.step_mismatch:.3g} of peak",
    ]
    return "\n".join(lines)
