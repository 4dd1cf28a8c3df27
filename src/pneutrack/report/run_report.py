"""Report of one run directory, as written by ``pneutrack simulate`` or ``pneutrack run``.

:func:`rebuild_run` reads the directory (:func:`pneutrack.report.run_dir.load_run_dir`),
without simulating, and writes next to its files::

    DIR/metrics.json          pneutrack.metrics.run_metrics of the log, plus RUN_KEYS
    DIR/figure.png|svg        the paper-like run figure (pneutrack.report.figures.run_figure)
    DIR/report.html           self-contained page (the style of pneutrack.report.html)

This module renders the :class:`~pneutrack.report.run_dir.RunReport` (text for a terminal,
HTML); what a partial run's metrics are and where the timing comes from is documented in
:mod:`pneutrack.report.run_dir`. Nothing here plots at import time: figures are drawn by
:mod:`pneutrack.report.figures`, imported inside :func:`rebuild_run`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

from pneutrack._types import ENDED_DIVERGED, ENDED_ERROR, ENDED_RIG_FAULT, JSON, ending_of
from pneutrack.errors import ParameterError
from pneutrack.metrics import ChannelStats, RunMetrics
from pneutrack.report.html import _e, _img, document, table
from pneutrack.report.markdown import TERMINAL_WIDTH, format_text_table
from pneutrack.report.run_dir import (
    RUN_KEYS,
    RunDir,
    RunReport,
    Timing,
    Trip,
    is_run_dir,
    load_run_dir,
    run_dir_metrics,
    run_report,
)
from pneutrack.results import atomic_write_text, read_json, write_json

__all__ = [
    "RUN_KEYS",
    "RunDir",
    "RunReport",
    "is_run_dir",
    "load_run_dir",
    "run_dir_metrics",
    "rebuild_run",
    "render_run_html",
    "text_summary",
]


def _draw(run: RunDir, s: RunReport, svg: bool = False) -> str:
    from pneutrack.report import figures as fg

    title = s.title
    if s.partial:
        title += f" — {_state(s)}, {s.duration_recorded:.3f} of {s.duration_planned:.3f} s"
    fig = fg.run_figure(run.result, title=title, controller=s.controller, steady=s.steady_kept,
                        u_max=s.u_max)  # fmt: skip
    if s.trip is not None and s.trip.t is not None:
        for ax in fig.axes:
            ax.axvline(float(s.trip.t), color="#b3261e", ls=":", lw=1.2)
    fg.save(fig, run.path / "figure", svg=svg)
    return "figure.png"


def rebuild_run(path: str | Path, *, figures: bool = True, svg: bool = False) -> RunReport:
    """Rebuild ``metrics.json``, the figure and ``report.html`` of one run directory.

    Parameters
    ----------
    path : path
        A run directory (:func:`is_run_dir`).
    figures : bool
        Draw ``figure.png|svg``; otherwise an existing ``figure.png`` is embedded as is.

    Returns
    -------
    RunReport
        What the report shows: the metrics, how the run ended, whether it is partial and
        why, timing, interlocks and trip (rig runs), provenance.

    Raises
    ------
    ParameterError, ScenarioError
        See :func:`load_run_dir`.
    """
    run = load_run_dir(path)
    mpath = run.path / "metrics.json"
    kept: dict[str, JSON] = {}
    if mpath.is_file():
        # Keep what others stored beside (a reproduce tree's group, variant, ...).
        try:
            old = read_json(mpath)
        except ParameterError:
            old = {}
        if isinstance(old, dict):
            kept = old
    m = run_dir_metrics(run, kept)
    write_json(mpath, m.to_dict())
    summary = run_report(run, m)
    if figures and len(run.result) > 0:
        summary = replace(summary, figure=_draw(run, summary, svg))
    elif (run.path / "figure.png").is_file():
        summary = replace(summary, figure="figure.png")
    atomic_write_text(run.path / "report.html", render_run_html(summary))
    return summary


# ---------------------------------------------------------------- tables (mm and N)


def _f(v: float | None, scale: float = 1.0, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "–"
    return f"{scale * v:.{digits}f}"


METRIC_HEADER = ("quantity", "over", "force e_f [N]", "position e_x [mm]")


def metric_rows(m: RunMetrics) -> list[list[str]]:
    """The error statistics of one run, force in N and position in mm."""
    w, s, v = m.whole, m.steady, m.vibration

    def pair(d: ChannelStats, key: str, fd: int = 3, xd: int = 3) -> list[str]:
        return [_f(getattr(d.e_f, key), 1.0, fd), _f(getattr(d.e_x, key), 1e3, xd)]

    steady = "steady windows"
    rows = [
        ["RMS", "whole run", *pair(w, "rms")],
        ["max |e|", "whole run", *pair(w, "max_abs", 2, 3)],
        ["mean", steady, *pair(s, "mean")],
        ["std", steady, *pair(s, "std")],
        ["RMS", steady, *pair(s, "rms")],
        ["samples", steady, str(s.e_f.n), str(s.e_x.n)],
        ["vibration peak-to-peak", steady, _f(v.e_f.p2p), _f(v.e_x.p2p, 1e3)],
        [
            "vibration frequency [Hz]", steady,
            _f(v.e_f.freq_hz, 1.0, 2), _f(v.e_x.freq_hz, 1.0, 2),
        ],
    ]  # fmt: skip
    return rows


STEP_HEADER = (
    "t [s]", "channel", "height", "overshoot", "settling [s]", "rise [s]", "peak |e|",
)  # fmt: skip


def step_rows(m: RunMetrics) -> list[list[str]]:
    """One row per step event: heights, overshoot and peak error in N or mm."""
    rows = []
    for st in m.steps:
        scale, unit, d = (1.0, "N", 1) if st.channel == "F" else (1e3, "mm", 3)
        settle = "n.s." if not st.settled else _f(st.settling_time)
        rows.append(
            [
                f"{st.t:.3f}",
                st.channel,
                f"{scale * st.height:+.{d}f} {unit}",
                f"{_f(st.overshoot, scale, d)} {unit} ({st.overshoot_pct:.1f} %)",
                settle,
                _f(st.rise_time),
                f"{_f(st.peak_error, scale, d)} {unit}",
            ]
        )
    return rows


TIMING_HEADER = ("quantity", "unit", "median", "p99", "max")


def timing_rows(tm: Timing) -> list[list[str]]:
    """Lateness and compute time [us] of a rig run."""
    rows = []
    for q, name in ((tm.lateness_us, "lateness"), (tm.compute_us, "compute time")):
        rows.append([name, "us", *(_f(v, 1.0, 1) for v in (q.median, q.p99, q.max))])
    return rows


def _q(v: object) -> str:
    return "?" if v is None else str(v)


def _state(s: RunReport) -> str:
    """'complete', 'partial', or for a manifest still saying running 'in progress' (its
    process alive) or 'not finished' (never 'complete')."""
    if s.unfinished:
        return "in progress" if s.in_progress else "not finished"
    return "partial" if s.partial else "complete"


def _skipped(s: RunReport) -> str:
    """A complete run that served fewer samples than planned skipped late ones."""
    n = s.samples_planned - s.samples
    return f"; {n} late samples skipped" if not s.partial and not s.unfinished and n > 0 else ""


def _ending_line(s: RunReport) -> str:
    state = _state(s)
    state = state if state == "complete" else state.upper()
    return (
        f"{state}, ended: {s.ended}; {s.samples} of {s.samples_planned} samples "
        f"({s.duration_recorded:.3f} of {s.duration_planned:.3f} s){_skipped(s)}"
    )


def _saturation(m: RunMetrics, u_max: float) -> str:
    sat = m.saturation
    return (
        f"valve commands at the ±{u_max:g} V limit: u_a {100 * sat.u_a:.1f} %, "
        f"u_b {100 * sat.u_b:.1f} % of the samples"
    )


def _timing_line(tm: Timing) -> str:
    late, comp = tm.lateness_us, tm.compute_us
    return (
        f"lateness median {_f(late.median, 1, 1)} / p99 {_f(late.p99, 1, 1)} / "
        f"max {_f(late.max, 1, 1)} us; compute median {_f(comp.median, 1, 1)} / "
        f"p99 {_f(comp.p99, 1, 1)} / max {_f(comp.max, 1, 1)} us; "
        f"{_q(tm.overruns)} overruns, {_q(tm.missed_deadlines)} missed deadlines"
    )


def text_summary(s: RunReport) -> str:
    """The run's summary for a terminal (mm and N)."""
    m = s.metrics.metrics
    lines = [
        f"{s.title} / {s.controller} / {s.where}: {_ending_line(s)}",
        *[f"  {r}" if r == s.unfinished else f"  partial: {r}" for r in s.partial_reasons],
        "",
        format_text_table(METRIC_HEADER, metric_rows(m), TERMINAL_WIDTH),
    ]
    if m.steps:
        lines += ["", format_text_table(STEP_HEADER, step_rows(m), TERMINAL_WIDTH)]
    lines += ["", _saturation(m, s.u_max)]
    if s.steady_skipped:
        lines.append("steady windows beyond the end, skipped: " + _windows(s.steady_skipped))
    if s.steady_clipped:
        lines.append(
            f"steady windows clipped at {s.duration_recorded:.3f} s: " + _windows(s.steady_clipped)
        )
    if s.timing is not None:
        void = " (fake clock: timing void)" if s.fake_clock else ""
        lines.append(f"timing: {_timing_line(s.timing)}{void}")
    if s.trip is not None:
        lines.append(f"trip: {_trip_message(s.trip)}")
    return "\n".join(lines)


