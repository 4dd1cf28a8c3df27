"""The fit: every experiment jointly, by ``scipy.optimize.least_squares`` on the compiled model.

Unknowns
--------
The rig's parameters of :data:`~pneutrack.identify.model.PARAMS` (valve flow gains, leakage,
viscous and Coulomb friction, breakaway, Stribeck velocity, valve null offsets; with
logged pressures the dead volume V0 and the polytropic exponent kappa), and per
segment of every log without pressures the drive D that no sensor measures (nuisance
parameters, module docstring of :mod:`pneutrack.identify.model`). The optimizer works on
scaled variables:

* logarithms of the positive parameters relative to the base file's value (so every
  variable is of order 1 and a factor of 2 either way is one unit of ln 2), with
  ``F_s = F_c + dF`` and ``ln(1 + dF / 1 N)`` so that F_s >= F_c always;
* the offsets in units of 0.1 V, the drives in units of 100 N.

Residuals are the model's x and F minus the measured ones at every ``stride``-th sample,
divided by the measurement's noise (sensor noise and quantization of the rig file's
converters), so both channels weigh alike; logged pressures likewise, divided by their
noise estimated from the logs (:func:`_pressure_noise`). Each drive moves the residuals of its own
segment only; the Jacobian's sparsity says so and finite differences then cost one model
run per global parameter plus one for all drives together.

Standard errors
---------------
From the Jacobian J at the solution: ``cov = s^2 (J' J)^-1`` with s^2 the residual
variance (cost over degrees of freedom), taken for the global parameters from the full
inverse (the drives marginalized), mapped to the parameters by the delta method. A
parameter whose relative standard error exceeds 50 % is not determined by the data.

Two starts
----------
The second starts from the first one's solution with a small breakaway excess
F_s - F_c; the lower cost wins (:func:`fit`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from pneutrack._types import Array
from pneutrack.errors import ParameterError
from pneutrack.identify.model import (
    MODELS,
    PARAMS,
    PRESSURE_PARAMS,
    Segments,
    initial_states,
    model_pp,
    replay,
    rig_gains,
    segment_states,
    spool_track,
)
from pneutrack.measured import MeasuredLog
from pneutrack.params import RigParams
from pneutrack.plant import PAPER, make_plant

__all__ = ["FitData", "FitResult", "FitTrace", "fit", "base_theta"]

_NG = len(PARAMS)
_LOG_SCALED = (0, 1, 2, 3, 4, 6, 10, 11)  # positive parameters: logarithms of value / base
_P_FLOOR = 50.0  # [Pa] the least pressure noise assumed (a good 10 bar transducer's 0.01 %)
_D_SCALE = 100.0  # [N] per unit of a drive variable
_OFF_SCALE = 0.1  # [V] per unit of an offset variable
NOT_DETERMINED = 0.5  # relative standard error beyond which a parameter is not identified


@dataclass(frozen=True)
class FitData:
    """One experiment's measured signals, uniformly sampled.

    Attributes
    ----------
    name : str
    Ts : float
        Sampling period [s].
    u : ndarray (n, 2)
        Valve commands u_a, u_b [V about centre].
    x, F : ndarray (n,)
        Measured position [m] and force [N].
    P : ndarray (n, 4) or None
        Measured chamber pressures P_a1, P_a2, P_b1, P_b2 [Pa absolute], if logged.
    """

    name: str
    Ts: float
    u: Array
    x: Array
    F: Array
    P: Array | None = None

    @classmethod
    def from_measured(cls, name: str, log: MeasuredLog, Ts: float) -> FitData:
        """The measured columns of ``log`` (:func:`pneutrack.measured.read_measured`),
        sampled at ``Ts`` [s] (the rig file's, which the log's was checked against)."""
        u = np.ascontiguousarray(np.column_stack([log.u_a, log.u_b]))
        return cls(name, Ts, u, log.x, log.F, log.P)


def base_theta(rig: RigParams) -> Array:
    """The base file's values in the order of :data:`PARAMS` (offsets 0)."""
    p, f = rig.paper, rig.friction
    return np.array([p.k_qa, p.k_qb, p.k_p0, p.B, p.F_c, max(f.F_s, p.F_c), f.v_s, 0.0, 0.0, 0.0,
                     p.V0, p.kappa])  # fmt: skip


