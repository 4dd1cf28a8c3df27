"""Closed loops of the linear plant H(s) (Eq. 11) with a controller: checks and responses.

* :func:`closed_loop`: the continuous interconnection of H (:func:`pneutrack.linear.plant_ss`)
  and a controller's realization (:func:`pneutrack.design.realize`), optionally with a
  disturbance input at the input of H0 (Fig. 4);
* :func:`sampled_closed_loop`: the ZOH plant at Ts with the discrete controller and the
  rig's computation delay;
* :func:`closed_loop_check`: internal stability of both and agreement of their step
  responses; :func:`pneutrack.discrete.build_controller` runs it once per design (cached)
  and refuses a design that fails;
* :func:`frequency_response` and :func:`linear_summary`: what the report shows of the
  linear loop (Y/R at each frequency; overshoot, interaction and valve demand of steps).

H has a pole at s = 0 (x integrates velocity), so H is not in RH-infinity, and the leak pole
at s = -eta k_p0 is cancelled by a zero of Cn: stability is judged on every pole of the
interconnection, not on Y/R alone.

References
----------
Paper, Eqs. (11), (19), (21), (25); Figs. 3-6.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from pneutrack._types import METHODS, Array, CArray
from pneutrack.design import (
    Design,
    assemble,
    check_name,
    design,
    discrete_realization,
    realize,
)
from pneutrack.errors import DesignError
from pneutrack.linear import H_eval, eq11, plant_ss
from pneutrack.lti import SS, FrequencyResponse, LinearSummary, discretize, step_response
from pneutrack.params import RigParams

__all__ = [
    "ClosedLoop",
    "LoopCheck",
    "closed_loop",
    "sampled_closed_loop",
    "closed_loop_check",
    "frequency_response",
    "linear_summary",
    "loop_gains",
    "starting_gains",
]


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
        return SS(self.A, self.B, self.C, self.D).eval(s)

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
            G = discretize(SS(self.A, self.B, self.C, self.D), Ts, "zoh")
            Ad, Bd = G.A, G.B
        return step_response(Ad, Bd, self.C, self.D, n_samples)


def _closed_loop(d: Design, name: str, with_d: bool = False) -> ClosedLoop:
    Ap, Bp, Cp = plant_ss(d.rig.paper)
    G = assemble(d, name, with_d)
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


def closed_loop(d: Design, name: str, *, disturbance: bool = False) -> ClosedLoop:
    """Continuous closed loop of H (Eq. 11, :func:`plant_ss`) with controller ``name``.

    Parameters
    ----------
    d : Design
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
    check_name(name)
    return _closed_loop(d, name, disturbance)


