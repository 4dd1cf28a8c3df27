"""Linear time-invariant building blocks: rational functions, state space, sampling.

The algebra every controller and loop of the package is built from, with no knowledge of
the rig:

* :class:`TF`, a real SISO rational function (coefficients highest power first), and the
  polynomial helpers :func:`pmul`, :func:`padd`, :func:`trim`;
* :class:`SS`, a state-space container ``dx = A x + B u``, ``y = C x + D u`` with its
  frequency response, and the interconnections :func:`series` and :func:`blockdiag`;
* :func:`miso`, a frequency-scaled observer canonical form of a multi-input SISO map;
  :func:`balance`, an exact (powers of 2) diagonal state scaling; :func:`pbh_minimal`, a
  PBH rank test of minimality;
* :func:`discretize`, Tustin (bilinear, no prewarping) or zero-order-hold sampling;
* :class:`FrequencyResponse`, the data a frequency-response figure reads;
  :class:`LoopResponse`, the data of the loop and singular-value figures.

Only numpy: sampling uses :func:`expm` (Pade 13 with scaling and squaring), so nothing
here imports scipy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pneutrack._types import METHODS, Array, CArray
from pneutrack.codec import Record
from pneutrack.errors import DesignError

if TYPE_CHECKING:
    import control

__all__ = [
    "TF",
    "SS",
    "FrequencyResponse",
    "LoopResponse",
    "LinearErrors",
    "LinearSummary",
    "trim",
    "tf",
    "pmul",
    "padd",
    "eval_diag",
    "eval_matrix",
    "static",
    "miso",
    "series",
    "blockdiag",
    "balance",
    "pbh_minimal",
    "discretize",
    "expm",
    "forced_response",
    "step_response",
]


def trim(c: Array) -> Array:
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
        object.__setattr__(self, "num", trim(self.num))
        object.__setattr__(self, "den", trim(self.den))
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


def tf(num: Sequence[float] | Array, den: Sequence[float] | Array) -> TF:
    return TF(np.asarray(num, dtype=np.float64), np.asarray(den, dtype=np.float64))


def pmul(*ps: Sequence[float] | Array) -> Array:
    out: Array = np.ones(1)
    for p in ps:
        out = np.asarray(np.polymul(out, np.asarray(p, dtype=np.float64)), dtype=np.float64)
    return out


def padd(a: Array, b: Array) -> Array:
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
# State space
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SS:
    """State space ``dx = A x + B u``, ``y = C x + D u`` (continuous, or sampled in z).

    Attributes
    ----------
    A, B, C, D : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
    """

    A: Array
    B: Array
    C: Array
    D: Array

    @property
    def n(self) -> int:
        """Number of states."""
        return int(self.A.shape[0])

    def eval(self, s: CArray) -> CArray:
        """Frequency response ``D + C (s I - A)^-1 B`` at ``s`` (k,), shape (k, p, m)."""
        s_ = np.asarray(s, dtype=np.complex128)
        out = np.empty((len(s_), self.C.shape[0], self.B.shape[1]), dtype=np.complex128)
        eye = np.eye(self.n)
        for k, sk in enumerate(s_):
            out[k] = self.D
            if self.n:
                out[k] += self.C @ np.linalg.solve(sk * eye - self.A, self.B)
        return out


def static(D: Array) -> SS:
    D = np.atleast_2d(np.asarray(D, dtype=np.float64))
    p, m = D.shape
    return SS(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), D)


def _root_scale(den: Array) -> float:
    r = np.abs(np.roots(den))
    r = r[r > 0]
    return float(np.exp(np.mean(np.log(r)))) if r.size else 1.0


def miso(nums: Sequence[Array], den: Array) -> SS:
    """Observer canonical form of ``y = sum_i nums[i]/den u_i`` (proper), frequency scaled.

    With den = s^n + a_{n-1} s^{n-1} + ... + a_0 and each numerator split as
    ``nums[i] = D_i den + b_i(s)``, the observer form is
    ``A = [[-a_{n-1}, 1, 0, ...], [-a_{n-2}, 0, 1, ...], ..., [-a_0, 0, ..., 0]]``,
    ``B[:, i] = b_i``, ``C = [1, 0, ..., 0]``; the states are then scaled by
    ``w0^-(k)`` (w0 the geometric mean of the nonzero pole magnitudes) so that every entry
    of A is of order w0. Observable by construction; controllable iff the numerators and
    the denominator have no common root (checked by :func:`pbh_minimal`).
    """
    den = trim(den)
    lead = den[0]
    den = den / lead
    n = len(den) - 1
    m = len(nums)
    B = np.zeros((n, m))
    D = np.zeros((1, m))
    for i, num in enumerate(nums):
        num = trim(np.asarray(num, dtype=np.float64)) / lead
        if len(num) > n + 1:
            raise DesignError("improper transfer function cannot be realized")
        num = np.concatenate([np.zeros(n + 1 - len(num)), num])
        D[0, i] = num[0]
        B[:, i] = num[1:] - num[0] * den[1:]
    if n == 0:
        return static(D)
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
    return SS(A, B, C, D)


def series(G1: SS, G2: SS) -> SS:
    """``y = G2 (G1 u)``."""
    n1, n2 = G1.n, G2.n
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = G1.A
    A[n1:, :n1] = G2.B @ G1.C
    A[n1:, n1:] = G2.A
    B = np.vstack([G1.B, G2.B @ G1.D])
    C = np.hstack([G2.D @ G1.C, G2.C])
    D = G2.D @ G1.D
    return SS(A, B, C, D)


def blockdiag(G1: SS, G2: SS) -> SS:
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
    return SS(A, B, C, D)


def balance(G: SS, in_scale: Array, sweeps: int = 50) -> SS:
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

    def norm(v: Array) -> float:  # the 2-norm exactly as np.linalg.norm computes it
        return math.sqrt(float(v.dot(v)))

    for _ in range(sweeps):
        changed = False
        for i in range(n):
            off_row = np.concatenate((A[i, :i], A[i, i + 1 :]))
            off_col = np.concatenate((A[:i, i], A[i + 1 :, i]))
            r = math.hypot(norm(off_row), norm(Bw[i]))
            c = math.hypot(norm(off_col), norm(C[:, i]))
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
    return SS(A, B, C, G.D.copy())


def pbh_minimal(G: SS, rtol: float = 1e-9) -> tuple[bool, float]:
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


_PADE13 = (
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0,
)  # fmt: skip
_THETA13 = 5.371920351148152


def expm(A: Array) -> Array:
    """Matrix exponential by scaling and squaring with the [13/13] Pade approximant.

    ``A`` is scaled by ``2^-s`` so that ``||A||_1 <= theta_13 = 5.37``, where the [13/13]
    approximant ``r(A) = (V - U)^-1 (V + U)`` is accurate to unit round-off, then squared
    s times (Higham 2005, Algorithm 2.3, with the degree fixed at 13). For the small
    matrices of this package (a sampled plant or loop, n <= 30) this is what
    ``scipy.linalg.expm`` computes to round-off, without importing scipy (the tests
    compare the two).

    References
    ----------
    N. J. Higham, "The scaling and squaring method for the matrix exponential revisited",
    SIAM J. Matrix Anal. Appl. 26(4), 2005.
    """
    A = np.asarray(A, dtype=np.float64)
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    norm1 = float(np.max(np.sum(np.abs(A), axis=0)))
    s = max(0, int(math.ceil(math.log2(norm1 / _THETA13)))) if norm1 > 0 else 0
    A = A / 2.0**s
    b = _PADE13
    eye = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (
        A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye
    )
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    X = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        X = X @ X
    return np.asarray(X, dtype=np.float64)


def step_response(Ad: Array, Bd: Array, C: Array, D: Array, n_samples: int) -> Array:
    """Unit-step responses of the sampled system, shape (n_samples, outputs, inputs).

    ``y_k = C x_k + D``, ``x_{k+1} = Ad x_k + Bd``, ``x_0 = 0``, one unit step per input
    column. Computed in blocks of 32 samples with the powers ``Ad^j`` and the partial sums
    ``sum_{i<j} Ad^i Bd`` of the block, so the recursion runs once per block instead of
    once per sample; it equals the sample-by-sample recursion to round-off.
    """
    n, m = Bd.shape
    blk = max(1, min(32, n_samples))
    P = np.empty((blk, n, n))
    S = np.empty((blk, n, m))
    P[0] = np.eye(n)
    S[0] = 0.0
    for j in range(1, blk):
        P[j] = Ad @ P[j - 1]
        S[j] = Ad @ S[j - 1] + Bd
    out = np.empty((n_samples, C.shape[0], m))
    X = np.zeros((n, m))
    for start in range(0, n_samples, blk):
        nb = min(blk, n_samples - start)
        Xs = P[:nb] @ X + S[:nb]
        out[start : start + nb] = C @ Xs + D
        X = Ad @ Xs[nb - 1] + Bd
    return out


def forced_response(Ad: Array, Bd: Array, C: Array, D: Array, u: Array) -> Array:
    """Response of the sampled system from rest to the input sequence ``u`` (n, inputs):
    ``y_k = C x_k + D u_k``, ``x_{k+1} = Ad x_k + Bd u_k``, ``x_0 = 0``; shape (n, outputs)."""
    X = np.zeros((len(u), Ad.shape[0]))
    Bu = u @ Bd.T
    x = np.zeros(Ad.shape[0])
    for k in range(len(u)):
        X[k] = x
        x = Ad @ x + Bu[k]
    return np.asarray(X @ C.T + u @ D.T, dtype=np.float64)


def discretize(G: SS, Ts: float, method: str) -> SS:
    """Sample ``G`` at ``Ts``: Tustin (bilinear, no prewarping) or zero-order hold.

    Tustin, with ``M = I - (Ts/2) A``::

        Ad = M^-1 (I + (Ts/2) A),  Bd = M^-1 Ts B,  Cd = C M^-1,  Dd = D + (1/2) C Bd

    ZOH: ``[[Ad, Bd], [0, I]] = expm(Ts [[A, B], [0, 0]])``, ``Cd = C``, ``Dd = D``.
    These are the formulas of ``scipy.signal.cont2discrete`` (methods 'bilinear' and
    'zoh'), operation for operation; the tests compare the two.

    Raises
    ------
    DesignError
        ``method`` is not one of :data:`pneutrack._types.METHODS`.
    """
    if method not in METHODS:
        raise DesignError(f"unknown discretization method {method!r}: allowed {', '.join(METHODS)}")
    if G.n == 0:
        return G
    A, B, C, D = G.A, G.B, G.C, G.D
    n = A.shape[0]
    if method == "tustin":
        alpha = 0.5
        ima = np.eye(n) - alpha * Ts * A
        Ad = np.linalg.solve(ima, np.eye(n) + (1.0 - alpha) * Ts * A)
        Bd = np.linalg.solve(ima, Ts * B)
        Cd = np.linalg.solve(ima.T, C.T).T
        Dd = D + alpha * (C @ Bd)
        return SS(np.asarray(Ad), np.asarray(Bd), np.ascontiguousarray(Cd), np.asarray(Dd))
    m = B.shape[1]
    em = np.vstack([np.hstack([A, B]), np.zeros((m, n + m))])
    ms = expm(Ts * em)[:n, :]
    return SS(np.asarray(ms[:, :n]), np.asarray(ms[:, n:]), C.copy(), D.copy())


@dataclass(frozen=True)
class FrequencyResponse:
    """Controller and closed-loop frequency responses with the linear model H(s) (Eq. 11).

    Attributes
    ----------
    controller : str
    omega : ndarray (k,)
        Angular frequencies [rad/s].
    C : ndarray (k, 2, 4), complex
        Controller ``u / w`` with ``w = (F_ref, x_ref, F, x)`` deviations [V/N, V/m].
    T : ndarray (k, 2, 2), complex
        Closed loop ``Y / R`` with rows (F, x) and columns (F_ref, x_ref): diagonal
        dimensionless, ``T[1, 0]`` in m/N, ``T[0, 1]`` in N/m.
    """

    controller: str
    omega: Array
    C: CArray
    T: CArray


@dataclass(frozen=True)
class LoopResponse:
    """A feedback loop broken at the plant input, over frequency (``u = -K y``, ``y = P u``).

    Computed by :func:`pneutrack.robustness_curves.loop_response`; here, below the report,
    so that the figures read it without importing the analysis.

    Attributes
    ----------
    controller, plant : str
        The controller, and the plant it is closed with ('H' or 'rig').
    omega : ndarray (k,)
        Angular frequencies [rad/s].
    loop : ndarray (k, 2), complex
        Each channel's loop gain with the other loop closed, ``l_i = 1 / S_in,ii - 1``
        (what the loop-at-a-time disk margin at u_i sees).
    sigma_S, sigma_T : ndarray (k, 2)
        Largest and smallest singular values of ``S_in = (I + K P)^-1`` and of
        ``T_in = I - S_in``.
    """

    controller: str
    plant: str
    omega: Array
    loop: CArray
    sigma_S: Array
    sigma_T: Array


@dataclass(frozen=True)
class LinearErrors(Record):
    """RMS tracking errors of a scenario run on the paper's own linear model: the sampled loop
    of H(s) (Eq. 11) with the discrete controller, no saturation, no Coulomb friction, no
    noise (:func:`pneutrack.loops.sampled_closed_loop`). The baseline a claim about error
    ratios is read against: what the paper's model itself can reach.

    Attributes
    ----------
    rms_e_f, rms_e_x : float
        Over the whole run [N], [m].
    steady_rms_e_f, steady_rms_e_x : float or None
        Over the scenario's steady-state windows [N], [m]; None without windows.
    """

    rms_e_f: float
    rms_e_x: float
    steady_rms_e_f: float | None = None
    steady_rms_e_x: float | None = None


@dataclass(frozen=True)
class LinearSummary(Record):
    """Unit-step figures of a loop closed with the linear model H(s) (Eq. 11), SI.

    Computed by :func:`pneutrack.loops.linear_summary`; here, below the report, so that the
    report can read it back from a summary file.

    Attributes
    ----------
    overshoot_F_pct, overshoot_x_pct : float
        Overshoot of the unit step response of each channel [%].
    x_per_F : float
        Largest |x| response to a unit F_ref step [m/N] (interaction).
    F_per_x : float
        Largest |F| response to a unit x_ref step [N/m] (interaction).
    u_a_per_N, u_b_per_m : float
        Largest commanded valve voltage per unit step on the same channel's reference,
        unsaturated [V/N], [V/m]. Above ``u_max`` the valves saturate.
    u_a_per_m, u_b_per_N : float
        Largest commanded valve voltage per unit step on the *other* channel's reference
        (the cross terms) [V/m], [V/N].
    pair_F, pair_x : float or None
        A pair of simultaneous steps (the paper's Figs. 7-8: 500 N and 0.05 m) [N], [m].
    u_a_pair, u_b_pair : float or None
        Largest commanded valve voltage for that pair, both references stepping at once,
        unsaturated [V]: the responses to each step summed over time, not their peaks
        (which come at different instants).
    """

    overshoot_F_pct: float
    overshoot_x_pct: float
    x_per_F: float
    F_per_x: float
    u_a_per_N: float
    u_b_per_m: float
    u_a_per_m: float
    u_b_per_N: float
    pair_F: float | None = None
    pair_x: float | None = None
    u_a_pair: float | None = None
    u_b_pair: float | None = None
