"""Tracking metrics of a closed-loop run: error statistics, step responses, interaction.

Everything here reads a :class:`~pneutrack.results.SimResult` (true outputs, SI units) and a
scenario's step events and steady-state windows, and returns plain dicts (JSON ready, SI).
Nothing here plots or touches the filesystem.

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
    band of that channel's own step"). :func:`interaction_metrics` computes it.
    In an ordinary run the ``interaction`` entry is filled only for steps whose other
    reference is constant over the step's window (none of the paper's figures).
transient invariance
    :func:`transient_spread`: the largest difference between step responses normalized by
    their heights, ``(y(t_s + tau) - y(t_s)) / h``, over the first ``horizon`` seconds of
    each step on a channel. 0 for a linear loop; the paper claims it is ~0 for the proposed
    controller ("the transient does not change with the reference") and not for P.

References
----------
Paper, Section 5 and Figs. 7-10; NOTES.md, "What the paper reports".
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from pneutrack.results import SimResult

__all__ = [
    "SETTLING_BAND",
    "CHANNEL_KEYS",
    "StepLike",
    "error_stats",
    "window_mask",
    "step_metrics",
    "vibration_metrics",
    "saturation_metrics",
    "run_metrics",
    "interaction_metrics",
    "normalized_step_response",
    "transient_spread",
]

Array = NDArray[np.float64]

SETTLING_BAND = 0.02
"""Settling band as a fraction of the step height (2 %)."""

CHANNEL_KEYS = {"F": "e_f", "x": "e_x"}
"""Error key of each reference channel."""

_COLS = {"F": ("F_ref", "F"), "x": ("x_ref", "x")}
_OTHER = {"F": "x", "x": "F"}


class StepLike(Protocol):
    """A reference step event: :class:`pneutrack.scenarios.Step` or anything shaped alike."""

    @property
    def t(self) -> float: ...

    @property
    def channel(self) -> str: ...

    @property
    def height(self) -> float: ...


def error_stats(e: Array) -> dict[str, float | int | None]:
    """``mean``, ``std`` (ddof 0), ``rms``, ``max_abs`` and sample count ``n`` of ``e``.

    An empty ``e`` gives ``None`` for every statistic and ``n = 0``.
    """
    e = np.asarray(e, dtype=np.float64)
    if e.size == 0:
        return {"mean": None, "std": None, "rms": None, "max_abs": None, "n": 0}
    return {
        "mean": float(np.mean(e)),
        "std": float(np.std(e)),
        "rms": float(np.sqrt(np.mean(e * e))),
        "max_abs": float(np.max(np.abs(e))),
        "n": int(e.size),
    }


def window_mask(t: Array, windows: Iterable[tuple[float, float]]) -> NDArray[np.bool_]:
    """Samples with ``t0 <= t < t1`` for any window (a half sample of slack at each end)."""
    t = np.asarray(t, dtype=np.float64)
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    m = np.zeros(t.shape, dtype=bool)
    for a, b in windows:
        m |= (t >= a - 0.5 * dt) & (t < b - 0.5 * dt)
    return m


def _errors(result: SimResult) -> dict[str, Array]:
    e_f, e_x = result.errors()
    return {"e_f": e_f, "e_x": e_x}


def _stats_both(err: Mapping[str, Array], mask: NDArray[np.bool_] | None = None) -> dict[str, Any]:
    return {k: error_stats(v if mask is None else v[mask]) for k, v in err.items()}


def _step_window(t_s: float, steps: Sequence[StepLike], channel: str, t_end: float) -> float:
    later = [s.t for s in steps if s.channel == channel and s.t > t_s + 1e-9]
    return min(later) if later else t_end


def step_metrics(
    result: SimResult, steps: Sequence[StepLike], *, band: float = SETTLING_BAND
) -> list[dict[str, Any]]:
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
    list of dict
        Per step: ``t``, ``channel``, ``height``, ``window`` [t_s, t_end], ``overshoot``,
        ``overshoot_pct``, ``settling_time``, ``settled``, ``band``, ``rise_time``,
        ``peak_error`` (max |e| in the window), ``simultaneous`` (another channel steps at
        the same instant) and ``cross_max_abs`` (max |e| of the other channel over the
        window, only when its reference is constant there and it has no step, else None).
    """
    t = result.t
    if t.size == 0:
        return []
    Ts = float(t[1] - t[0]) if t.size > 1 else 0.0
    t_end = float(t[-1]) + Ts
    out: list[dict[str, Any]] = []
    for s in sorted(steps, key=lambda s: (s.t, s.channel)):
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
            {
                "t": float(s.t),
                "channel": s.channel,
                "height": h,
                "window": [float(s.t), float(t1)],
                "overshoot": over,
                "overshoot_pct": 100.0 * over / abs(h),
                "settling_time": settling,
                "settled": settled,
                "band": lim,
                "band_pct": 100.0 * band,
                "rise_time": rise,
                "peak_error": float(np.max(np.abs(e))),
                "simultaneous": simultaneous,
                "cross_max_abs": cross,
            }
        )
    return out


def _zero_cross_freq(e: Array, duration: float) -> float:
    if e.size < 3 or duration <= 0:
        return 0.0
    s = np.sign(e)
    s = s[s != 0]
    crossings = int(np.count_nonzero(s[1:] != s[:-1])) if s.size > 1 else 0
    return crossings / 2.0 / duration