def _to_theta(z: Array, base: Array) -> Array:
    th = np.empty(_NG)
    for i in _LOG_SCALED:
        th[i] = base[i] * math.exp(z[i])
    dF0 = base[5] - base[4]
    th[5] = th[4] + (1.0 + dF0) * math.exp(z[5]) - 1.0
    th[7] = _OFF_SCALE * z[7]
    th[8] = _OFF_SCALE * z[8]
    th[9] = z[9]
    return th


def _dtheta_dz(z: Array, base: Array) -> Array:
    """Jacobian of :func:`_to_theta` (for the delta method)."""
    th = _to_theta(z, base)
    Jt = np.zeros((_NG, _NG))
    for i in _LOG_SCALED:
        Jt[i, i] = th[i]
    Jt[5, 4] = th[4]
    Jt[5, 5] = th[5] - th[4] + 1.0
    Jt[7, 7] = Jt[8, 8] = _OFF_SCALE
    Jt[9, 9] = 1.0
    return Jt


@dataclass(frozen=True)
class FitTrace:
    """One experiment measured and re-simulated with the estimates, at the compared samples.

    Attributes
    ----------
    t : ndarray
        Sample times [s] from the log's start.
    x, F : ndarray
        Measured position [m] and force [N].
    x_model, F_model : ndarray
        The model's, each segment started from the measurements (NaN where it failed).
    segment_t : ndarray
        Start time of each segment [s].
    P, P_model : ndarray (n, 4) or None
        Measured and modelled chamber pressures [Pa], when the log has them.
    """

    t: Array
    x: Array
    F: Array
    x_model: Array
    F_model: Array
    segment_t: Array
    P: Array | None = None
    P_model: Array | None = None


@dataclass(frozen=True)
class FitResult:
    """What :func:`fit` found.

    Attributes
    ----------
    names : tuple of str
        The fitted ones of :data:`PARAMS` (the model's, ``model``).
    estimate, stderr : ndarray
        Values and standard errors (SI units, offsets in V).
    base : ndarray
        The base file's values (the starting point).
    identified : ndarray of bool
        Relative standard error <= 50 % (offsets: <= 0.05 V).
    correlation : ndarray (n, n)
        Correlation matrix of the estimates.
    rms : dict
        Per experiment, RMS residual of x [m] and F [N].
    seconds : float
        Wall time of the fit.
    nfev : int
        Residual evaluations of the optimizer, both starts.
    message : str
        The optimizer's stopping reason.
    model : str
        The fit model (:data:`~pneutrack.identify.model.MODELS`).
    traces : dict
        Per experiment, its :class:`FitTrace` at the solution.
    """

    names: tuple[str, ...]
    estimate: Array
    stderr: Array
    base: Array
    identified: np.ndarray
    correlation: Array
    rms: dict[str, dict[str, float]]
    seconds: float
    nfev: int
    message: str = field(default="")
    model: str = field(default="rig")
    traces: dict[str, FitTrace] = field(default_factory=dict)

    def value(self, name: str) -> float:
        return float(self.estimate[self.names.index(name)])


@dataclass
class _Prepared:
    data: FitData
    seg: Segments
    idx: np.ndarray  # the samples compared, segment after segment
    offsets: np.ndarray  # (m + 1,) where each segment's rows start in idx
    X0: Array
    S0: Array  # (m, 4) spool states at the segment starts (the rig model's)
    out: Array
    nd: int  # drive variables of this experiment (0 with pressures)
    sP: float  # pressure noise [Pa] (0 without pressures)

    @property
    def rows(self) -> int:
        return int(self.idx.shape[0])

    @property
    def nch(self) -> int:
        """Channels compared: x, F, and the four pressures when logged."""
        return 2 if self.data.P is None else 6


