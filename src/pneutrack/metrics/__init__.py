"""Tracking metrics of a closed-loop run: error statistics, step responses, interaction.

Everything here reads a :class:`~pneutrack.results.SimResult` (true outputs, SI units) and a
scenario's step events and steady-state windows, and returns frozen records
(:mod:`pneutrack.metrics.records`, SI) whose ``to_dict`` is their JSON form
(:mod:`pneutrack.codec`). Nothing here plots or touches the filesystem.

Definitions (``e = reference - true output``, per channel, ``e_f`` [N] and ``e_x`` [m])
-------------------------------------------------------------------------------------
whole, steady
    ``mean``, ``std`` (population, ddof = 0), ``rms`` and ``max_abs`` of e over every sample
    of the run, and over the samples with ``t0 <= t < t1`` for any steady window
    ``[t0, t1]`` of the scenario.
steps
    For each reference step of height ``h`` on channel c at ``t_s``, over the *window* from
    ``t_s`` to the next step on the same channel (or the end of the run):

    * ``overshoot``: ``max(0, max_t sign(h) (y - r))`` [N or m], and ``overshoot_pct`` =
      100 overshoot / |h|. y beyond the reference in the direction of the step.
    * ``settling_time``: time after ``t_s`` from which ``|e| <= 0.02 |h|`` (a 2 % band of the
      step height) until the end of the window; ``None`` when the error is outside the band
      at the end of the window (``settled`` false).
    * ``rise_time``: 10 % to 90 % of the step, measured on ``sign(h) (y - y(t_s)) / |h|``;
      ``None`` when 90 % is never reached.
vibration
    Per steady window, the error with its mean removed: peak-to-peak and the mean
    frequency of its zero crossings (crossings / 2 / window length) [Hz]; the window with
    the largest peak-to-peak is reported. A limit cycle (stick-slip hunting) shows as a
    peak-to-peak well above the quantization step with a frequency of a few hertz.
saturation
    Fraction of samples with ``|u| >= u_max`` per valve (the logged command is the
    saturated one).
interaction (this module's design)
    The paper's step experiments change both references at the same instant, so the
    excursion of one output caused by the other's reference cannot be separated in those
    runs. Interaction is measured instead on a pair of extra runs built from a step
    scenario: one with only its force steps (``x_ref`` held at x0) and one with only its
    position steps (``F_ref`` held at F0). The interaction is the largest ``|e|`` of the
    channel whose reference is held, in absolute units and relative to the held channel's
    own step height in the base scenario (so "2 %" means "as large as the 2 % settling
    band of that channel's own step"). :func:`interaction_metrics` computes it from the
    two logs, :func:`interaction_from_runs` from the two runs' :class:`RunMetrics` (the
    held channel's largest |e| is its whole-run ``max_abs``): the same numbers.
    In an ordinary run the ``interaction`` entry is filled only for steps whose other
    reference is constant over the step's window (none of the paper's figures).
transient invariance
    :func:`transient_spread`: the largest difference between step responses normalized by
    their heights, ``(y(t_s + tau) - y(t_s)) / h``, over the first ``horizon`` seconds of
    each step on a channel. 0 for a linear loop; the paper claims it is ~0 for the proposed
    controller ("the transient does not change with the reference") and not for P.
    :func:`response_spread` is the same over responses already computed with
    :func:`normalized_step_response`.

References
----------
Paper, Section 5 and Figs. 7-10 (the figures it reports for the proposed controller).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Literal, Protocol

import numpy as np

from pneutrack._types import Array, BoolArray
from pneutrack.metrics.records import (
    ERROR_KEYS,
    ChannelStats,
    ChannelVibration,
    CrossErrors,
    ErrorKey,
    ErrorStats,
    Excursion,
    InteractionMetrics,
    RunInteraction,
    RunMetrics,
    Saturation,
    StepMetrics,
    Vibration,
)
from pneutrack.results import SimResult

__all__ = [
    "SETTLING_BAND",
    "CHANNEL_KEYS",
    "StepLike",
    "ErrorKey",
    "ErrorStats",
    "ChannelStats",
    "StepMetrics",
    "Vibration",
    "ChannelVibration",
    "Saturation",
    "CrossErrors",
    "RunInteraction",
    "RunMetrics",
    "Excursion",
    "InteractionMetrics",
    "error_stats",
    "window_mask",
    "step_metrics",
    "vibration_metrics",
    "saturation_metrics",
    "run_metrics",
    "interaction_metrics",
    "interaction_from_runs",
    "normalized_step_response",
    "response_spread",
    "transient_spread",
]

SETTLING_BAND = 0.02
"""Settling band as a fraction of the step height (2 %)."""

CHANNEL_KEYS: dict[str, ErrorKey] = {"F": "e_f", "x": "e_x"}
"""Error key of each reference channel."""

_COLS = {"F": ("F_ref", "F"), "x": ("x_ref", "x")}
_OTHER: dict[str, Literal["F", "x"]] = {"F": "x", "x": "F"}


class StepLike(Protocol):
    """A reference step event: :class:`pneutrack.scenarios.Step` or anything shaped alike."""

    @property
    def t(self) -> float: ...

    @property
    def channel(self) -> str: ...

    @property
    def height(self) -> float: ...


def error_stats(e: Array) -> ErrorStats:
    """``mean``, ``std`` (ddof 0), ``rms``, ``max_abs`` and sample count ``n`` of ``e``.

    An empty ``e`` gives ``None`` for every statistic and ``n = 0``.
    """
    e = np.asarray(e, dtype=np.float64)
    if e.size == 0:
        return ErrorStats(None, None, None, None, 0)
    return ErrorStats(
        mean=float(np.mean(e)),
        std=float(np.std(e)),
        rms=float(np.sqrt(np.mean(e * e))),
        max_abs=float(np.max(np.abs(e))),
        n=int(e.size),
    )


def window_mask(t: Array, windows: Iterable[tuple[float, float]]) -> BoolArray:
    """Samples with ``t0 <= t < t1`` for any window (a half sample of slack at each end)."""
    t = np.asarray(t, dtype=np.float64)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    m = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        m |= (t >= a - 0.5 * dt) & (t < b - 0.5 * dt)
    return m


def _stats_both(result: SimResult, mask: BoolArray | None = None) -> ChannelStats:
    e_f, e_x = result.errors()
    if mask is not None:
        e_f, e_x = e_f[mask], e_x[mask]
    return ChannelStats(error_stats(e_f), error_stats(e_x))


def _step_window(t_s: float, steps: Sequence[StepLike], channel: str, t_end: float) -> float:
    later = [s.t for s in steps if s.channel == channel and s.t > t_s + 1e-9]
    return min(later) if later else t_end


def step_metrics(
    result: SimResult, steps: Sequence[StepLike], *, band: float = SETTLING_BAND
) -> tuple[StepMetrics, ...]:
    """Overshoot, settling and rise time of every step event (module docstring).

    Parameters
    ----------
    result : SimResult
    steps : sequence of Step
        Reference step events (deviation heights, N or m); zero-height steps are skipped.
    band : float
        Settling band as a fraction of |height| (default 0.02).

    Returns
    -------
    tuple of StepMetrics
        One per step in time order (then channel): overshoot, settling and rise time, the
        peak error in the window, whether the other channel steps at the same instant and,
        when its reference is constant over the window, its largest |e|.
    """
    t = result.t
    if t.size == 0:
        return ()
    Ts = float(t[1] - t[0]) if t.size > 1 else 0.0
    t_end = float(t[-1]) + Ts
    out: list[StepMetrics] = []
    for s in sorted(steps, key=lambda s: (s.t, s.channel)):
        if s.channel not in _COLS:
            raise ValueError(f"step channel {s.channel!r}: allowed 'F', 'x'")
        channel: Literal["F", "x"] = "F" if s.channel == "F" else "x"
        h = float(s.height)
        if h == 0.0 or s.t > t[-1]:
            continue
        rcol, ycol = _COLS[s.channel]
        t1 = _step_window(s.t, steps, s.channel, t_end)
        sel = (t >= s.t - 0.5 * Ts) & (t < t1 - 0.5 * Ts)
        idx = np.flatnonzero(sel)
        if idx.size == 0:
            continue
        tt = t[idx]
        r = result[rcol][idx]
        y = result[ycol][idx]
        e = r - y
        sgn = 1.0 if h > 0 else -1.0
        over = max(0.0, float(np.max(sgn * (y - r))))
        lim = band * abs(h)
        outside = np.flatnonzero(np.abs(e) > lim)
        if outside.size == 0:
            settling: float | None = 0.0
            settled = True
        elif outside[-1] == idx.size - 1:
            settling, settled = None, False
        else:
            settling, settled = float(tt[outside[-1] + 1] - s.t), True
        y_pre = float(result[ycol][max(idx[0] - 1, 0)]) if idx[0] > 0 else float(y[0])
        prog = sgn * (y - y_pre) / abs(h)
        i10 = np.flatnonzero(prog >= 0.1)
        i90 = np.flatnonzero(prog >= 0.9)
        rise = float(tt[i90[0]] - tt[i10[0]]) if (i10.size and i90.size) else None
        other = _OTHER[s.channel]
        simultaneous = any(
            o.channel == other and abs(o.t - s.t) <= 0.5 * Ts and o.height != 0.0 for o in steps
        )
        cross: float | None = None
        orc, oyc = _COLS[other]
        oref = result[orc][idx]
        other_steps = any(o.channel == other and s.t - 0.5 * Ts <= o.t < t1 for o in steps)
        if not other_steps and float(np.ptp(oref)) == 0.0:
            cross = float(np.max(np.abs(oref - result[oyc][idx])))
        out.append(
            StepMetrics(
                t=float(s.t),
                channel=channel,
                height=h,
                window=(float(s.t), float(t1)),
                overshoot=over,
                overshoot_pct=100.0 * over / abs(h),
                settling_time=settling,
                settled=settled,
                band=lim,
                band_pct=100.0 * band,
                rise_time=rise,
                peak_error=float(np.max(np.abs(e))),
                simultaneous=simultaneous,
                cross_max_abs=cross,
            )
        )
    return tuple(out)


def _zero_cross_freq(e: Array, duration: float) -> float:
    if e.size < 3 or duration <= 0:
        return 0.0
    s = np.sign(e)
    s = s[s != 0]
    crossings = int(np.count_nonzero(s[1:] != s[:-1])) if s.size > 1 else 0
    return crossings / 2.0 / duration


def vibration_metrics(
    result: SimResult, windows: Sequence[tuple[float, float]]
) -> ChannelVibration:
    """Peak-to-peak and zero-crossing frequency of the de-meaned error in steady windows.

    Returns
    -------
    ChannelVibration
        Per channel, the window with the largest peak-to-peak; every field ``None`` when
        there is no steady window. ``reference_constant`` says whether that channel's
        reference is constant over the window: only then is the error a vibration about a
        steady state rather than a tracking error.
    """
    t = result.t
    e_f, e_x = result.errors()
    err = {"e_f": e_f, "e_x": e_x}
    refs = {"e_f": result["F_ref"], "e_x": result["x_ref"]}
    out: dict[ErrorKey, Vibration] = {}
    for key in ERROR_KEYS:
        e = err[key]
        best = Vibration()
        for a, b in windows:
            m = window_mask(t, [(a, b)])
            if np.count_nonzero(m) < 3:
                continue
            d = e[m] - np.mean(e[m])
            p2p = float(np.ptp(d))
            if best.p2p is None or p2p > best.p2p:
                best = Vibration(
                    p2p=p2p,
                    freq_hz=_zero_cross_freq(d, b - a),
                    window=(a, b),
                    reference_constant=bool(np.ptp(refs[key][m]) == 0.0),
                )
        out[key] = best
    return ChannelVibration(out["e_f"], out["e_x"])


def saturation_metrics(result: SimResult, u_max: float) -> Saturation:
    """Fraction of samples at the command limit ``u_max`` [V], per valve."""
    lim = u_max * (1.0 - 1e-9)
    n = max(len(result), 1)

    def frac(k: str) -> float:
        return float(np.count_nonzero(np.abs(result[k]) >= lim)) / n

    return Saturation(frac("u_a"), frac("u_b"))


def run_metrics(
    result: SimResult,
    *,
    steps: Sequence[StepLike],
    steady: Sequence[tuple[float, float]],
    scenario: str,
    controller: str,
    plant: str,
    u_max: float,
) -> RunMetrics:
    """Every metric of one run (module docstring), SI units.

    Parameters
    ----------
    result : SimResult
    steps : sequence of Step
        The scenario's reference steps.
    steady : sequence of (t0, t1)
        Steady-state windows [s].
    scenario, controller, plant : str
        Recorded as they are.
    u_max : float
        Valve command limit [V].

    Returns
    -------
    RunMetrics
        ``status`` is ``result.meta['status']`` ('ok' when absent).
    """
    t = result.t
    mask = window_mask(t, steady)
    st = step_metrics(result, steps)
    cross: dict[ErrorKey, float | None] = {"e_f": None, "e_x": None}
    for s in st:
        if s.cross_max_abs is not None:
            k = CHANNEL_KEYS[_OTHER[s.channel]]
            prev = cross[k]
            cross[k] = s.cross_max_abs if prev is None else max(prev, s.cross_max_abs)
    Ts = float(t[1] - t[0]) if t.size > 1 else 0.0
    return RunMetrics(
        scenario=scenario,
        controller=controller,
        plant=plant,
        status=str(result.meta.get("status", "ok")),
        samples=len(result),
        duration=float(t[-1] + Ts) if t.size else 0.0,
        whole=_stats_both(result),
        steady=_stats_both(result, mask),
        steady_windows=tuple((float(a), float(b)) for a, b in steady),
        steps=st,
        vibration=vibration_metrics(result, steady),
        saturation=saturation_metrics(result, u_max),
        interaction=RunInteraction(CrossErrors(cross["e_f"], cross["e_x"])),
    )


def interaction_metrics(
    F_only: SimResult,
    x_only: SimResult,
    *,
    F_height: float,
    x_height: float,
) -> InteractionMetrics:
    """Interaction from the two single-channel step runs (module docstring).

    Parameters
    ----------
    F_only : SimResult
        Run with only the force steps (x_ref constant).
    x_only : SimResult
        Run with only the position steps (F_ref constant).
    F_height, x_height : float
        The base scenario's step heights [N], [m], to express each excursion relative to
        the held channel's own step.

    Returns
    -------
    InteractionMetrics
        ``x_from_F.max_abs`` [m] and ``F_from_x.max_abs`` [N], each also relative to the
        held channel's own step height and per unit of the step that caused it.
    """
    _, ex = F_only.errors()
    ef, _ = x_only.errors()
    mx = float(np.max(np.abs(ex))) if ex.size else float("nan")
    mf = float(np.max(np.abs(ef))) if ef.size else float("nan")
    return _interaction(mx, mf, F_height, x_height)


def _interaction(mx: float, mf: float, F_height: float, x_height: float) -> InteractionMetrics:
    return InteractionMetrics(
        x_from_F=Excursion(mx, mx / abs(x_height), mx / abs(F_height)),
        F_from_x=Excursion(mf, mf / abs(F_height), mf / abs(x_height)),
        F_height=float(F_height),
        x_height=float(x_height),
    )


def interaction_from_runs(F_only: RunMetrics, x_only: RunMetrics) -> InteractionMetrics:
    """:func:`interaction_metrics` from the two runs' metrics instead of their logs.

    The held channel's largest |e| is its whole-run ``max_abs``; the heights are the sums
    of the runs' own step heights (force steps of ``F_only``, position steps of
    ``x_only``), as the step metrics recorded them.

    Raises
    ------
    ValueError
        A run has no step on its channel.
    """
    hf = sum(s.height for s in F_only.steps if s.channel == "F")
    hx = sum(s.height for s in x_only.steps if s.channel == "x")
    if hf == 0.0 or hx == 0.0:
        raise ValueError(
            f"interaction runs {F_only.key} and {x_only.key} need a force and a position step"
        )
    mx, mf = F_only.whole.e_x.max_abs, x_only.whole.e_f.max_abs
    return _interaction(
        float("nan") if mx is None else mx, float("nan") if mf is None else mf, hf, hx
    )


def normalized_step_response(result: SimResult, step: StepLike, horizon: float) -> Array:
    """``(y(t_s + tau) - y(t_s^-)) / h`` for ``0 <= tau < horizon`` on the step's channel."""
    t = result.t
    Ts = float(t[1] - t[0]) if t.size > 1 else 1.0
    k0 = int(round(step.t / Ts))
    n = int(round(horizon / Ts))
    y = result[_COLS[step.channel][1]]
    k0 = min(max(k0, 0), y.size)
    seg = y[k0 : k0 + n]
    y_pre = float(y[k0 - 1]) if k0 > 0 else float(y[0])
    return np.asarray((seg - y_pre) / float(step.height), dtype=np.float64)


def transient_spread(
    runs: Sequence[tuple[SimResult, Sequence[StepLike]]], channel: str, horizon: float = 1.0
) -> float | None:
    """Largest difference between normalized step responses on ``channel`` across runs.

    Every step of ``channel`` in every run is compared with every other over the common
    part of the first ``horizon`` seconds. ``None`` with fewer than two steps.
    """
    return response_spread(
        [
            normalized_step_response(r, s, horizon)
            for r, steps in runs
            for s in steps
            if s.channel == channel and s.height != 0.0
        ]
    )


def response_spread(resp: Sequence[Array]) -> float | None:
    """Largest difference between any two normalized responses over their common length.

    ``None`` with fewer than two responses (see :func:`transient_spread`).
    """
    if len(resp) < 2:
        return None
    worst = 0.0
    for i in range(len(resp)):
        for j in range(i + 1, len(resp)):
            n = min(resp[i].size, resp[j].size)
            if n:
                worst = max(worst, float(np.max(np.abs(resp[i][:n] - resp[j][:n]))))
    return worst
