"""Report of one run directory, as written by ``pneutrack simulate`` or ``pneutrack run``.

A run directory (:mod:`pneutrack.results`) holds ``rig.toml``, ``scenario.toml``,
``controller.json``, ``log.csv`` and ``manifest.json``. :func:`rebuild_run` reads them,
without simulating, and writes next to them::

    DIR/metrics.json          pneutrack.metrics.run_metrics of the log, plus RUN_KEYS
    DIR/figure.png|svg        the paper-like run figure (pneutrack.report.figures.run_figure)
    DIR/report.html           self-contained page (the style of pneutrack.report.html)

Runs that ended early
---------------------
A run is *partial* when its log holds fewer samples than the scenario plans (a trip, a
Ctrl-C, a rig fault, a diverged simulation, a killed process), or when its manifest does
not say it completed. Its metrics are those of the samples that exist, computed as for the
same scenario cut to the recorded duration T (what :meth:`pneutrack.scenarios.Scenario.
with_duration` does): steady windows that start at or after T are skipped, a window that
straddles T is clipped to it, steps after T have no step metrics. A last log line cut short
(a process killed in the middle of a write; the file then does not end with a newline) is
dropped by :func:`pneutrack.results.read_log_csv`; the report says so.

Real-time runs
--------------
For ``pneutrack run`` directories the report adds the manifest's timing statistics
(lateness and compute time [us], overruns, missed deadlines), the interlocks in force, the
trip record and the back-end's lifecycle events. A run killed before its manifest was
finalised (``status: "running"``) has no timing in its manifest; the statistics are then
recomputed from the log's timing columns (:func:`pneutrack.results.timing_stats`).

Nothing here plots at import time: figures are drawn by :mod:`pneutrack.report.figures`,
imported inside :func:`rebuild_run`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pneutrack.errors import ParameterError
from pneutrack.params import Rig, load_rig
from pneutrack.report.html import _CSP, _CSS, _SCRIPT, _e, _img, _table
from pneutrack.report.markdown import format_text_table
from pneutrack.results import SimResult, atomic_write_text, read_json, read_log_csv, write_json
from pneutrack.scenarios import Scenario, load_scenario

__all__ = [
    "RUN_KEYS",
    "RunDir",
    "is_run_dir",
    "load_run_dir",
    "run_dir_metrics",
    "rebuild_run",
    "render_run_html",
    "text_summary",
]

RUN_KEYS = ("paper_figure", "ended", "partial", "samples_planned", "steady_windows_scenario")
"""Keys :func:`run_dir_metrics` adds to :func:`pneutrack.metrics.run_metrics`'s dict."""

_OK_ENDINGS = ("completed", "ok")
_PROVENANCE = (
    "pneutrack_version", "command", "created_utc", "seed", "method", "anti_windup", "clock",
    "overrun", "scheduling", "wall_time",
)  # fmt: skip
_CUT_ROW = "the last log line was cut short (process killed while writing) and is dropped"


def is_run_dir(path: str | Path) -> bool:
    """True when ``path`` holds ``log.csv`` and ``manifest.json`` (a single run)."""
    p = Path(path)
    return (p / "log.csv").is_file() and (p / "manifest.json").is_file()


@dataclass(frozen=True)
class RunDir:
    """The inputs and the log of one run directory, as read from disk.

    Attributes
    ----------
    path : Path
    manifest : dict
    rig : Rig
        From ``rig.toml``.
    scenario : Scenario
        From ``scenario.toml``.
    result : SimResult
        The log, every column (``pneutrack run`` adds the timing columns); ``meta['status']``
        is the manifest's status.
    cut_row : bool
        A cut-short last line was dropped.
    """

    path: Path
    manifest: dict[str, Any]
    rig: Rig
    scenario: Scenario
    result: SimResult
    cut_row: bool

    @property
    def kind(self) -> str:
        """'rig run' (``pneutrack run``) or 'simulation' (``pneutrack simulate``)."""
        return "rig run" if self.manifest.get("kind") == "rig run" else "simulation"

    @property
    def ended(self) -> str:
        """How the run ended: the manifest's ``ended``, else its ``status``."""
        man = self.manifest
        ended = man.get("ended") or man.get("status") or "unknown"
        if ended == "running":
            return "running (manifest never finalised: the process was killed or crashed)"
        return str(ended)

    @property
    def Ts(self) -> float:
        """Control period [s]."""
        return self.rig.timing.Ts

    @property
    def samples_planned(self) -> int:
        """Samples the scenario asks for (manifest ``samples_planned`` when recorded)."""
        n = self.manifest.get("samples_planned")
        return int(n) if isinstance(n, int) else self.scenario.n_samples(self.rig)

    @property
    def partial(self) -> bool:
        """Fewer samples than planned, or a manifest that does not say it completed."""
        return len(self.result) < self.samples_planned or self.ended not in _OK_ENDINGS

    @property
    def backend(self) -> dict[str, Any] | None:
        """The manifest's back-end record of a rig run (a name only if never finalised)."""
        b = self.manifest.get("backend")
        if isinstance(b, dict):
            return b
        if isinstance(b, str):
            return {"name": b}
        return None


