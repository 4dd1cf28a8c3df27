"""A sweep's ``report.html``: one self-contained page (figures embedded as PNG).

What it shows, per controller and scenario: the headline table (completed share, median
and 5-95 % of the main metrics, the share of samples whose linearization is stable with the
controller), the parameter that drives each metric most (Spearman's rank correlation), the
histograms of the main metrics, and the envelopes of x and F over time (median and 5-95 %
band of the stored traces).
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from pneutrack.report.html import document, png_figure, table
from pneutrack.results import atomic_write_text
from pneutrack.sweep.spec import SweepSpec
from pneutrack.sweep.summary import Group

__all__ = ["MAIN", "render_report", "write_report"]

MAIN = (
    ("steady_std_e_x", "steady std e_x [mm]", 1e3),
    ("steady_std_e_f", "steady std e_f [N]", 1.0),
    ("rms_e_x", "RMS e_x [mm]", 1e3),
    ("rms_e_f", "RMS e_f [N]", 1.0),
    ("overshoot_x_pct", "overshoot x [%]", 1.0),
    ("overshoot_F_pct", "overshoot F [%]", 1.0),
)
"""The metrics the headline table, the drivers and the histograms show: key, label, scale."""


def _band(p: Sequence[float | None], scale: float) -> str:
    lo, mid, hi = p
    if mid is None or lo is None or hi is None:
        return "–"
    return f"{scale * mid:.3g} [{scale * lo:.3g}, {scale * hi:.3g}]"


def headline_rows(groups: Sequence[Group]) -> list[list[str]]:
    rows = []
    for g in groups:
        done = g.statuses.get("completed", 0)
        rows.append(
            [g.controller, g.scenario, f"{done}/{g.n}", f"{100 * g.failure_rate:.1f} %"]
            + [_band(g.percentiles[k], s) for k, _, s in MAIN]
            + ["–" if g.linear_stable is None else f"{100 * g.linear_stable:.1f} %"]
        )
    return rows


HEADLINE = ["controller", "scenario", "completed", "failed",
            *(f"{lab}: median [5 %, 95 %]" for _, lab, _ in MAIN), "linearly stable"]  # fmt: skip


def driver_rows(groups: Sequence[Group]) -> list[list[str]]:
    rows = []
    for g in groups:
        for k, lab, _ in MAIN:
            rhos = {p: r for p, r in g.drivers.get(k, {}).items() if r is not None}
            if not rhos:
                rows.append([g.controller, g.scenario, lab, "–", "–"])
                continue
            ranked = sorted(rhos.items(), key=lambda pr: -abs(pr[1]))
            rows.append([g.controller, g.scenario, lab, ranked[0][0],
                         ", ".join(f"{p} {r:+.2f}" for p, r in ranked)])  # fmt: skip
    return rows


def _histograms(out: Path, spec: SweepSpec) -> bytes:
    from pneutrack.report.figures import COLORS, new_figure, render, style_axes

    f = pq.ParquetFile(out / "samples.parquet")
    t = f.read(columns=["controller", "scenario", "status", *(k for k, _, _ in MAIN)])
    ctrl = np.asarray(t.column("controller").to_numpy(zero_copy_only=False))
    scen = np.asarray(t.column("scenario").to_numpy(zero_copy_only=False))
    ok = np.asarray(t.column("status").to_numpy(zero_copy_only=False)) == "completed"
    nsc = len(spec.scenarios)
    fig = new_figure(11, 2.3 * nsc + 0.6, top=1 - 0.55 / (2.3 * nsc + 0.6), bottom=0.12 / nsc)
    fig.subplots_adjust(wspace=0.35)
    axes = fig.subplots(nsc, len(MAIN), squeeze=False)
    for i, sc in enumerate(spec.scenarios):
        for j, (k, lab, s) in enumerate(MAIN):
            ax = axes[i][j]
            v_all = s * np.asarray(t.column(k).to_numpy(zero_copy_only=False), dtype=np.float64)
            drawn = False
            for c in spec.controllers:
                v = v_all[ok & (ctrl == c) & (scen == sc.name)]
                v = v[np.isfinite(v)]
                if v.size:
                    ax.hist(v, bins=30, histtype="step", color=COLORS.get(c, "#1f77b4"), label=c)
                    drawn = True
            style_axes(ax, f"{sc.name}: samples" if j == 0 else "", lab if i == 0 else None)
            ax.tick_params(labelsize=7)
            if not drawn:  # e.g. no overshoot without a step, no steady window
                ax.text(0.5, 0.5, "no value", transform=ax.transAxes, ha="center", fontsize=8)
                ax.set_xticks([])
                ax.set_yticks([])
    _legend(fig, axes)
    fig.suptitle(f"Distribution of the metrics over {spec.n} samples (completed runs)", fontsize=10)
    return render(fig, ("png",))["png"]


def _envelopes(
    env: Mapping[tuple[str, str], tuple[np.ndarray, np.ndarray]], spec: SweepSpec
) -> bytes | None:
    from pneutrack.report.figures import COLORS, new_figure, render, style_axes

    if not env:
        return None
    nsc = len(spec.scenarios)
    fig = new_figure(11, 2.6 * nsc + 0.5, top=1 - 0.4 / (2.6 * nsc + 0.5), bottom=0.15 / nsc)
    axes = fig.subplots(nsc, 2, squeeze=False)
    for i, sc in enumerate(spec.scenarios):
        for c in spec.controllers:
            if (sc.name, c) not in env:
                continue
            t, p = env[(sc.name, c)]
            col = COLORS.get(c, "#1f77b4")
            for j, (scale, lab) in enumerate(((1e3, "x [mm]"), (1.0, "F [N]"))):
                ax = axes[i][j]
                ax.fill_between(t, scale * p[0, j], scale * p[2, j], color=col, alpha=0.25, lw=0)
                ax.plot(t, scale * p[1, j], color=col, lw=1.0, label=f"{c}: median, 5-95 %")
                style_axes(ax, lab, f"{sc.name}" if j == 0 else None, "t [s]")
    _legend(fig, axes)
    fig.suptitle("Envelopes of the stored traces: median and 5-95 % band", fontsize=10)
    return render(fig, ("png",))["png"]


def _legend(fig: Any, axes: Any) -> None:
    """One legend of the controllers, from the first axes that drew any."""
    for row in axes:
        for ax in row:
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                ax.legend(handles, labels, fontsize=7)
                return


def render_report(
    out: Path,
    spec: SweepSpec,
    groups: Sequence[Group],
    env: Mapping[tuple[str, str], tuple[np.ndarray, np.ndarray]],
) -> str:
    """The page (module docstring)."""
    e = html.escape
    varied = ", ".join(f"{v.name} ({v.dist} [{v.low:.4g}, {v.high:.4g}])" for v in spec.vary)
    parts = [
        "<h1>pneutrack sweep</h1>",
        f'<p class="muted">{spec.n} samples of {e(varied)}; scenarios '
        f"{e(', '.join(s.name for s in spec.scenarios))}; controllers "
        f"{e(', '.join(spec.controllers))}; design {e(spec.design)}; plant {e(spec.plant)}; "
        f"seed {spec.seed}. Rows: samples.parquet; numbers: summary.json.</p>",
        "<h2>Headline</h2>",
        table(HEADLINE, headline_rows(groups)),
        "<h2>What drives each metric</h2>",
        '<p class="muted">Spearman rank correlation of each varied parameter with the metric '
        "over the completed samples (+1: the metric grows with the parameter; 0: no monotonic "
        "dependence), strongest first.</p>",
        table(["controller", "scenario", "metric", "strongest", "all (rho)"], driver_rows(groups)),
        "<h2>Distributions</h2>",
        png_figure(_histograms(out, spec), "histograms of the metrics"),
    ]
    envelope = _envelopes(env, spec)
    if envelope is not None:
        parts += ["<h2>Envelopes</h2>", png_figure(envelope, "envelopes of x and F")]
    return document("pneutrack sweep", parts)


def write_report(out: Path, spec: SweepSpec, groups: Sequence[Group], Ts: float) -> Path:
    """``out/report.html`` (atomic)."""
    from pneutrack.sweep.summary import envelopes

    return atomic_write_text(
        out / "report.html", render_report(out, spec, groups, envelopes(out, Ts))
    )
