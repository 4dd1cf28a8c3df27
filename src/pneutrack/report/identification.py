"""What ``pneutrack identify`` shows: measured against re-simulated signals, and its page.

:func:`fit_figure` draws one experiment: the measured x and F against the fit model's, each
segment restarted from the measurements (the segment starts are thin vertical lines), and
the residuals below. :func:`correlation_figure` draws the estimates' correlation matrix.
:func:`identify_html` is the self-contained ``report.html`` (:mod:`pneutrack.report.html`):
the table of estimates, the residuals per experiment, the figures. :func:`write_figures`
writes them as ``fit-<experiment>.png`` and ``correlation.png``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pneutrack.report.figures import REF_COLOR, new_figure, render, style_axes
from pneutrack.report.html import document, png_figure, table
from pneutrack.results import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from pneutrack.identify.fit import FitResult, FitTrace

__all__ = [
    "correlation_figure",
    "figure_name",
    "fit_figure",
    "identify_html",
    "write_figures",
]

MODEL_COLOR = "#1b9e77"
_MODEL_TEXT = {
    "rig": "the rig file's orifice valves with their spools, Stribeck friction",
    "paper": "the paper's linear valve flows, Eqs. (7)-(10), with the rig file's valve "
    "dynamics, a leakage growing with the opening and Stribeck friction",
}


def figure_name(experiment: str) -> str:
    """``fit-<experiment>.png``, the experiment's name made safe for a file name."""
    return "fit-" + re.sub(r"[^A-Za-z0-9._-]+", "_", experiment) + ".png"


def fit_figure(name: str, tr: FitTrace) -> Figure:
    """Measured x and F (solid) against the model's (dashed), and the residuals; the
    chamber pressures below when the log has them."""
    withP = tr.P is not None and tr.P_model is not None
    fig = new_figure(11.0, 9.0 if withP else 6.4, top=0.94, bottom=0.07)
    ratios = [2.0, 1.0, 2.0] if withP else [2.0, 1.0]
    axes = fig.subplots(len(ratios), 2, sharex=True, height_ratios=ratios)
    chans = (
        ("x [mm]", 1e3 * tr.x, 1e3 * tr.x_model),
        ("F [N]", tr.F, tr.F_model),
    )
    for col, (label, meas, model) in enumerate(chans):
        ax, axr = axes[0, col], axes[1, col]
        ax.plot(tr.t, meas, color=REF_COLOR, linewidth=0.9, label="measured")
        ax.plot(tr.t, model, color=MODEL_COLOR, linewidth=0.9, linestyle="--", label="model")
        axr.plot(tr.t, model - meas, color=MODEL_COLOR, linewidth=0.7)
        for t0 in tr.segment_t[1:]:
            for a in (ax, axr):
                a.axvline(t0, color="#cccccc", linewidth=0.4, zorder=0)
        style_axes(ax, label, f"{name}: {label.split(' ')[0]}")
        style_axes(axr, "model − measured", xlabel="t [s]")
        if col == 0:
            ax.legend(loc="best", fontsize=8, frameon=False)
    if tr.P is not None and tr.P_model is not None:
        for col, (cyl, js) in enumerate((("a", (0, 1)), ("b", (2, 3)))):
            ax = axes[2, col]
            for j, ls in zip(js, ("-", ":"), strict=True):
                ch = ("1", "2")[j % 2]
                ax.plot(tr.t, 1e-5 * tr.P[:, j], color=REF_COLOR, lw=0.8, ls=ls,
                        label=f"P_{cyl}{ch} measured")  # fmt: skip
                ax.plot(tr.t, 1e-5 * tr.P_model[:, j], color=MODEL_COLOR, lw=0.8, ls="--",
                        label=f"P_{cyl}{ch} model")  # fmt: skip
            style_axes(ax, "P [bar abs]", f"cylinder {cyl}: chamber pressures", xlabel="t [s]")
            ax.legend(loc="best", fontsize=7, frameon=False, ncol=2)
    return fig