def _read_scenario(path: Path) -> Scenario:
    if not path.exists():
        raise ParameterError(f"{str(path)!r} not found: the run directory is incomplete")
    return load_scenario(path)


def _read_log(path: Path, status: str) -> tuple[SimResult, bool]:
    """The log and whether its last line was cut short (no final newline).

    :func:`pneutrack.results.read_log_csv` drops such a line; it is only noted here.
    """
    res = read_log_csv(path, meta={"status": status})
    with path.open("rb") as fh:
        fh.seek(0, 2)
        if fh.tell() == 0:
            return res, False
        fh.seek(-1, 2)
        return res, fh.read(1) != b"\n"


def load_run_dir(path: str | Path) -> RunDir:
    """Read a run directory (module docstring).

    Raises
    ------
    ParameterError
        A file is missing or unreadable, or the log has no ``t`` column.
    ScenarioError
        ``scenario.toml`` is malformed.
    """
    p = Path(path)
    man = read_json(p / "manifest.json")
    if not isinstance(man, dict):
        raise ParameterError(f"{str(p / 'manifest.json')!r}: not a JSON object")
    rig = load_rig(p / "rig.toml")
    sc = _read_scenario(p / "scenario.toml")
    res, cut = _read_log(p / "log.csv", str(man.get("status", "ok")))
    return RunDir(p, man, rig, sc, res, cut)


def _recorded_duration(run: RunDir) -> float:
    return len(run.result) * run.Ts


def _steady_in_log(run: RunDir) -> tuple[tuple[float, float], ...]:
    """Scenario windows as they are when the run is complete, else cut to the log."""
    if not run.partial:
        return run.scenario.steady
    T = _recorded_duration(run)
    return tuple((a, min(b, T)) for a, b in run.scenario.steady if a < T)


def run_dir_metrics(run: RunDir) -> dict[str, Any]:
    """:func:`pneutrack.metrics.run_metrics` of the log, plus the keys of :data:`RUN_KEYS`.

    Over the samples that exist; for a partial run the steady windows are cut to the
    recorded duration (module docstring). ``status`` is the manifest's.
    """
    from pneutrack.metrics import run_metrics

    man = run.manifest
    m = run_metrics(
        run.result,
        steps=run.scenario.steps,
        steady=_steady_in_log(run),
        scenario=run.scenario.name,
        controller=str(man.get("controller", "?")),
        plant=str(man.get("plant", "?")),
        u_max=run.rig.valve.u_max,
    ).to_dict()
    m["paper_figure"] = run.scenario.paper_figure
    m["ended"] = run.ended
    m["partial"] = run.partial
    m["samples_planned"] = run.samples_planned
    m["steady_windows_scenario"] = [[float(a), float(b)] for a, b in run.scenario.steady]
    return m


def _timing(run: RunDir) -> tuple[dict[str, Any] | None, str]:
    tm = run.manifest.get("timing")
    if isinstance(tm, dict):
        return tm, "manifest"
    from pneutrack._types import LOOP_CHANNELS
    from pneutrack.results import timing_stats

    if run.kind != "rig run" or run.result.channels != LOOP_CHANNELS:
        return None, ""
    realtime = str(run.manifest.get("clock", "")).startswith("monotonic")
    return timing_stats(run.result.data, run.Ts, realtime), "log"