def vibration_metrics(result: SimResult, windows: Sequence[tuple[float, float]]) -> dict[str, Any]:
    """Peak-to-peak and zero-crossing frequency of the de-meaned error in steady windows.

    Returns
    -------
    dict
        ``{"e_f": {"p2p", "freq_hz", "window", "reference_constant"}, "e_x": {...}}``; the
        window with the largest peak-to-peak per channel; ``None`` values when there is no
        steady window. ``reference_constant`` says whether that channel's reference is
        constant over the window: only then is the error a vibration about a steady state
        rather than a tracking error.
    """
    t = result.t
    err = _errors(result)
    refs = {"e_f": result["F_ref"], "e_x": result["x_ref"]}
    out: dict[str, Any] = {}
    for key, e in err.items():
        best: dict[str, Any] = {
            "p2p": None,
            "freq_hz": None,
            "window": None,
            "reference_constant": None,
        }
        for a, b in windows:
            m = window_mask(t, [(a, b)])
            if np.count_nonzero(m) < 3:
                continue
            d = e[m] - np.mean(e[m])
            p2p = float(np.ptp(d))
            if best["p2p"] is None or p2p > best["p2p"]:
                best = {
                    "p2p": p2p,
                    "freq_hz": _zero_cross_freq(d, b - a),
                    "window": [a, b],
                    "reference_constant": bool(np.ptp(refs[key][m]) == 0.0),
                }
        out[key] = best
    return out


def saturation_metrics(result: SimResult, u_max: float) -> dict[str, float]:
    """Fraction of samples at the command limit, per valve: ``{"u_a": .., "u_b": ..}``."""
    lim = u_max * (1.0 - 1e-9)
    n = max(len(result), 1)
    return {k: float(np.count_nonzero(np.abs(result[k]) >= lim)) / n for k in ("u_a", "u_b")}


def run_metrics(
    result: SimResult,
    *,
    steps: Sequence[StepLike],
    steady: Sequence[tuple[float, float]],
    scenario: str,
    controller: str,
    plant: str,
    u_max: float,
) -> dict[str, Any]:
    """Every metric of one run (module docstring), as a JSON-ready dict in SI units.

    Shape::

        {"scenario", "controller", "plant", "status", "samples", "duration",
         "whole":  {"e_f": {"mean", "std", "rms", "max_abs", "n"}, "e_x": {...}},
         "steady": {"e_f": {...}, "e_x": {...}}, "steady_windows": [[t0, t1], ...],
         "steps": [{...}, ...], "vibration": {...}, "saturation": {"u_a", "u_b"},
         "interaction": {"cross_max_abs": {"e_f", "e_x"}, "note"}}
    """
    t = result.t
    err = _errors(result)
    mask = window_mask(t, steady)
    st = step_metrics(result, steps)
    cross: dict[str, float | None] = {"e_f": None, "e_x": None}
    for s in st:
        if s["cross_max_abs"] is not None:
            k = CHANNEL_KEYS[_OTHER[s["channel"]]]
            prev = cross[k]
            cross[k] = s["cross_max_abs"] if prev is None else max(prev, s["cross_max_abs"])
    Ts = float(t[1] - t[0]) if t.size > 1 else 0.0
    return {
        "scenario": scenario,
        "controller": controller,
        "plant": plant,
        "status": str(result.meta.get("status", "ok")),
        "samples": len(result),
        "duration": float(t[-1] + Ts) if t.size else 0.0,
        "whole": _stats_both(err),
        "steady": _stats_both(err, mask),
        "steady_windows": [[float(a), float(b)] for a, b in steady],
        "steps": st,
        "vibration": vibration_metrics(result, steady),
        "saturation": saturation_metrics(result, u_max),
        "interaction": {
            "cross_max_abs": cross,
            "note": "largest |e| of a channel whose reference is constant while the other "
            "steps; None when every step changes both references at once (see the "
            "single-channel interaction runs)",
        },
    }


def interaction_metrics(
    F_only: SimResult,
    x_only: SimResult,
    *,
    F_height: float,
    x_height: float,
) -> dict[str, Any]:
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
    dict
        ``{"x_from_F": {"max_abs" [m], "relative", "per_unit" [m/N]},
        "F_from_x": {"max_abs" [N], "relative", "per_unit" [N/m]}, "F_height", "x_height"}``
        where ``relative = max_abs / |own step height|``.
    """
    _, ex = F_only.errors()
    ef, _ = x_only.errors()
    mx = float(np.max(np.abs(ex))) if ex.size else float("nan")
    mf = float(np.max(np.abs(ef))) if ef.size else float("nan")
    return {
        "x_from_F": {
            "max_abs": mx,
            "relative": mx / abs(x_height),
            "per_unit": mx / abs(F_height),
        },
        "F_from_x": {
            "max_abs": mf,
            "relative": mf / abs(F_height),
            "per_unit": mf / abs(x_height),
        },
        "F_height": float(F_height),
        "x_height": float(x_height),
    }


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
    resp = [
        normalized_step_response(r, s, horizon)
        for r, steps in runs
        for s in steps
        if s.channel == channel and s.height != 0.0
    ]
    if len(resp) < 2:
        return None
    worst = 0.0
    for i in range(len(resp)):
        for j in range(i + 1, len(resp)):
            n = min(resp[i].size, resp[j].size)
            if n:
                worst = max(worst, float(np.max(np.abs(resp[i][:n] - resp[j][:n]))))
    return worst