def correlation_figure(r: FitResult) -> Figure:
    """The correlation matrix of the estimates as a coloured grid with its values."""
    n = len(r.names)
    fig = new_figure(1.0 + 0.62 * n, 0.8 + 0.55 * n, top=0.97, bottom=0.16)
    ax = fig.add_subplot(1, 1, 1)
    c = np.where(np.isfinite(r.correlation), r.correlation, 0.0)
    ax.imshow(c, vmin=-1.0, vmax=1.0, cmap="RdBu_r")
    ax.set_xticks(range(n), r.names, rotation=60, fontsize=8)
    ax.set_yticks(range(n), r.names, fontsize=8)
    for i in range(n):
        for j in range(n):
            ax.text(j, i, f"{c[i, j]:.2f}", ha="center", va="center", fontsize=7,
                    color="white" if abs(c[i, j]) > 0.6 else "black")  # fmt: skip
    return fig


def _figures(r: FitResult) -> dict[str, bytes]:
    out = {figure_name(k): render(fit_figure(k, tr), ("png",))["png"] for k, tr in r.traces.items()}
    out["correlation.png"] = render(correlation_figure(r), ("png",))["png"]
    return out


def write_figures(out: str | Path, r: FitResult) -> dict[str, bytes]:
    """Write every figure of :func:`identify_html` into ``out`` atomically; their PNGs."""
    figs = _figures(r)
    for name, png in figs.items():
        atomic_write_bytes(Path(out) / name, png)
    return figs


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def identify_html(
    r: FitResult, sources: Sequence[str], which: Mapping[str, str], figures: Mapping[str, bytes]
) -> str:
    """``report.html``: the estimates (``which``: the experiment that determines each),
    the residuals, and ``figures`` (from :func:`write_figures`) embedded."""
    rows = []
    for i, name in enumerate(r.names):
        v = float(r.estimate[i])
        rel = float(r.stderr[i]) / abs(v) if v else math.inf
        rows.append([
            name, _fmt(float(r.base[i])), _fmt(v), f"{float(r.stderr[i]):.2g}",
            f"{100 * rel:.2g} %" if math.isfinite(rel) and not name.startswith("u_off") else "",
            "yes" if r.identified[i] else f"NO: run {which.get(name, '?')}",
        ])  # fmt: skip
    res_rows = [
        [k, f"{1e3 * v['x']:.3f}", f"{v['F']:.2f}", f"{1e-3 * v['P']:.2f}" if "P" in v else "—"]
        for k, v in r.rms.items()
    ]
    body = [
        "<h1>Rig identification</h1>",
        f'<p class="muted">From: {", ".join(sources)}. Fit model: <b>{r.model}</b>, '
        f"{_MODEL_TEXT.get(r.model, r.model)}. {r.nfev} evaluations, {r.seconds:.1f} s; "
        f"optimizer: {r.message}</p>",
        "<h2>Estimates</h2>",
        '<p class="muted">Standard errors from the Jacobian at the solution; they cover the '
        "sensor noise only, not a model that differs from the rig. A parameter whose relative "
        "standard error exceeds 50 % is not determined by the data and keeps the base file's "
        "value in rig.toml.</p>",
        table(["parameter", "base", "estimate", "std error", "relative", "identified"], rows),
        "<h2>Residuals</h2>",
        table(["experiment", "RMS x [mm]", "RMS F [N]", "RMS P [kPa]"], res_rows),
        "<h2>Measured against re-simulated</h2>",
        '<p class="muted">Each log is cut into segments (thin vertical lines), each started '
        "from the measurements and run with the logged valve commands.</p>",
    ]
    for k in r.traces:
        png = figures.get(figure_name(k))
        if png is not None:
            body.append(png_figure(png, f"{k}: measured and model", k))
    if "correlation.png" in figures:
        body += [
            "<h2>Correlation of the estimates</h2>",
            png_figure(figures["correlation.png"], "correlation matrix"),
        ]
    body.append(
        '<p class="muted">Generated by <code>pneutrack identify</code> (docs/identify.md).</p>'
    )
    return document("pneutrack: rig identification", body)