def _partial_reasons(run: RunDir) -> list[str]:
    out = []
    n, N = len(run.result), run.samples_planned
    if n < N:
        out.append(
            f"the log holds {n} of the {N} samples the scenario plans "
            f"({n * run.Ts:.3f} of {N * run.Ts:.3f} s)"
        )
    recorded = run.manifest.get("samples")
    if isinstance(recorded, int) and n < recorded:
        out.append(f"the manifest records {recorded} samples: the log was cut after it was written")
    if run.cut_row:
        out.append(_CUT_ROW)
    if run.ended not in _OK_ENDINGS:
        out.append(f"the run ended: {run.ended}")
    return out


def _run_summary(run: RunDir, metrics: dict[str, Any], figure: str | None) -> dict[str, Any]:
    man = run.manifest
    T = _recorded_duration(run)
    steady = run.scenario.steady
    kept = metrics["steady_windows"]
    skipped = [[a, b] for a, b in steady if a >= T] if run.partial else []
    clipped = [[a, b] for a, b in steady if a < T < b] if run.partial else []
    timing, timing_source = _timing(run)
    ilk = man.get("interlocks") if isinstance(man.get("interlocks"), dict) else None
    trips = list(ilk.get("trips", [])) if ilk else []
    return {
        "dir": str(run.path),
        "kind": run.kind,
        "scenario": run.scenario.name,
        "description": run.scenario.description,
        "paper_figure": run.scenario.paper_figure,
        "controller": metrics["controller"],
        "plant": metrics["plant"],
        "backend": run.backend,
        "ended": run.ended,
        "partial": run.partial,
        "partial_reasons": _partial_reasons(run) if run.partial else [],
        "samples": len(run.result),
        "samples_planned": run.samples_planned,
        "duration_recorded": T,
        "duration_planned": run.samples_planned * run.Ts,
        "Ts": run.Ts,
        "u_max": run.rig.valve.u_max,
        "steady_kept": kept,
        "steady_skipped": skipped,
        "steady_clipped": clipped,
        "metrics": metrics,
        "timing": timing,
        "timing_source": timing_source,
        "interlocks": ilk,
        "trip": trips[0] if trips else None,
        "figure": figure,
        "provenance": {k: man[k] for k in _PROVENANCE if k in man},
    }


def _title(s: dict[str, Any]) -> str:
    return f"{s['scenario']} ({s['paper_figure']})" if s["paper_figure"] else s["scenario"]


def _where(s: dict[str, Any]) -> str:
    """'plant rig' for a simulation, 'back-end sim' for a rig run."""
    if s["kind"] == "rig run" and s["backend"] is not None:
        return f"back-end {s['backend'].get('name', '?')}"
    return f"plant {s['plant']}"


def _draw(run: RunDir, s: dict[str, Any]) -> str:
    from pneutrack.report import figures as fg

    title = _title(s)
    if s["partial"]:
        title += f" — partial, {s['duration_recorded']:.3f} of {s['duration_planned']:.3f} s"
    fig = fg.run_figure(
        run.result, title=title, controller=s["controller"], steady=s["steady_kept"]
    )
    trip = s["trip"]
    if trip is not None and isinstance(trip.get("t"), int | float):
        for ax in fig.axes:
            ax.axvline(float(trip["t"]), color="#b3261e", ls=":", lw=1.2)
    fg.save(fig, run.path / "figure")
    return "figure.png"


def rebuild_run(path: str | Path, *, figures: bool = True) -> dict[str, Any]:
    """Rebuild ``metrics.json``, the figure and ``report.html`` of one run directory.

    Parameters
    ----------
    path : path
        A run directory (:func:`is_run_dir`).
    figures : bool
        Draw ``figure.png|svg``; otherwise an existing ``figure.png`` is embedded as is.

    Returns
    -------
    dict
        The run's summary (what the report shows): ``metrics``, how it ended, whether it
        is partial and why, timing, interlocks and trip (rig runs), provenance.

    Raises
    ------
    ParameterError, ScenarioError
        See :func:`load_run_dir`.
    """
    run = load_run_dir(path)
    m = run_dir_metrics(run)
    mpath = run.path / "metrics.json"
    if mpath.is_file():
        # Keep what others stored beside (a reproduce tree's group, variant, ...).
        try:
            old = read_json(mpath)
        except ParameterError:
            old = {}
        if isinstance(old, dict):
            m = {**{k: v for k, v in old.items() if k not in m}, **m}
    write_json(mpath, m)
    summary = _run_summary(run, m, None)
    if figures and len(run.result) > 0:
        summary["figure"] = _draw(run, summary)
    elif (run.path / "figure.png").is_file():
        summary["figure"] = "figure.png"
    atomic_write_text(run.path / "report.html", render_run_html(summary))
    return summary