def _prepare(d: FitData, seg_len: int, stride: int, rig: RigParams, kind: int,
             valves: bool) -> _Prepared:  # fmt: skip
    seg = segment_states(d.x, d.F, d.Ts, seg_len, rig.sensors.lsb("x"), d.P)
    averaged, spools = spool_track(d.u, rig)
    if kind == PAPER and valves:  # the rig model integrates its spools itself
        d = FitData(d.name, d.Ts, averaged, d.x, d.F, d.P)
    idx = np.concatenate(
        [s + np.arange(0, ln, stride) for s, ln in zip(seg.starts, seg.lengths, strict=True)]
    )
    # replay() writes a row at every stride-th sample of a segment: ceil(length / stride).
    offsets = np.concatenate([[0], np.cumsum(-(-seg.lengths // stride))])
    m = seg.m
    return _Prepared(d, seg, idx, offsets, np.zeros((m, 10)),
                     np.ascontiguousarray(spools[seg.starts]), np.zeros((idx.shape[0], 6)),
                     0 if d.P is not None else m, _pressure_noise(d.P))  # fmt: skip


def _pressure_noise(P: Array | None) -> float:
    """The noise of logged pressures [Pa], from their second differences (white noise e
    gives var(e[k+1] - 2 e[k] + e[k-1]) = 6 var(e); the median absolute deviation ignores
    the fast transients), at least :data:`_P_FLOOR`; 0 without pressures."""
    if P is None:
        return 0.0
    d2 = np.diff(P, 2, axis=0)
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    return max(_P_FLOOR, float(np.median(1.4826 * mad / math.sqrt(6.0))))


def fit(
    rig: RigParams,
    data: Sequence[FitData],
    *,
    model: str = "rig",
    segment: float = 0.5,
    stride: int = 10,
    max_nfev: int = 60,
    ftol: float = 1e-6,
    valves: bool = True,
    substeps: int = 1,
) -> FitResult:
    """Fit :data:`PARAMS` to every experiment of ``data`` jointly (module docstring).

    ``rig`` is the base file: its geometry, mass, gas, valves and sensors are taken as
    known, its values of the fitted parameters are the starting point. ``model``: the
    plant the fit simulates (:data:`~pneutrack.identify.model.MODELS`): ``'rig'``, the rig
    file's orifice valves with their spools; ``'paper'``, the linear flows of Eqs. (7)-(10)
    with a leakage growing with the opening (c_p). ``valves`` (paper model): pass the
    commands through the rig file's valve dynamics
    (:func:`~pneutrack.identify.model.valve_filter`); False models ideal valves.
    ``ftol``: stop when an iteration lowers the cost by less than this fraction (1e-6:
    on the virtual rig the default 1e-8 spent 50 more iterations zigzagging by 3e-8 of the
    cost each, without changing an estimate by more than 0.1 %).
    ``stride``: residuals at every stride-th sample; ``substeps``: RK4 steps per sample of
    the model (one: the same estimates as two to 0.4 % on the virtual rig, in half the
    time).
    """
    if not data:
        raise ParameterError("identify: no experiment to fit")
    if model not in MODELS:
        raise ParameterError(f"identify: unknown model {model!r}: allowed {', '.join(MODELS)}")
    kind, left_out = MODELS[model]
    if all(d.P is None for d in data):
        left_out = (*left_out, *PRESSURE_PARAMS)
    free = np.array([i for i, n in enumerate(PARAMS) if n not in left_out])
    nf = free.shape[0]
    names = tuple(PARAMS[i] for i in free)
    t0 = time.perf_counter()
    Ts = data[0].Ts
    seg_len = max(20, round(segment / Ts))
    preps = [_prepare(d, seg_len, stride, rig, kind, valves) for d in data]
    s = rig.sensors
    sx = math.sqrt(s.x_noise**2 + s.lsb("x") ** 2 / 12.0)
    sF = math.sqrt(s.F_noise**2 + s.lsb("F") ** 2 / 12.0)
    base = base_theta(rig)
    nsub = substeps
    h = Ts / nsub
    nd = sum(p.nd for p in preps)
    nres = sum(p.nch * p.rows for p in preps)
    empty_P = np.zeros((0, 4))

    def full(y: Array) -> Array:
        z = np.zeros(_NG)
        z[free] = y[:nf]
        return z

    rig_pp = make_plant(rig, "rig").pp if kind != PAPER else None

    def residuals(y: Array) -> Array:
        th = _to_theta(full(y), base)
        pp = model_pp(rig, th, model, rig_pp)
        r = np.empty(nres)
        row = 0
        col = nf
        for p in preps:
            seg = p.seg
            D0 = y[col : col + p.nd] * _D_SCALE if p.nd else np.zeros(seg.m)
            col += p.nd
            P0 = seg.P0 if seg.P0 is not None else empty_P
            initial_states(pp, seg.x0, seg.v0, seg.F0, D0, P0, p.X0)
            if kind != PAPER:  # the spools where the logged commands put them
                p.X0[:, 6:10] = p.S0
                p.X0[:, 6] += th[7]
                p.X0[:, 8] += th[8]
            replay(kind, pp, p.data.u, th[7], th[8], seg.starts, seg.lengths, p.X0, nsub, h,
                   stride, p.out)  # fmt: skip
            n = p.rows
            r[row : row + n] = (p.out[:, 0] - p.data.x[p.idx]) / sx
            r[row + n : row + 2 * n] = (p.out[:, 1] - p.data.F[p.idx]) / sF
            if p.data.P is not None:
                dP = (p.out[:, 2:6] - p.data.P[p.idx]) / p.sP
                r[row + 2 * n : row + 6 * n] = dP.T.ravel()
            row += p.nch * n
        bad = ~np.isfinite(r)
        if bad.any():
            r[bad] = 1e4
        return r

    # Initial drives: what holds the measured motion, B v + F_c sgn(v), or 0 at rest.
    y0 = np.zeros(nf + nd)
    col = nf
    for p in preps:
        if p.nd:
            v0 = p.seg.v0
            y0[col : col + p.nd] = (base[3] * v0 + base[4] * np.sign(v0)) / _D_SCALE
            col += p.nd
    lo_g = np.array([-math.log(3), -math.log(3), -math.log(10), -math.log(5), -math.log(20),
                     -5.0, -math.log(10), -10.0, -10.0, 0.0, -math.log(3),
                     math.log(1.0 / base[11])])  # fmt: skip
    hi_g = np.array([math.log(3), math.log(3), math.log(10), math.log(5), math.log(20), 3.0,
                     math.log(10), 10.0, 10.0, 20.0, math.log(3),
                     math.log(5.0 / 3.0 / base[11])])  # fmt: skip
    # (offsets +-1 V; c_p in [0, 20] 1/V: a leakage that grows with the opening; V0 within
    # a factor 3; kappa in [1, 5/3], the rig file's range)
    dmax = (3.0 * base[5] + 200.0) / _D_SCALE
    lo = np.concatenate([lo_g[free], np.full(nd, -dmax)])
    hi = np.concatenate([hi_g[free], np.full(nd, dmax)])
    y0 = np.clip(y0, lo + 1e-9, hi - 1e-9)
    sp = lil_matrix((nres, nf + nd), dtype=np.int8)
    sp[:, :nf] = 1
    row, col = 0, nf
    for p in preps:
        for j in range(p.nd):  # (only logs without pressures have drives: two channels)
            a, b = int(p.offsets[j]), int(p.offsets[j + 1])
            sp[row + a : row + b, col + j] = 1
            sp[row + p.rows + a : row + p.rows + b, col + j] = 1
        row += p.nch * p.rows
        col += p.nd

    def solve(start: Array) -> Any:
        return least_squares(
            residuals, start, jac_sparsity=sp.tocsr(), bounds=(lo, hi), method="trf",
            x_scale=1.0, max_nfev=max_nfev, diff_step=1e-4, ftol=ftol,
        )  # fmt: skip

    res = solve(y0)
    # A second start from the solution with a small breakaway excess F_s - F_c: a piston
    # that sticks too readily in the model is a local minimum the optimizer does not leave
    # (measured: a rig with F_c 9.7 N, F_s 13.9 N fitted from Table 1's 30 / 50 N stopped
    # at F_s 20.7 N, x residual 0.15-0.5 mm against 0.04 mm at the truth). The lower cost
    # wins.
    i_fs = int(np.flatnonzero(free == 5)[0])
    th1 = _to_theta(full(res.x), base)
    dF1 = 1.0 + 0.1 * (th1[5] - th1[4])
    y1 = res.x.copy()
    y1[i_fs] = math.log((1.0 + dF1) / (1.0 + base[5] - base[4]))
    y1 = np.clip(y1, lo + 1e-9, hi - 1e-9)
    res1 = solve(y1)
    nfev_total = int(res.nfev) + int(res1.nfev)
    if res1.cost < res.cost:
        res = res1
    y = res.x
    J = res.jac.toarray() if hasattr(res.jac, "toarray") else np.asarray(res.jac)
    dof = max(1, nres - y.shape[0])
    s2 = 2.0 * res.cost / dof
    JtJ = J.T @ J
    try:
        cov_y = np.linalg.pinv(JtJ)[:nf, :nf] * s2
    except np.linalg.LinAlgError:
        cov_y = np.full((nf, nf), np.inf)
    z = full(y)
    Jt = _dtheta_dz(z, base)[np.ix_(free, free)]
    cov = Jt @ cov_y @ Jt.T
    se = np.sqrt(np.clip(np.diag(cov), 0.0, np.inf))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    th = _to_theta(z, base)
    if kind != PAPER:  # the k values the fitted valves linearize to (as the rig file means)
        k_nominal = th[:3].copy()
        th = rig_gains(rig, th)
        se[:3] *= th[:3] / k_nominal  # the same relative error
    th = th[free]
    rel = np.where(np.abs(th) > 0, se / np.maximum(np.abs(th), 1e-300), np.inf)
    ident = rel <= NOT_DETERMINED
    for i, name in enumerate(names):
        if name.startswith("u_off"):
            ident[i] = se[i] <= 0.05
        elif name == "c_p":
            ident[i] = se[i] <= 0.5
    rf = residuals(y)  # the residuals at the solution; leaves its model outputs in p.out
    rms: dict[str, dict[str, float]] = {}
    traces: dict[str, FitTrace] = {}
    row = 0
    for p in preps:
        d = p.data
        withP = d.P is not None
        traces[d.name] = FitTrace(p.idx * Ts, d.x[p.idx], d.F[p.idx], p.out[:, 0].copy(),
                                  p.out[:, 1].copy(), p.seg.starts * Ts,
                                  d.P[p.idx] if d.P is not None else None,
                                  p.out[:, 2:6].copy() if withP else None)  # fmt: skip
        n = p.rows
        rms[d.name] = {
            "x": float(np.sqrt(np.mean((rf[row : row + n] * sx) ** 2))),
            "F": float(np.sqrt(np.mean((rf[row + n : row + 2 * n] * sF) ** 2))),
        }
        if withP:
            rms[d.name]["P"] = float(np.sqrt(np.mean((rf[row + 2 * n : row + 6 * n] * p.sP) ** 2)))
        row += p.nch * n
    return FitResult(names, th, se, base[free], ident, corr, rms, time.perf_counter() - t0,
                     nfev_total, str(res.message), model, traces)  # fmt: skip