def _windows(ws: Sequence[tuple[float, float]]) -> str:
    return ", ".join(f"[{a:g}, {b:g}] s" for a, b in ws)


def _trip_message(trip: Trip) -> str:
    if trip.message:
        return trip.message
    return f"interlock {trip.interlock} tripped at t = {_q(trip.t)} s"


# ---------------------------------------------------------------- HTML


def _ending_box(s: RunReport) -> str:
    cls = "partly" if s.partial else "agrees"
    if s.trip is not None or ending_of(s.ended) in (ENDED_RIG_FAULT, ENDED_ERROR, ENDED_DIVERGED):
        cls = "disagrees"
    verdict = "Partial run" if s.partial else "Complete run"
    if s.unfinished:
        verdict = "Run in progress" if s.in_progress else "Run not finished"
        cls = "partly" if s.in_progress else "disagrees"
    reasons = "".join(f"<li>{_e(r)}</li>" for r in s.partial_reasons)
    notes = ""
    if s.partial:
        notes = (
            '<p class="muted">Metrics are over the recorded samples, as for the scenario cut '
            "to the recorded duration: steady windows beyond the end are skipped, a window "
            "that straddles it is clipped, steps after it have no step metrics.</p>"
        )
    return (
        f'<div class="claim {cls}" id="ending"><p><span class="verdict">{verdict}</span> — '
        f"ended: {_e(s.ended)}; {s.samples} of {s.samples_planned} samples "
        f"({s.duration_recorded:.3f} of {s.duration_planned:.3f} s){_e(_skipped(s))}.</p>"
        f"<ul>{reasons}</ul>{notes}</div>"
    )