def sampled_closed_loop(
    d: Design,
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
    check_name(name)
    Ts = d.rig.timing.Ts
    nd = d.rig.timing.delay_samples if delay_samples is None else int(delay_samples)
    Ap, Bp, Cp = plant_ss(d.rig.paper)
    P = discretize(SS(Ap, Bp, Cp, np.zeros((2, 2))), Ts, "zoh")
    G = discrete_realization(d, name, method)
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


@functools.lru_cache(maxsize=256)
def closed_loop_check(
    d: Design,
    name: str,
    *,
    method: str = "tustin",
    horizon: float = 1.0,
    step_tol: float = 0.2,
) -> LoopCheck:
    """Check the continuous and the sampled closed loop of controller ``name`` with H.

    1. Every pole of the continuous interconnection (4 plant states + controller states)
       has a negative real part (internal stability: H has a pole at s = 0).
    2. The sampled loop (ZOH plant at Ts, discrete controller by ``method``, the rig's
       computation delay) has every eigenvalue strictly inside the unit circle.
    3. Its responses to unit reference steps stay within ``step_tol`` (relative to each
       output's peak) of the continuous loop's at the sample instants over ``horizon``.

    Raises
    ------
    DesignError
        Any of the three fails, or ``name``/``method`` is unknown.

    Cached per (design, name, method, horizon, step_tol): a design is checked once.

    References
    ----------
    Paper, Eqs. (19), (25).
    """
    check_name(name)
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


def frequency_response(d: Design, name: str, omega: Array) -> FrequencyResponse:
    """Frequency responses of controller ``name`` and of its loop closed with H(s).

    With the controller ``u = C_r r + C_y y`` (its continuous realization,
    :func:`pneutrack.design.realize`) and ``y = H u`` (Eq. 11, :func:`pneutrack.linear.H_eval`)::

        T(jw) = (I - H C_y)^-1 H C_r

    The off-diagonal entries of T are the interaction: zero for a non-interacting design
    (Eq. 19), to round-off.
    """
    w = np.asarray(omega, dtype=np.float64)
    s = np.asarray(1j * w, dtype=np.complex128)
    C = realize(d, name).eval(s)
    H = H_eval(d.rig.paper, s)
    Cr, Cy = C[:, :, :2], C[:, :, 2:]
    eye = np.eye(2)
    T = np.asarray(np.linalg.solve(eye[None] - H @ Cy, H @ Cr), dtype=np.complex128)
    return FrequencyResponse(name, w, C, T)


def linear_summary(
    d: Design, name: str, horizon: float = 3.0, pair: tuple[float, float] | None = None
) -> LinearSummary:
    """Unit-step figures of the continuous loop of H(s) with controller ``name``; with
    ``pair`` (F [N], x [m]), the valve demand of those two steps taken at once."""
    Ts = d.rig.timing.Ts
    y = closed_loop(d, name).step(int(round(horizon / Ts)) + 1, Ts)
    both: dict[str, float | None] = {}
    if pair is not None:
        hF, hx = pair
        both = {
            "pair_F": float(hF),
            "pair_x": float(hx),
            "u_a_pair": float(np.max(np.abs(hF * y[:, 2, 0] + hx * y[:, 2, 1]))),
            "u_b_pair": float(np.max(np.abs(hF * y[:, 3, 0] + hx * y[:, 3, 1]))),
        }
    return LinearSummary(
        overshoot_F_pct=100.0 * max(0.0, float(np.max(y[:, 0, 0])) - 1.0),
        overshoot_x_pct=100.0 * max(0.0, float(np.max(y[:, 1, 1])) - 1.0),
        x_per_F=float(np.max(np.abs(y[:, 1, 0]))),
        F_per_x=float(np.max(np.abs(y[:, 0, 1]))),
        u_a_per_N=float(np.max(np.abs(y[:, 2, 0]))),
        u_b_per_m=float(np.max(np.abs(y[:, 3, 1]))),
        u_a_per_m=float(np.max(np.abs(y[:, 2, 1]))),
        u_b_per_N=float(np.max(np.abs(y[:, 3, 0]))),
        **both,
    )


def loop_gains(rig: RigParams) -> tuple[float, float, float]:
    """The P loops' gains and the pneumatic resonance of Eq. (11).

    Returns ``(K_PF |F/u_a (0)|, K_PX |s x/u_b (0)|, sqrt(2 K_E / M))``: the force loop's DC
    gain ``K_PF (A1 + A2) k_qa / k_p0`` [-], the position loop's crossover
    ``K_PX eta (A1 + A2) k_qb / (eta k_p0 B + 2 K_E)`` [rad/s] and the natural frequency of
    the mass on the air springs [rad/s].
    """
    q = eq11(rig.paper)
    d = rig.design
    return (
        d.K_PF * q.g * q.k_qa / q.e,
        d.K_PX * q.g * q.k_qb / float(q.N[2]),
        float(np.sqrt(2.0 * rig.paper.K_E / rig.paper.M)),
    )


def starting_gains(rig: RigParams, reference: RigParams | None = None) -> tuple[float, float, int]:
    """Design gains for ``rig`` scaled from ``reference``'s (default the paper's rig).

    Returns ``(K_PF, K_PX, halvings)``. Both P loops keep the reference's gains of
    :func:`loop_gains`, with crossovers no closer to the pneumatic resonance than the
    reference's (both gains scale by min(1, resonance / reference resonance)); then, as long
    as any of the three controllers fails :func:`closed_loop_check`, both gains are halved
    (at most 8 times). A starting point for a new rig, not the paper's design.

    Raises
    ------
    DesignError
        Eight halvings leave a controller failing its check.
    """
    ref = reference if reference is not None else RigParams()
    lf0, lx0, w0 = loop_gains(ref)
    unit = rig.with_overrides(design={"K_PF": 1.0, "K_PX": 1.0})
    lf1, lx1, w1 = loop_gains(unit)
    slow = min(1.0, w1 / w0)
    K_PF, K_PX = lf0 / lf1 * slow, lx0 / lx1 * slow
    last = ""
    for halvings in range(9):
        trial = rig.with_overrides(design={"K_PF": K_PF, "K_PX": K_PX})
        try:
            d = design(trial)
            for name in ("p", "noninteracting", "proposed"):
                closed_loop_check(d, name)
        except DesignError as exc:
            last = str(exc)
            K_PF, K_PX = 0.5 * K_PF, 0.5 * K_PX
            continue
        return K_PF, K_PX, halvings
    raise DesignError(f"no starting design gains: after 8 halvings {last}")
