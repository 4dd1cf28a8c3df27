"""Robustness of a feedback loop: disk margins, sensitivity peaks, poles, decoupling.

:func:`robustness` analyses one of the paper's controllers (a :class:`~pneutrack.design.Design`
and a name) on a plant: ``'H'``, the paper's H(s) of Eq. (11) (:func:`pneutrack.linear.plant_ss`),
or ``'rig'``, the numerical linearization of the virtual rig at its operating point
(:func:`pneutrack.linear.linearize` of ``make_plant(rig, 'rig')``). :func:`loop_margins` and
:func:`closed_loop_poles` take any plant and feedback pair, so a loop whose margins are known
in closed form checks them.

Sign convention
---------------
The controllers add their feedback, ``u = C_r r + C_y y`` with ``C_y = du/dy`` (the P
controller has ``C_y = -diag(K_PF, K_PX)``); margins are defined for negative feedback,
``u = -K y``. So, with ``y = P u``::

    K = -C_y
    L_in  = K P   (loop broken at the plant input u),    S_in  = (I + L_in)^-1,  T_in  = I - S_in
    L_out = P K   (loop broken at the plant output y),   S_out = (I + L_out)^-1, T_out = I - S_out

Disk margins (skew 0, the balanced disk)
----------------------------------------
Channel i of the broken point is multiplied by ``f_i = (1 + d_i/2) / (1 - d_i/2)`` with
complex ``|d_i| < alpha``: every gain in ``[(2 - alpha)/(2 + alpha), (2 + alpha)/(2 - alpha)]``
and every phase in ``+-2 arctan(alpha/2)``, and their combinations inside the disk. With
``Phi = diag(f_i) = (I - Delta/2)^-1 (I + Delta/2)``, ``Delta = diag(d_i)``::

    I + Phi L = (I - Delta/2)^-1 (I - Delta (S - I/2)) (I + L)

so a loop that is stable without Phi stays stable for every such Phi if and only if

    alpha < 1 / sup_w mu(S(jw) - I/2)      (simultaneous: Delta = diag(d_1, d_2), complex)
    alpha < 1 / sup_w |S_ii(jw) - 1/2|     (loop at a time: only d_i; S_ii = 1/(1 + l_i),
                                            l_i the loop of channel i with the others closed)

For two complex scalar blocks mu equals its D-scaled upper bound ``inf_d sigma(diag(d, 1) M
diag(1/d, 1))``, which for ``M = [[a, b], [c, e]]`` has a closed form (the optimal scaling
``d^2 = |c|/|b|`` minimizes the squared Frobenius norm N, and ``sigma_max^2 = (N + sqrt(N^2
- 4 |det M|^2))/2`` grows with it at fixed ``|det M|``)::

    mu(M) = sqrt((N + sqrt(N^2 - 4 |det M|^2)) / 2),   N = |a|^2 + |e|^2 + 2 |b| |c|

so no mu solver is needed (these are the numbers ``control.disk_margins`` gives with
``skew=0``; tests check it). An unstable loop has margin 0 (and no step peaks). mu and the
diagonal entries are unchanged by a diagonal scaling of the channels, so the margins do not
depend on units.

Sensitivity peaks
-----------------
``sup_w sigma_max`` of S and T at both points. At the input both channels are volts; at the
output (F in N, x in m) the channels are scaled to volt-equivalents of proportional command,
``S_out -> W S_out W^-1`` with ``W = diag(K_PF, K_PX)`` (``output_scale``).

Each supremum is searched on a log grid (40 points per decade over at least 1e-3..1e5 rad/s,
plus the closed-loop pole frequencies), and its three largest local maxima are refined by
zooming (11 points between the neighbours, 5 times, the bracket shrinking 5 times each:
to about 2e-5 decades).

Decoupling sensitivity
----------------------
The controller stays designed on the nominal k_qa, k_qb; the plant's input channel j is
scaled, ``P -> P diag(1 + e_a, 1 + e_b)``. For H(s) this is exactly a change of the valve
flow gains of Eq. (11) (column j of H is proportional to k_qj); on the rig's linearization it
scales valve j's command. Since ``Cn = H^-1 Hm (I - Hm)^-1`` (Eq. 18), ``H diag(1+e) Cn`` is
diagonal when ``e_a = e_b``: only the ratio k_qa/k_qb matters, so the table has k_qa alone,
k_qb alone, and both in opposite directions (k_qa (1 + e), k_qb (1 - e)). The interaction is
the peak |x| for a 500 N F_ref step and the peak |F| for a 0.05 m x_ref step (the Fig. 7/8
step sizes) of the linear loop, its exact step response sampled at 1 ms over 2 s (the peaks
come within 0.1 s on Table 1).

References
----------
Paper, Eqs. (11), (18), (25); Figs. 3-6.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from pneutrack._types import Array, CArray
from pneutrack.codec import Record
from pneutrack.design import Design, assemble, check_name
from pneutrack.errors import DesignError
from pneutrack.linear import linearize, plant_ss
from pneutrack.lti import SS, discretize
from pneutrack.params import RigParams
from pneutrack.plant import make_plant

__all__ = [
    "ROBUSTNESS_PLANTS", "ERRORS", "FORCE_STEP", "POSITION_STEP",
    "DiskMargin", "Peak", "Side", "Interaction", "Robustness",
    "feedback_part", "loop_margins", "closed_loop_poles", "interaction", "mu_diagonal",
    "plant_model", "robustness", "frequency_matrix",
]  # fmt: skip

ROBUSTNESS_PLANTS: tuple[str, ...] = ("H", "rig")
"""'H': the paper's H(s) (Eq. 11); 'rig': the virtual rig's numerical linearization."""
ERRORS: tuple[float, ...] = (-0.2, -0.1, -0.05, 0.05, 0.1, 0.2)
"""Relative flow-gain errors of the decoupling table."""
FORCE_STEP = 500.0
"""F_ref step of the decoupling table [N] (Figs. 7, 8)."""
POSITION_STEP = 0.05
"""x_ref step of the decoupling table [m] (Figs. 7, 8)."""
STEP_DT = 1e-3
STEP_HORIZON = 2.0
PER_DECADE = 40
UNBOUNDED_RTOL = 1e-9
ZOOMS = 5
CANDIDATES = 3


@dataclass(frozen=True)
class DiskMargin(Record):
    """A balanced (skew 0) disk margin and the gain and phase margins it guarantees.

    Attributes
    ----------
    alpha : float
        Disk size, ``1 / sup_w mu(S - I/2)`` (or ``|S_ii - 1/2|``); 0 for an unstable loop.
    gain_db : float or None
        Symmetric gain margin ``+-20 log10((2 + alpha)/(2 - alpha))`` [dB]; None (unbounded)
        for ``alpha >= 2`` to round-off (a first-order loop ``k/s`` has ``alpha = 2``).
    phase_deg : float
        Symmetric phase margin ``+-2 arctan(alpha/2)`` [deg].
    omega : float
        Frequency where the disk is smallest [rad/s].
    """

    alpha: float
    gain_db: float | None
    phase_deg: float
    omega: float

    @classmethod
    def from_alpha(cls, alpha: float, omega: float) -> DiskMargin:
        """The margins of the disk of size ``alpha`` found at ``omega``."""
        unbounded = alpha >= 2.0 * (1.0 - UNBOUNDED_RTOL)
        gain = None if unbounded else 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha))
        return cls(alpha, gain, math.degrees(2.0 * math.atan(alpha / 2.0)), omega)

    def __str__(self) -> str:
        gain = "inf" if self.gain_db is None else f"{self.gain_db:.2f}"
        return f"+-{gain} dB +-{self.phase_deg:.1f} deg at {self.omega:.4g} rad/s"


@dataclass(frozen=True)
class Peak(Record):
    """``sup_w sigma_max`` of a frequency response and where it is reached [rad/s]."""

    value: float
    omega: float


@dataclass(frozen=True)
class Side(Record):
    """Margins and sensitivity peaks of a loop broken at the plant input or output.

    Attributes
    ----------
    where : {'input', 'output'}
    channels : tuple of str
        Channel names, (u_a, u_b) at the input, (F, x) at the output.
    loop_at_a_time : tuple of DiskMargin
        One per channel, the other channels closed.
    simultaneous : DiskMargin
        Independent perturbations in every channel at once.
    sigma_S, sigma_T : Peak
        Peak singular values of S and T (output side scaled, module docstring).
    """

    where: Literal["input", "output"]
    channels: tuple[str, ...]
    loop_at_a_time: tuple[DiskMargin, ...]
    simultaneous: DiskMargin
    sigma_S: Peak
    sigma_T: Peak


@dataclass(frozen=True)
class Interaction(Record):
    """Cross-channel step response of the loop with one flow-gain error.

    Attributes
    ----------
    gain : {'nominal', 'k_qa', 'k_qb', 'k_qa/k_qb'}
        What is wrong: nothing, k_qa by ``error``, k_qb by ``error``, or k_qa by ``+error``
        and k_qb by ``-error``.
    error : float
        Relative error (0.1 = +10 %).
    x_peak : float or None
        Peak |x| for a :data:`FORCE_STEP` F_ref step [m]; None if this loop is unstable.
    F_peak : float or None
        Peak |F| for a :data:`POSITION_STEP` x_ref step [N]; None if this loop is unstable.
    """

    gain: Literal["nominal", "k_qa", "k_qb", "k_qa/k_qb"]
    error: float
    x_peak: float | None
    F_peak: float | None


@dataclass(frozen=True)
class Robustness(Record):
    """Robustness of controller ``controller`` on ``plant`` (module docstring).

    Attributes
    ----------
    controller : str
    plant : str
        'H', 'rig', or a caller's label.
    input, output : Side
    poles : tuple of (float, float)
        Every closed-loop pole (plant and controller states) as (re, im) [rad/s], sorted.
    max_real_pole : float
        The largest real part of the poles (the slowest pole's, if stable) [rad/s].
    stable : bool
    decoupling : tuple of Interaction
        Nominal first, then k_qa, k_qb and k_qa/k_qb for each of :data:`ERRORS`.
    force_step, position_step : float
        Reference steps of the decoupling table [N], [m].
    """

    controller: str
    plant: str
    input: Side
    output: Side
    poles: tuple[tuple[float, float], ...]
    max_real_pole: float
    stable: bool
    decoupling: tuple[Interaction, ...]
    force_step: float = FORCE_STEP
    position_step: float = POSITION_STEP


# ----------------------------------------------------------------------------------------
# Loops of any plant and feedback
# ----------------------------------------------------------------------------------------


def feedback_part(controller: SS, n_ref: int) -> SS:
    """``K = -C_y``: the controller's measured-output columns, for ``u = -K y``.

    ``controller`` maps ``(r, y)`` (``n_ref`` references first) to u, ``u = C_r r + C_y y``.
    """
    G = controller
    return SS(G.A, -G.B[:, n_ref:], G.C, -G.D[:, n_ref:])


def frequency_matrix(G: SS, s: CArray) -> CArray:
    """``D + C (sI - A)^-1 B`` at every ``s`` (k,), shape (k, p, m), one batched solve."""
    out = np.broadcast_to(G.D.astype(np.complex128), (len(s), *G.D.shape)).copy()
    if G.n:
        M = s[:, None, None] * np.eye(G.n) - G.A
        out += G.C @ np.linalg.solve(M, G.B)
    return np.asarray(out, dtype=np.complex128)


def mu_diagonal(M: CArray) -> Array:
    """mu of (k, n, n) matrices, n in {1, 2}, for n complex scalar blocks (module docstring)."""
    n = M.shape[-1]
    if n == 1:
        return np.asarray(np.abs(M[:, 0, 0]), dtype=np.float64)
    if n != 2:
        raise DesignError(f"simultaneous disk margins are implemented for 1 or 2 loops, not {n}")
    a, b, c, e = (np.abs(M[:, i, j]) for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    F = a * a + e * e + 2.0 * b * c
    det = np.abs(M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0])
    return np.asarray(np.sqrt(0.5 * (F + np.sqrt(np.maximum(F * F - 4.0 * det * det, 0.0)))))


def closed_loop_poles(plant: SS, feedback: SS) -> CArray:
    """Every pole of ``y = P u``, ``u = -K y`` (plant states, then controller states).

    With ``E = (I + D_K D_P)^-1``: ``u = -E (D_K C_P x_P + C_K x_K)``, ``y = C_P x_P + D_P u``.
    """
    P, K = plant, feedback
    E = np.linalg.inv(np.eye(P.B.shape[1]) + K.D @ P.D)
    Ux = -E @ np.hstack([K.D @ P.C, K.C])  # u in terms of (x_P, x_K)
    Yx = np.hstack([P.C, np.zeros((P.C.shape[0], K.n))]) + P.D @ Ux
    A = np.vstack([np.hstack([P.A, np.zeros((P.n, K.n))]) + P.B @ Ux,
                   np.hstack([np.zeros((K.n, P.n)), K.A]) + K.B @ Yx])  # fmt: skip
    return np.sort_complex(np.asarray(np.linalg.eigvals(A), dtype=np.complex128))


def _is_stable(poles: CArray) -> bool:
    if not poles.size:
        return True
    scale = max(1.0, float(np.max(np.abs(poles))))
    return bool(np.all(np.isfinite(poles)) and float(np.max(poles.real)) < -1e-9 * scale)


def _grid(poles: CArray) -> Array:
    """Log grid over 1e-3..1e5 rad/s widened to the poles (within 1e-6..1e12), plus the
    pole frequencies."""
    mag = np.abs(poles[np.abs(poles) > 0])
    lo = min(-3.0, math.floor(math.log10(float(mag.min())) - 1)) if mag.size else -3.0
    hi = max(5.0, math.ceil(math.log10(float(mag.max())) + 1)) if mag.size else 5.0
    lo, hi = max(lo, -6.0), min(hi, 12.0)
    w = np.logspace(lo, hi, int(round((hi - lo) * PER_DECADE)) + 1)
    extra = np.concatenate([mag, np.abs(poles.imag)])
    extra = extra[(extra > 10.0**lo) & (extra < 10.0**hi)]
    return np.unique(np.concatenate([w, extra]))


Sens = tuple[CArray, CArray]  # S_in, S_out at a set of frequencies
Measure = Callable[[Sens], Array]


def _peaks(measures: list[Measure], sens: Callable[[Array], Sens], grid: Array) -> list[Peak]:
    """sup of each measure near its largest local maxima on ``grid`` (module docstring).

    All brackets of all measures are zoomed together, one evaluation of ``sens`` per zoom.
    """
    lw = np.log(grid)
    at_grid = sens(grid)
    best: list[Peak] = []
    brackets: list[tuple[int, float, float]] = []  # (measure, log w low, log w high)
    for k, m in enumerate(measures):
        v = m(at_grid)
        left = np.concatenate([[True], v[1:] >= v[:-1]])
        right = np.concatenate([v[:-1] >= v[1:], [True]])
        cand = np.flatnonzero(left & right)
        cand = cand[np.argsort(-v[cand], kind="stable")][:CANDIDATES]
        best.append(Peak(float(v[cand[0]]), float(grid[cand[0]])))
        brackets += [(k, lw[max(i - 1, 0)], lw[min(i + 1, len(lw) - 1)]) for i in map(int, cand)]
    for _ in range(ZOOMS):
        pts = np.array([np.linspace(lo, hi, 11) for _, lo, hi in brackets])
        at = sens(np.exp(pts.ravel()))
        vals = [m(at).reshape(pts.shape) for m in measures]
        nxt = []
        for b, (k, _, _) in enumerate(brackets):
            j = int(np.argmax(vals[k][b]))
            if vals[k][b, j] > best[k].value:
                best[k] = Peak(float(vals[k][b, j]), float(np.exp(pts[b, j])))
            nxt.append((k, pts[b, max(j - 1, 0)], pts[b, min(j + 1, 10)]))
        brackets = nxt
    return best


def _sensitivities(P: SS, K: SS, w: Array) -> Sens:
    """S_in(jw) = (I + K P)^-1 and S_out(jw) = (I + P K)^-1, each (k, n, n)."""
    s = np.asarray(1j * w, dtype=np.complex128)
    Pj, Kj = frequency_matrix(P, s), frequency_matrix(K, s)
    eye = np.eye(Pj.shape[1])[None]
    S_in = np.asarray(np.linalg.inv(eye + Kj @ Pj), dtype=np.complex128)
    S_out = np.asarray(np.linalg.inv(eye + Pj @ Kj), dtype=np.complex128)
    return S_in, S_out


def _sigma(M: CArray) -> Array:
    """Largest singular value of (k, n, n) matrices; for n = 2 from the Frobenius norm and
    the determinant, ``sigma^2 = (F + sqrt(F^2 - 4 |det|^2)) / 2`` (svd is slower there)."""
    if M.shape[-1] != 2:
        return np.asarray(np.linalg.svd(M, compute_uv=False)[:, 0], dtype=np.float64)
    F = np.sum(np.abs(M) ** 2, axis=(1, 2))
    det = np.abs(M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0])
    return np.asarray(np.sqrt(0.5 * (F + np.sqrt(np.maximum(F * F - 4.0 * det * det, 0.0)))))


def _measures(n: int, side: int, scale: Array) -> list[Measure]:
    """Of S at ``side``: |S_ii - 1/2| per channel, mu(S - I/2), sigma(W S W^-1), sigma(W T W^-1)."""
    ws = scale[:, None] / scale[None, :]  # W M W^-1 is M * ws elementwise
    eye = np.eye(n)

    def entry(i: int) -> Measure:
        return lambda S: np.asarray(np.abs(S[side][:, i, i] - 0.5), dtype=np.float64)

    return [
        *(entry(i) for i in range(n)),
        lambda S: mu_diagonal(S[side] - 0.5 * eye),
        lambda S: _sigma(S[side] * ws),
        lambda S: _sigma((eye - S[side]) * ws),
    ]


def loop_margins(
    plant: SS,
    feedback: SS,
    *,
    input_names: tuple[str, ...] = ("u_a", "u_b"),
    output_names: tuple[str, ...] = ("F", "x"),
    output_scale: Array | None = None,
) -> tuple[Side, Side]:
    """Disk margins and sensitivity peaks of ``y = P u``, ``u = -K y`` at input and output.

    Parameters
    ----------
    plant : SS
        P, square (n, n) with n in {1, 2}.
    feedback : SS
        K, negative feedback (:func:`feedback_part` of a controller ``u = C_r r + C_y y``).
    input_names, output_names : tuple of str
        Channel labels (the first n are used).
    output_scale : ndarray (n,), optional
        W of ``S_out -> W S_out W^-1`` for the output-side singular values (default I).

    Returns
    -------
    (Side, Side)
        At the plant input and at the plant output. Margins are 0 if the loop is unstable.
    """
    P, K = plant, feedback
    n = P.B.shape[1]
    if P.C.shape[0] != n or K.B.shape[1] != n or K.C.shape[0] != n:
        raise DesignError(f"loop_margins needs a square loop: P is {P.D.shape}, K {K.D.shape}")
    poles = closed_loop_poles(P, K)
    stable = _is_stable(poles)
    grid = _grid(poles)
    W = np.ones(n) if output_scale is None else np.asarray(output_scale, dtype=np.float64)

    def disk(v: float, w: float) -> DiskMargin:
        if not stable:
            return DiskMargin.from_alpha(0.0, w)
        return DiskMargin.from_alpha(1.0 / v if v > 0 else math.inf, w)  # v = 0: S = I/2

    per_side = n + 3
    measures = _measures(n, 0, np.ones(n)) + _measures(n, 1, W)
    found = _peaks(measures, lambda w: _sensitivities(P, K, w), grid)
    sides: list[Side] = []
    for side, names in ((0, input_names), (1, output_names)):
        peaks = [(p.value, p.omega) for p in found[side * per_side : (side + 1) * per_side]]
        sides.append(
            Side(
                "input" if side == 0 else "output",
                tuple(names[:n]),
                tuple(disk(*p) for p in peaks[:n]),
                disk(*peaks[n]),
                found[side * per_side + n + 1],
                found[side * per_side + n + 2],
            )
        )
    return sides[0], sides[1]


def _reference_loop(plant: SS, controller: SS, n_ref: int) -> SS:
    """Closed loop from r to y of ``y = P u``, ``u = C_r r + C_y y``; P strictly proper."""
    P, G = plant, controller
    if np.any(P.D):
        raise DesignError("the step responses of the decoupling table need a strictly proper plant")
    Br, By = G.B[:, :n_ref], G.B[:, n_ref:]
    Dr, Dy = G.D[:, :n_ref], G.D[:, n_ref:]
    A = np.block([[P.A + P.B @ Dy @ P.C, P.B @ G.C], [By @ P.C, G.A]])
    B = np.vstack([P.B @ Dr, Br])
    C = np.hstack([P.C, np.zeros((P.C.shape[0], G.n))])
    return SS(A, B, C, np.zeros((P.C.shape[0], n_ref)))


def _step_peaks(loops: list[SS]) -> Array:
    """max_k |y_k| of unit steps on each input of sampled loops with D = 0, (loops, p, m).

    ``x_0 = 0``, ``x_{k+1} = A x_k + B``, ``y_k = C x_k``, all loops (of one size) at once.
    In blocks of ``blk`` samples: ``y_{k0+j} = C A^j x_k0 + C sum_{i<j} A^i B`` and
    ``x_{k0+blk} = A^blk x_k0 + sum_{i<blk} A^i B``, one matrix product per block.
    """
    A = np.stack([g.A for g in loops])
    B = np.stack([g.B for g in loops])
    C = np.stack([g.C for g in loops])
    k, n, m = B.shape
    p = C.shape[1]
    n_samples = int(round(STEP_HORIZON / STEP_DT)) + 1
    blk = 64
    Pw = np.empty((k, blk + 1, n, n))  # A^j
    Sw = np.empty((k, blk + 1, n, m))  # sum_{i<j} A^i B
    Pw[:, 0] = np.eye(n)
    Sw[:, 0] = 0.0
    for j in range(1, blk + 1):
        Pw[:, j] = A @ Pw[:, j - 1]
        Sw[:, j] = A @ Sw[:, j - 1] + B
    CP = (C[:, None] @ Pw[:, :blk]).reshape(k, blk * p, n)
    CS = (C[:, None] @ Sw[:, :blk]).reshape(k, blk * p, m)
    X = np.zeros((k, n, m))
    peak = np.zeros((k, p, m))
    for start in range(0, n_samples, blk):
        nb = min(blk, n_samples - start)
        Y = (CP @ X + CS).reshape(k, blk, p, m)[:, :nb]
        peak = np.maximum(peak, np.max(np.abs(Y), axis=1))
        X = Pw[:, blk] @ X + Sw[:, blk]
    return peak


def interaction(plant: SS, controller: SS) -> tuple[float, float] | None:
    """Peak |x| [m] for a 500 N F_ref step and peak |F| [N] for a 0.05 m x_ref step.

    ``plant`` has inputs (u_a, u_b) and outputs (F, x); ``controller`` inputs
    (F_ref, x_ref, F, x). Exact (zero-order hold of a step) samples every 1 ms over 2 s.
    None if the loop is unstable (its steps grow without bound).
    """
    return _interactions([plant], controller)[0]


def _interactions(plants: list[SS], controller: SS) -> list[tuple[float, float] | None]:
    cont = [_reference_loop(P, controller, 2) for P in plants]
    out: list[tuple[float, float] | None] = [None] * len(plants)
    idx = [i for i, g in enumerate(cont) if _is_stable(np.linalg.eigvals(g.A).astype(complex))]
    if idx:  # a loop too stiff to sample (its powers grow or overflow) counts as unstable
        sampled = [discretize(cont[i], STEP_DT, "zoh") for i in idx]
        with np.errstate(over="ignore", invalid="ignore"):
            peaks = _step_peaks(sampled)
        for i, p, g in zip(idx, peaks, sampled, strict=True):
            fx, ff = FORCE_STEP * float(p[1, 0]), POSITION_STEP * float(p[0, 1])
            ok = np.max(np.abs(np.linalg.eigvals(g.A))) < 1.0 and np.isfinite(fx + ff)
            out[i] = (fx, ff) if ok else None
    return out


# The paper's controllers --------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def _rig_model(rig: RigParams) -> SS:
    lin = linearize(make_plant(rig, "rig"))
    return SS(lin.A, lin.B, lin.C, np.zeros((2, 2)))


def plant_model(d: Design, plant: str) -> SS:
    """The plant ``plant`` of :data:`ROBUSTNESS_PLANTS` for ``d.rig``, inputs (u_a, u_b).

    Raises
    ------
    DesignError
        Unknown ``plant``.
    ParameterError
        'rig' and the virtual rig has no equilibrium (:func:`pneutrack.plant.make_plant`).
    """
    if plant == "H":
        A, B, C = plant_ss(d.rig.paper)
        return SS(A, B, C, np.zeros((2, 2)))
    if plant == "rig":
        return _rig_model(d.rig)
    raise DesignError(f"unknown plant {plant!r}: allowed {', '.join(ROBUSTNESS_PLANTS)}")


def _decoupling(P: SS, G: SS) -> tuple[Interaction, ...]:
    cases: list[tuple[Literal["nominal", "k_qa", "k_qb", "k_qa/k_qb"], float, float, float]]
    cases = [("nominal", 0.0, 1.0, 1.0)]
    for e in ERRORS:
        cases += [("k_qa", e, 1.0 + e, 1.0), ("k_qb", e, 1.0, 1.0 + e)]
        cases += [("k_qa/k_qb", e, 1.0 + e, 1.0 - e)]
    cases = cases[:1] + sorted(cases[1:], key=lambda c: ("k_qa", "k_qb", "k_qa/k_qb").index(c[0]))
    plants = [SS(P.A, P.B * np.array([sa, sb]), P.C, P.D) for _, _, sa, sb in cases]
    found = _interactions(plants, G)
    return tuple(
        Interaction(g, e, *(f if f is not None else (None, None)))
        for (g, e, _, _), f in zip(cases, found, strict=True)
    )


@functools.lru_cache(maxsize=64)
def robustness(d: Design, name: str, plant: str = "H") -> Robustness:
    """Robustness of controller ``name`` of ``d`` on ``plant`` (module docstring).

    Parameters
    ----------
    d : Design
    name : {'p', 'noninteracting', 'proposed'}
    plant : {'H', 'rig'}
        The paper's H(s) (Eq. 11) or the virtual rig's numerical linearization; the
        controller is the one designed from ``d`` in both cases.

    Returns
    -------
    Robustness
        Output-side singular values in volt-equivalents (``W = diag(K_PF, K_PX)``).

    Raises
    ------
    DesignError
        Unknown ``name`` or ``plant``, or a singular frequency response (a closed-loop pole
        exactly on the imaginary axis).
    ParameterError
        ``plant='rig'`` and the virtual rig has no equilibrium.

    Cached per (design, name, plant).
    """
    check_name(name)
    P = plant_model(d, plant)
    G = assemble(d, name)
    K = feedback_part(G, 2)
    try:
        poles = closed_loop_poles(P, K)
        side_in, side_out = loop_margins(P, K, output_scale=np.array([d.K_PF, d.K_PX]))
        decoupling = _decoupling(P, G)
    except np.linalg.LinAlgError as exc:  # a closed-loop pole exactly on the grid's jw
        raise DesignError(f"robustness of {name!r} with plant {plant!r}: {exc}") from None
    return Robustness(
        controller=name,
        plant=plant,
        input=side_in,
        output=side_out,
        poles=tuple((float(z.real), float(z.imag)) for z in poles),
        max_real_pole=float(np.max(poles.real)),
        stable=_is_stable(poles),
        decoupling=decoupling,
    )