def _interlocks_html(s: RunReport) -> list[str]:
    ilk, trip = s.interlocks, s.trip
    parts = ['<h2 id="interlocks">Interlocks</h2>']
    if trip is not None:
        vals = "".join(f"<li>{_e(k)} = {_e(v)}</li>" for k, v in trip.values.items())
        parts.append(
            f'<div class="claim disagrees" id="trip"><p><span class="verdict">Tripped: '
            f"{_e(trip.interlock)}</span> — {_e(_trip_message(trip))}</p>"
            f"<ul>{vals}</ul></div>"
        )
    elif ilk is not None:
        parts.append("<p>No interlock tripped.</p>")
    else:
        parts.append('<p class="muted">The manifest holds no interlock record.</p>')
    if ilk is not None:
        if ilk.config:
            parts.append(table(("limit", "value"), [[k, str(v)] for k, v in ilk.config.items()]))
        if ilk.ref_limited_samples is not None:
            parts.append(
                f'<p class="muted">Samples changed by the reference rate limiter: '
                f"{_e(ilk.ref_limited_samples)}.</p>"
            )
    b = s.backend
    if b is not None:
        ev = b.events
        items = "".join(
            "<li>" + _e(", ".join(f"{k}: {v}" for k, v in e.items())) + "</li>"
            for e in ev
            if isinstance(e, Mapping)
        )
        cnt = ", ".join(f"{k} = {v}" for k, v in b.counters.items())
        parts.append(
            f"<details><summary>Back-end {_e(b.name)}: lifecycle events "
            f"({len(ev)})</summary><ol>{items}</ol>"
            + (f'<p class="muted">Counters: {_e(cnt)}.</p>' if cnt else "")
            + "</details>"
        )
    return parts


