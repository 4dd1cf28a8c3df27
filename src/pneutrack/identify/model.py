"""The grey-box models the fit simulates (:data:`MODELS`), driven by the logged commands.

``'rig'`` (the default): the rig file's own plant, as :mod:`pneutrack.plant` simulates the
virtual rig: Eqs. (1)-(6) with its 5/3 valves (spools following the command through the
rig file's second-order dynamics, ISO 6358 orifices to supply and exhaust, centre
leakage) and Stribeck friction with stiction,
``B v + (F_c + (F_s - F_c) exp(-(v/v_s)^2)) sgn(v)`` with breakaway F_s. The fitted k_qa,
k_qb, k_p0 scale the valves' conductances (:func:`model_pp`); :func:`rig_gains` turns
them into what the scaled valves linearize to, the rig file's meaning of those keys.

``'paper'``: Eqs. (1)-(6) with the linear valve flows of Eqs. (7)-(10) (the paper plant),
their leakage growing with the valve's opening, ``k_p0 (1 + c_p |u|)``, the same
friction, and the commands passed through the rig file's valve dynamics
(:func:`valve_filter`). On the virtual rig its linear flows bias the flow gains by 5-8 %.

Both are driven by the *logged* valve commands plus a null offset per valve (a real
valve's centre is never exactly at 0 V), and compared with the measured x and F (and the
chamber pressures where logged, which also determine V0 and kappa).

Multiple shooting
-----------------
x integrates the velocity, so a free run of the model drifts away from the measurement
however good the parameters are. The log is cut into segments (0.5 s by default); each
starts from a state taken from the measurements:

* x: the mean of the first few measured positions; v: the slope of a line through the
  measured positions around the start (0 when the piston rests);
* the spools (rig model) where the logged commands put them (:func:`spool_track`);
* the pressures from the measured force F and the drive D = F_b - F_a, which no sensor
  gives: D is a free parameter of each segment (a *nuisance* parameter). With each
  cylinder's chamber pressures at their steady structure ``P_1 = P10 + d``,
  ``P_2 = P20 - d`` (Eqs. 7-10 at rest), the cylinder forces ``F_a = (F - D)/2``,
  ``F_b = (F + D)/2`` give ``d = (F_i - (A1 P10 - A2 P20)) / (A1 + A2)``.

With chamber pressures logged, the segments start from them instead and D is not needed.

One compiled call (:func:`replay`) runs every segment and writes the modelled x, F and
pressures at every ``stride``-th sample: one residual evaluation of the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from pneutrack._types import FIT_MODELS, Array
from pneutrack.params import RigParams
from pneutrack.plant import PAPER, RIG, make_plant
from pneutrack.plant.kernels import force
from pneutrack.plant.packed import (
    I_A1,
    I_A2,
    I_B,
    I_CA,
    I_CB,
    I_CLEAK,
    I_FC,
    I_FS,
    I_INV_VS,
    I_KAPPA,
    I_KP0,
    I_KP_U,
    I_KQA,
    I_KQB,
    I_P10,
    I_P20,
    I_STRIBECK,
    I_V0,
    I_VS,
    NX,
)
from pneutrack.sampled import STATUS_OK, advance

__all__ = [
    "MODELS",
    "PARAMS",
    "PRESSURE_PARAMS",
    "Segments",
    "initial_states",
    "model_pp",
    "replay",
    "rig_gains",
    "segment_states",
    "spool_track",
    "valve_filter",
]

#: The fit models: plant kind and the parameters they leave out of :data:`PARAMS`.
MODELS: dict[str, tuple[int, tuple[str, ...]]] = dict(
    zip(FIT_MODELS, ((RIG, ("c_p",)), (PAPER, ())), strict=True)
)

#: The parameters the fit estimates, in the order of its vector.
PARAMS: tuple[str, ...] = (
    "k_qa", "k_qb", "k_p0", "B", "F_c", "F_s", "v_s", "u_off_a", "u_off_b", "c_p", "V0",
    "kappa",
)  # fmt: skip
#: The parameters only logged chamber pressures determine (left out without them).
PRESSURE_PARAMS: tuple[str, ...] = ("V0", "kappa")


def spool_track(u: Array, rig: RigParams) -> tuple[Array, Array]:
    """The logged commands as the valves' spools follow them: the rig file's second-order
    valve (``[valve] bandwidth_hz``, ``damping``, catalogue data, not fitted), exact for a
    command held over each sample.

    Returns the sample average of each spool (n, 2) (what the paper model's flows
    integrate) and the spool states (s_a, ds_a/dt, s_b, ds_b/dt) at each sample (n, 4),
    where the rig model's segments start. Both start at rest on the first command.

    The paper plant has ideal valves; on the virtual rig, leaving the ~2 ms spool lag out
    biased the viscous B by about +20 % and the Coulomb force by about -16 % (measured).
    """
    from scipy.linalg import expm

    wn = 2.0 * np.pi * rig.valve.bandwidth_hz
    z = rig.valve.damping
    Ts = rig.timing.Ts
    # States (s, ds/dt), the held command as a third state, and the integral of s as a
    # fourth: one matrix exponential gives the transition over a sample (Ad, Bd) and the
    # sample average of s, (1/Ts) int_0^Ts s dt = Ca (s, ds/dt) + Cb u.
    N = np.zeros((4, 4))
    N[:2, :2] = [[0.0, 1.0], [-wn * wn, -2.0 * z * wn]]
    N[:2, 2] = [0.0, wn * wn]
    N[3, 0] = 1.0
    E = expm(N * Ts)
    Ad, Bd = E[:2, :2], E[:2, 2]
    Ca, Cb = E[3, :2] / Ts, E[3, 2] / Ts
    out = np.empty_like(u)
    states = np.empty((u.shape[0], 4))
    for j in range(u.shape[1]):
        s = np.array([u[0, j], 0.0])  # at rest on the first command
        for k in range(u.shape[0]):
            states[k, 2 * j : 2 * j + 2] = s
            out[k, j] = Ca @ s + Cb * u[k, j]
            s = Ad @ s + Bd * u[k, j]
    return np.ascontiguousarray(out), states


def valve_filter(u: Array, rig: RigParams) -> Array:
    """The sample averages of :func:`spool_track`: the commands the paper model sees."""
    return spool_track(u, rig)[0]


def model_pp(
    rig: RigParams, theta: Array, model: str = "paper", rig_pp: Array | None = None
) -> Array:
    """Packed parameters of the fit model ``model`` (:data:`MODELS`) for the rig file
    ``rig`` and values ``theta`` (in the order of :data:`PARAMS`; the offsets are not in
    ``pp``, c_p is used by the paper model only).

    ``'rig'``: the rig file's valves (``rig_pp``, its calibrated packed parameters, default
    ``make_plant(rig, 'rig').pp``) with their conductances C_a, C_b, C_leak scaled by
    theta's k_qa, k_qb, k_p0 over the rig file's. Scaling, not recalibrating, keeps the
    residuals smooth in theta (the calibration's fixed point stops at 1e-7); the k values
    the scaled valves linearize to are :func:`rig_gains`.
    """
    k_qa, k_qb, k_p0, B, F_c, F_s, v_s = (float(v) for v in theta[:7])
    if model == "rig":
        pp = (make_plant(rig, "rig").pp if rig_pp is None else rig_pp).copy()
        p = rig.paper
        pp[I_CA] *= k_qa / p.k_qa
        pp[I_CB] *= k_qb / p.k_qb
        pp[I_CLEAK] *= k_p0 / p.k_p0
    else:
        pp = make_plant(rig, "paper").pp.copy()
        pp[I_STRIBECK] = 1.0
        pp[I_KP_U] = float(theta[9])
    pp[I_KQA], pp[I_KQB], pp[I_KP0], pp[I_B] = k_qa, k_qb, k_p0, B
    pp[I_FC], pp[I_FS], pp[I_VS], pp[I_INV_VS] = F_c, F_s, v_s, 1.0 / v_s
    pp[I_V0], pp[I_KAPPA] = float(theta[10]), float(theta[11])  # neither moves the calibration
    return pp


def rig_gains(rig: RigParams, theta: Array, passes: int = 10) -> Array:
    """theta with k_qa, k_qb, k_p0 replaced by what the rig model's valves of
    :func:`model_pp` linearize to at their own operating point: the rig-file values whose
    calibration (:func:`pneutrack.plant.calibration.calibrated_rig`) gives the same
    conductances. A fixed point ``k <- k C_target / C(k)``; the equilibrium moves little
    with the conductances, so it converges in a few passes (to the calibration's 1e-7).

    Raises
    ------
    ParameterError
        No equilibrium holds (x0, F0) with these valves.
    """
    base = make_plant(rig, "rig").pp
    p = rig.paper
    target = np.array([base[I_CA] * theta[0] / p.k_qa, base[I_CB] * theta[1] / p.k_qb,
                       base[I_CLEAK] * theta[2] / p.k_p0])  # fmt: skip
    k = np.array(theta[:3], dtype=float)
    for _ in range(passes):
        cand = rig.with_overrides(paper={"k_qa": k[0], "k_qb": k[1], "k_p0": k[2]})
        pp = make_plant(cand, "rig").pp
        f = target / np.array([pp[I_CA], pp[I_CB], pp[I_CLEAK]])
        k = k * f
        if np.all(np.abs(f - 1.0) < 1e-7):
            break
    out = np.array(theta, dtype=float)
    out[:3] = k
    return out


@dataclass(frozen=True)
class Segments:
    """Where the segments start and what the measurements say there.

    Attributes
    ----------
    starts, lengths : ndarray of int
        First sample and number of samples of each segment.
    x0, v0, F0 : ndarray
        Measured position [m], velocity [m/s] and force [N] at each start.
    P0 : ndarray (m, 4) or None
        Logged chamber pressures at each start, when the log has them.
    """

    starts: np.ndarray
    lengths: np.ndarray
    x0: Array
    v0: Array
    F0: Array
    P0: Array | None

    @property
    def m(self) -> int:
        return int(self.starts.shape[0])


def segment_states(
    x: Array,
    F: Array,
    Ts: float,
    seg_len: int,
    x_lsb: float,
    P: Array | None = None,
    n_fit: int = 10,
) -> Segments:
    """Cut ``n`` samples into segments of ``seg_len`` and measure their initial states;
    ``x_lsb`` [m] is the position sensor's count (a rest reads constant to a count)."""
    n = x.shape[0]
    starts = np.arange(0, n - seg_len // 2, seg_len, dtype=np.int64)
    lengths = np.minimum(seg_len, n - starts).astype(np.int64)
    x0 = np.empty(starts.shape[0])
    v0 = np.empty(starts.shape[0])
    F0 = np.empty(starts.shape[0])
    for j, k in enumerate(starts):
        w = slice(int(k), int(min(n, k + n_fit)))
        tt = np.arange(w.stop - w.start) * Ts
        slope, icpt = np.polyfit(tt, x[w], 1)
        x0[j] = icpt
        # A resting piston reads a constant up to noise: a slope under 2 counts over the
        # window is taken as rest.
        v0[j] = slope if abs(slope) * tt[-1] > 2.0 * x_lsb else 0.0
        F0[j] = float(np.mean(F[w.start : min(n, w.start + 3)]))
    P0 = None if P is None else np.ascontiguousarray(P[starts])
    return Segments(starts, lengths, x0, v0, F0, P0)


@njit(cache=True)
def initial_states(
    pp: Array, x0: Array, v0: Array, F0: Array, D0: Array, P0: Array, X: Array
) -> None:  # pragma: no cover - compiled
    """Fill X (m, NX) with each segment's initial state (module docstring); ``P0`` (m, 4)
    logged pressures, or an empty (0, 4) array to derive them from F0 and D0."""
    A1 = pp[I_A1]
    A2 = pp[I_A2]
    Fi0 = A1 * pp[I_P10] - A2 * pp[I_P20]
    for j in range(X.shape[0]):
        X[j, :] = 0.0
        X[j, 0] = x0[j]
        X[j, 1] = v0[j]
        if P0.shape[0] > 0:
            X[j, 2:6] = P0[j]
            continue
        Fa = 0.5 * (F0[j] - D0[j])
        Fb = 0.5 * (F0[j] + D0[j])
        da = (Fa - Fi0) / (A1 + A2)
        db = (Fb - Fi0) / (A1 + A2)
        X[j, 2] = pp[I_P10] + da
        X[j, 3] = pp[I_P20] - da
        X[j, 4] = pp[I_P10] + db
        X[j, 5] = pp[I_P20] - db


@njit(cache=True)
def replay(
    kind: int,
    pp: Array,
    u: Array,
    off_a: float,
    off_b: float,
    starts: np.ndarray,
    lengths: np.ndarray,
    X0: Array,
    nsub: int,
    h: float,
    stride: int,
    out: Array,
) -> int:  # pragma: no cover - compiled
    """Run every segment of plant ``kind`` (``PAPER`` or ``RIG``) from its initial state
    X0[j] with the logged commands ``u`` (n, 2) plus the null offsets; write the model's
    (x, F, P_a1, P_a2, P_b1, P_b2) at every ``stride``-th sample of each segment into
    consecutive rows of ``out`` (rows, 6).
    A segment whose integration fails (a pressure outside (0, 100 bar)) has NaN from there
    on. Returns the rows written."""
    work = np.zeros((6, NX))
    ua = np.zeros(2)
    X = np.zeros(NX)
    row = 0
    for j in range(starts.shape[0]):
        X[:] = X0[j]
        mode = 1 if X[1] == 0.0 else 0
        ok = True
        k0 = starts[j]
        for i in range(lengths[j]):
            if i % stride == 0:
                if ok:
                    out[row, 0] = X[0]
                    out[row, 1] = force(X, pp)
                    out[row, 2:6] = X[2:6]
                else:
                    out[row, :] = np.nan
                row += 1
            if ok:
                ua[0] = u[k0 + i, 0] + off_a
                ua[1] = u[k0 + i, 1] + off_b
                mode, status = advance(kind, pp, X, mode, ua, h, nsub, work)
                ok = status == STATUS_OK
    return row