# ---------------------------------------------------------------- tables (mm and N)


def _f(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    if v is None or not isinstance(v, int | float) or not math.isfinite(v):
        return "–"
    return f"{scale * v:.{digits}f}"


METRIC_HEADER = ("quantity", "over", "force e_f [N]", "position e_x [mm]")


def metric_rows(m: dict[str, Any]) -> list[list[str]]:
    """The error statistics of one run, force in N and position in mm."""
    w, s, v = m["whole"], m["steady"], m["vibration"]

    def pair(d: dict[str, Any], key: str, fd: int = 3, xd: int = 3) -> list[str]:
        return [_f(d["e_f"][key], 1.0, fd), _f(d["e_x"][key], 1e3, xd)]

    steady = "steady windows"
    rows = [
        ["RMS", "whole run", *pair(w, "rms")],
        ["max |e|", "whole run", *pair(w, "max_abs", 2, 3)],
        ["mean", steady, *pair(s, "mean")],
        ["std", steady, *pair(s, "std")],
        ["RMS", steady, *pair(s, "rms")],
        ["samples", steady, str(s["e_f"]["n"]), str(s["e_x"]["n"])],
        ["vibration peak-to-peak", steady, _f(v["e_f"]["p2p"]), _f(v["e_x"]["p2p"], 1e3)],
        [
            "vibration frequency [Hz]", steady,
            _f(v["e_f"]["freq_hz"], 1.0, 2), _f(v["e_x"]["freq_hz"], 1.0, 2),
        ],
    ]  # fmt: skip
    return rows


STEP_HEADER = (
    "t [s]", "channel", "height", "overshoot", "settling [s]", "rise [s]", "peak |e|",
)  # fmt: skip


def step_rows(m: dict[str, Any]) -> list[list[str]]:
    """One row per step event: heights, overshoot and peak error in N or mm."""
    rows = []
    for st in m["steps"]:
        scale, unit, d = (1.0, "N", 1) if st["channel"] == "F" else (1e3, "mm", 3)
        settle = "n.s." if not st["settled"] else _f(st["settling_time"])
        rows.append(
            [
                f"{st['t']:.3f}",
                st["channel"],
                f"{scale * st['height']:+.{d}f} {unit}",
                f"{_f(st['overshoot'], scale, d)} {unit} ({st['overshoot_pct']:.1f} %)",
                settle,
                _f(st["rise_time"]),
                f"{_f(st['peak_error'], scale, d)} {unit}",
            ]
        )
    return rows


TIMING_HEADER = ("quantity", "unit", "median", "p99", "max")


def timing_rows(tm: dict[str, Any]) -> list[list[str]]:
    """Lateness and compute time [us] of a rig run."""
    rows = []
    for key, name in (("lateness_us", "lateness"), ("compute_us", "compute time")):
        d = tm.get(key) or {}
        rows.append([name, "us", *(_f(d.get(q), 1.0, 1) for q in ("median", "p99", "max"))])
    return rows


def _ending_line(s: dict[str, Any]) -> str:
    state = "PARTIAL" if s["partial"] else "complete"
    return (
        f"{state}, ended: {s['ended']}; {s['samples']} of {s['samples_planned']} samples "
        f"({s['duration_recorded']:.3f} of {s['duration_planned']:.3f} s)"
    )


def _saturation(m: dict[str, Any], u_max: float) -> str:
    sat = m["saturation"]
    return (
        f"valve commands at the ±{u_max:g} V limit: u_a {100 * sat['u_a']:.1f} %, "
        f"u_b {100 * sat['u_b']:.1f} % of the samples"
    )


def _timing_line(tm: dict[str, Any]) -> str:
    late, comp = tm.get("lateness_us") or {}, tm.get("compute_us") or {}
    return (
        f"lateness median {_f(late.get('median'), 1, 1)} / p99 {_f(late.get('p99'), 1, 1)} / "
        f"max {_f(late.get('max'), 1, 1)} us; compute median {_f(comp.get('median'), 1, 1)} / "
        f"p99 {_f(comp.get('p99'), 1, 1)} / max {_f(comp.get('max'), 1, 1)} us; "
        f"{tm.get('overruns', '?')} overruns, {tm.get('missed_deadlines', '?')} missed deadlines"
    )


def _fake_clock(s: dict[str, Any], tm: dict[str, Any]) -> bool:
    return tm.get("clock") == "fake" or str(s["provenance"].get("clock", "")).startswith("fake")


def text_summary(s: dict[str, Any]) -> str:
    """The run's summary for a terminal (mm and N)."""
    m = s["metrics"]
    lines = [
        f"{_title(s)} / {s['controller']} / {_where(s)}: {_ending_line(s)}",
        *[f"  partial: {r}" for r in s["partial_reasons"]],
        "",
        format_text_table(METRIC_HEADER, metric_rows(m)),
    ]
    if m["steps"]:
        lines += ["", format_text_table(STEP_HEADER, step_rows(m))]
    lines += ["", _saturation(m, s["u_max"])]
    if s["steady_skipped"]:
        lines.append("steady windows beyond the end, skipped: " + _windows(s["steady_skipped"]))
    if s["steady_clipped"]:
        lines.append(
            f"steady windows clipped at {s['duration_recorded']:.3f} s: "
            + _windows(s["steady_clipped"])
        )
    tm = s["timing"]
    if tm is not None:
        void = " (fake clock: timing void)" if _fake_clock(s, tm) else ""
        lines.append(f"timing: {_timing_line(tm)}{void}")
    if s["trip"] is not None:
        lines.append(f"trip: {_trip_message(s['trip'])}")
    return "\n".join(lines)


def _windows(ws: Sequence[Sequence[float]]) -> str:
    return ", ".join(f"[{a:g}, {b:g}] s" for a, b in ws)


def _trip_message(trip: dict[str, Any]) -> str:
    if trip.get("message"):
        return str(trip["message"])
    return f"interlock {trip.get('interlock', '?')} tripped at t = {trip.get('t', '?')} s"


# ---------------------------------------------------------------- HTML


def _ending_box(s: dict[str, Any]) -> str:
    cls = "partly" if s["partial"] else "agrees"
    if s["trip"] is not None or str(s["ended"]).startswith(("rig fault", "error", "diverged")):
        cls = "disagrees"
    verdict = "Partial run" if s["partial"] else "Complete run"
    reasons = "".join(f"<li>{_e(r)}</li>" for r in s["partial_reasons"])
    notes = ""
    if s["partial"]:
        notes = (
            '<p class="muted">Metrics are over the recorded samples, as for the scenario cut '
            "to the recorded duration: steady windows beyond the end are skipped, a window "
            "that straddles it is clipped, steps after it have no step metrics.</p>"
        )
    return (
        f'<div class="claim {cls}" id="ending"><p><span class="verdict">{verdict}</span> — '
        f"ended: {_e(s['ended'])}; {s['samples']} of {s['samples_planned']} samples "
        f"({s['duration_recorded']:.3f} of {s['duration_planned']:.3f} s).</p>"
        f"<ul>{reasons}</ul>{notes}</div>"
    )


def _interlocks_html(s: dict[str, Any]) -> list[str]:
    ilk, trip = s["interlocks"], s["trip"]
    parts = ['<h2 id="interlocks">Interlocks</h2>']
    if trip is not None:
        vals = "".join(f"<li>{_e(k)} = {_e(v)}</li>" for k, v in (trip.get("values") or {}).items())
        parts.append(
            f'<div class="claim disagrees" id="trip"><p><span class="verdict">Tripped: '
            f"{_e(trip.get('interlock', '?'))}</span> — {_e(_trip_message(trip))}</p>"
            f"<ul>{vals}</ul></div>"
        )
    elif ilk is not None:
        parts.append("<p>No interlock tripped.</p>")
    else:
        parts.append('<p class="muted">The manifest holds no interlock record.</p>')
    if ilk is not None:
        cfg = ilk.get("config") or {}
        if cfg:
            parts.append(_table(("limit", "value"), [[k, str(v)] for k, v in cfg.items()]))
        if "ref_limited_samples" in ilk:
            parts.append(
                f'<p class="muted">Samples changed by the reference rate limiter: '
                f"{_e(ilk['ref_limited_samples'])}.</p>"
            )
    b = s["backend"]
    if b is not None:
        ev = b.get("events") or []
        items = "".join(
            "<li>" + _e(", ".join(f"{k}: {v}" for k, v in e.items())) + "</li>"
            for e in ev
            if isinstance(e, dict)
        )
        counters = b.get("counters") or {}
        cnt = ", ".join(f"{k} = {v}" for k, v in counters.items())
        parts.append(
            f"<details><summary>Back-end {_e(b.get('name', '?'))}: lifecycle events "
            f"({len(ev)})</summary><ol>{items}</ol>"
            + (f'<p class="muted">Counters: {_e(cnt)}.</p>' if cnt else "")
            + "</details>"
        )
    return parts


def render_run_html(s: dict[str, Any]) -> str:
    """The run's report as one self-contained HTML string (figure read from ``s['dir']``)."""
    from pneutrack.report.figures import LABELS

    d = Path(s["dir"])
    m = s["metrics"]
    label = LABELS.get(s["controller"], s["controller"])
    title = f"{_title(s)} — {label} — {_where(s)}"
    b = s["backend"]
    what = (
        f"Real-time run on back-end <b>{_e(b.get('name', '?'))}</b>"
        if s["kind"] == "rig run" and b is not None
        else f"Simulation on the <b>{_e(s['plant'])}</b> plant"
    )
    desc = f"{_e(s['description'])}. " if s["description"] else ""
    truth = ""
    if b is not None and b.get("true_outputs") not in (None, "plant"):
        truth = f" This back-end has no true outputs: {_e(b['true_outputs'])}."
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">',
        f"<title>pneutrack: {_e(title)}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        f'<p class="muted">{desc}{what}. Errors e = reference − true '
        f"output, in mm and N; steady statistics over the scenario's steady-state windows "
        f"(shaded in the figure); settling within a 2 % band of the step height.{truth}</p>",
        _ending_box(s),
        '<h2 id="metrics">Metrics</h2>',
        _table(METRIC_HEADER, metric_rows(m)),
    ]
    if m["steps"]:
        parts += ["<h3>Steps</h3>", _table(STEP_HEADER, step_rows(m))]
    win = _windows(s["steady_kept"]) if s["steady_kept"] else "none"
    parts.append(
        f'<p class="muted">{_e(_saturation(m, s["u_max"]))}. Steady windows: {_e(win)}.'
        + (
            f" Skipped (beyond the end): {_e(_windows(s['steady_skipped']))}."
            if s["steady_skipped"]
            else ""
        )
        + (
            f" Clipped at {s['duration_recorded']:.3f} s: {_e(_windows(s['steady_clipped']))}."
            if s["steady_clipped"]
            else ""
        )
        + "</p>"
    )
    parts.append('<h2 id="figure">Figure</h2>')
    if s["figure"] is not None:
        cap = "References solid, responses dashed; steady-state windows shaded."
        if s["trip"] is not None:
            cap += " Dotted red line: the interlock trip."
        parts.append(_img(d / s["figure"], f"{s['scenario']} {s['controller']}", cap))
    else:
        parts.append('<p class="muted">No figure: the log holds no sample.</p>')
    tm = s["timing"]
    if tm is not None:
        src = "" if s["timing_source"] == "manifest" else " (recomputed from the log)"
        parts += [
            f'<h2 id="timing">Timing{_e(src)}</h2>',
            _table(TIMING_HEADER, timing_rows(tm)),
            f"<p>Overruns: {_e(tm.get('overruns', '?'))}; missed deadlines: "
            f"{_e(tm.get('missed_deadlines', '?'))}; over {_e(tm.get('samples', '?'))} samples "
            f"of Ts = {1e3 * float(tm.get('Ts', s['Ts'])):g} ms.</p>",
        ]
        if _fake_clock(s, tm):
            parts.append(
                '<p class="muted">Fake clock (<code>--fast</code>): the loop ran as fast as '
                "possible, so lateness is zero by construction and these statistics say "
                "nothing about real-time behaviour.</p>"
            )
    if s["kind"] == "rig run":
        parts += _interlocks_html(s)
    prov = "".join(
        f"<li>{_e(k)}: <code>{_e(' '.join(v) if isinstance(v, list) else v)}</code></li>"
        for k, v in s["provenance"].items()
    )
    parts += [
        '<h2 id="provenance">Provenance</h2>',
        f"<ul>{prov}</ul>",
        '<p class="muted">Rebuild with <code>pneutrack report DIR</code>.</p>',
        f"<script>{_SCRIPT}</script>",
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"