def render_run_html(s: RunReport) -> str:
    """The run's report as one self-contained HTML string (figure read from ``s.dir``)."""
    from pneutrack.report.figures import LABELS

    d = s.dir
    m = s.metrics.metrics
    label = LABELS.get(s.controller, s.controller)
    title = f"{s.title} — {label} — {s.where}"
    b = s.backend
    what = (
        f"Real-time run on back-end <b>{_e(b.name)}</b>"
        if s.kind == "rig run" and b is not None
        else f"Simulation on the <b>{_e(s.plant)}</b> plant"
    )
    desc = f"{_e(s.description)}. " if s.description else ""
    truth = ""
    if b is not None and b.true_outputs not in (None, "plant"):
        truth = f" This back-end has no true outputs: {_e(b.true_outputs)}."
    parts = [
        f"<h1>{_e(title)}</h1>",
        f'<p class="muted">{desc}{what}. Errors e = reference − true '
        f"output, in mm and N; steady statistics over the scenario's steady-state windows "
        f"(shaded in the figure); settling within a 2 % band of the step height.{truth}</p>",
        _ending_box(s),
        '<h2 id="metrics">Metrics</h2>',
        table(METRIC_HEADER, metric_rows(m)),
    ]
    if m.steps:
        parts += ["<h3>Steps</h3>", table(STEP_HEADER, step_rows(m))]
    win = _windows(s.steady_kept) if s.steady_kept else "none"
    parts.append(
        f'<p class="muted">{_e(_saturation(m, s.u_max))}. Steady windows: {_e(win)}.'
        + (
            f" Skipped (beyond the end): {_e(_windows(s.steady_skipped))}."
            if s.steady_skipped
            else ""
        )
        + (
            f" Clipped at {s.duration_recorded:.3f} s: {_e(_windows(s.steady_clipped))}."
            if s.steady_clipped
            else ""
        )
        + "</p>"
    )
    parts.append('<h2 id="figure">Figure</h2>')
    if s.figure is not None:
        cap = "References solid, responses dashed; steady-state windows shaded."
        if s.trip is not None:
            cap += " Dotted red line: the interlock trip."
        parts.append(_img(d / s.figure, f"{s.scenario} {s.controller}", cap))
    else:
        parts.append('<p class="muted">No figure: the log holds no sample.</p>')
    tm = s.timing
    if tm is not None:
        src = "" if s.timing_source == "manifest" else " (recomputed from the log)"
        Ts = tm.Ts if tm.Ts is not None else s.Ts
        parts += [
            f'<h2 id="timing">Timing{_e(src)}</h2>',
            table(TIMING_HEADER, timing_rows(tm)),
            f"<p>Overruns: {_e(_q(tm.overruns))}; missed deadlines: "
            f"{_e(_q(tm.missed_deadlines))}; over {_e(_q(tm.samples))} samples "
            f"of Ts = {1e3 * Ts:g} ms.</p>",
        ]
        if s.fake_clock:
            parts.append(
                '<p class="muted">Fake clock (<code>--fast</code>): the loop ran as fast as '
                "possible, so lateness is zero by construction and these statistics say "
                "nothing about real-time behaviour.</p>"
            )
    if s.kind == "rig run":
        parts += _interlocks_html(s)
    prov = "".join(
        f"<li>{_e(k)}: <code>{_e(_prov(v))}</code></li>" for k, v in s.provenance.items()
    )
    parts += [
        '<h2 id="provenance">Provenance</h2>',
        f"<ul>{prov}</ul>",
        '<p class="muted">Rebuild with <code>pneutrack report DIR</code>.</p>',
    ]
    return document(f"pneutrack: {title}", parts)


def _prov(v: JSON) -> str:
    """A provenance value: a command line joined by spaces, anything else as text."""
    return " ".join(str(x) for x in v) if isinstance(v, list) else str(v)
