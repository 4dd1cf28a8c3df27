"""Figures of the reproduction (matplotlib, Agg, no pyplot).

Every function builds a :class:`matplotlib.figure.Figure` from data objects
(:class:`~pneutrack.results.SimResult`, :class:`~pneutrack.metrics.FrequencyResponse`) and
nothing else; :func:`render` turns a figure into PNG and SVG bytes and :func:`save` writes
them atomically. No pyplot: no global figure registry, no GUI backend, safe in worker
processes. Units at the edges: forces in N, positions and position errors in mm.

Styles are fixed per controller so that every figure and the report agree:
references solid black, responses dashed in the controller's colour (as in the paper's
Figs. 7-10: "solid lines are reference inputs and dash lines are experimental results").
The row beyond the paper (:data:`~pneutrack.report.summary.BEYOND`) is drawn apart from the
paper's controllers: its responses dash-dotted, its errors dashed (theirs are solid), in
its own colour, and its legend label says it is beyond the paper.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pneutrack.lti import FrequencyResponse, LoopResponse
from pneutrack.metrics import window_mask
from pneutrack.report.summary import BEYOND, BEYOND_LABEL
from pneutrack.results import SimResult, atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "COLORS",
    "new_figure",
    "style_axes",
    "LABELS",
    "run_figure",
    "overlay_figure",
    "controller_figure",
    "robustness_figure",
    "classical_margins",
    "decoupling_figure",
    "render",
    "save",
]

COLORS = {"p": "#d95f02", "noninteracting": "#7570b3", "proposed": "#1b9e77", BEYOND: "#e7298a"}
"""Colour of each controller (colour-blind safe, Dark2)."""

LABELS = {
    "p": "P (Fig. 6)",
    "noninteracting": "non-interacting (Eq. 18)",
    "proposed": "proposed (Eq. 27)",
    BEYOND: BEYOND_LABEL,
}
"""Legend label of each controller."""

RESPONSE_LS = {BEYOND: "-."}
"""Line style of a controller's responses where it is not the paper's dashes."""
ERROR_LS = {BEYOND: "--"}
"""Line style of a controller's errors where it is not solid."""

REF_COLOR = "#222222"
_DPI = 100
_OFF_DIAGONAL_FLOOR = 1e-12


def new_figure(width: float, height: float, top: float = 0.9, bottom: float = 0.08) -> Figure:
    """A figure with fixed margins (a layout engine would double the rendering time)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=_DPI)
    fig.subplots_adjust(left=0.085, right=0.985, top=top, bottom=bottom, wspace=0.25, hspace=0.32)
    return fig


def style_axes(ax: Axes, ylabel: str, title: str | None = None, xlabel: str | None = None) -> None:
    """Grid, labels and title; a logarithmic x axis (plot first) gets minor ticks at 2 and
    5 of each decade only (the default eight per decade were 60 % of a four-panel frequency
    figure's drawing time, ``benchmarks/bench_figures.py``)."""
    if ax.get_xscale() == "log":
        from matplotlib.ticker import LogLocator

        ax.xaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    ax.grid(True, color="#dddddd", linewidth=0.6)
    ax.set_axisbelow(True)
    ax.set_ylabel(ylabel)
    if xlabel:
        ax.set_xlabel(xlabel)
    if title:
        ax.set_title(title, fontsize=10, loc="left", y=1.0)  # fixed: no search past ticks
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def _color(name: str) -> str:
    return COLORS.get(name, "#1f77b4")


def _shade(ax: Axes, windows: Sequence[Sequence[float]]) -> None:
    for a, b in windows:
        ax.axvspan(a, b, color="#f0f0f0", zorder=0, linewidth=0)


def run_figure(
    result: SimResult,
    *,
    title: str,
    controller: str,
    steady: Sequence[Sequence[float]] = (),
    u_max: float | None = None,
) -> Figure:
    """One run like the paper's Figs. 7-10: F and x on top, e_f and e_x below; then the
    valve commands (with the ±``u_max`` limits dotted) and the chamber pressures, the two
    things a saturation or a stick-slip verdict rests on.

    References solid, responses dashed; steady-state windows shaded. A log without
    pressures (a rig's, whose back-end gives no true states) leaves that panel empty.
    """
    t = result.t
    e_f, e_x = result.errors()
    fig = new_figure(10.0, 8.8, top=0.93, bottom=0.06)
    axs = fig.subplots(3, 2, sharex=True)
    c = _color(controller)
    ax = axs[0, 0]
    ax.plot(t, result["F_ref"], color=REF_COLOR, lw=1.2, label="F_ref")
    ls, els = RESPONSE_LS.get(controller, "--"), ERROR_LS.get(controller, "-")
    ax.plot(t, result["F"], color=c, lw=1.4, ls=ls, label="F")
    style_axes(ax, "force F [N]", "force")
    ax.legend(loc="best", fontsize=8, frameon=False)
    ax = axs[0, 1]
    ax.plot(t, 1e3 * result["x_ref"], color=REF_COLOR, lw=1.2, label="x_ref")
    ax.plot(t, 1e3 * result["x"], color=c, lw=1.4, ls=ls, label="x")
    style_axes(ax, "position x [mm]", "position")
    ax.legend(loc="best", fontsize=8, frameon=False)
    ax = axs[1, 0]
    _shade(ax, steady)
    ax.plot(t, e_f, color=c, lw=1.0, ls=els)
    style_axes(ax, "e_f = F_ref - F [N]", "force error")
    ax = axs[1, 1]
    _shade(ax, steady)
    ax.plot(t, 1e3 * e_x, color=c, lw=1.0, ls=els)
    style_axes(ax, "e_x = x_ref - x [mm]", "position error")
    ax = axs[2, 0]
    ax.plot(t, result["u_a"], color="#1b9e77", lw=0.8, label="u_a")
    ax.plot(t, result["u_b"], color="#7570b3", lw=0.8, label="u_b")
    if u_max is not None:
        for lim in (-u_max, u_max):
            ax.axhline(lim, color="#b3261e", lw=0.9, ls=":")
    style_axes(ax, "valve command [V]", "valve commands" + (
        f" (±{u_max:g} V dotted)" if u_max is not None else ""), "time t [s]")  # fmt: skip
    ax.legend(loc="best", fontsize=8, frameon=False, ncol=2)
    ax = axs[2, 1]
    for name, col, pls in (("P_a1", "#1b9e77", "-"), ("P_a2", "#1b9e77", "--"),
                           ("P_b1", "#7570b3", "-"), ("P_b2", "#7570b3", "--")):  # fmt: skip
        P = result[name]
        if np.isfinite(P).any():
            ax.plot(t, 1e-5 * P, color=col, lw=0.8, ls=pls, label=name)
    style_axes(ax, "pressure [bar abs]", "chamber pressures", "time t [s]")
    if ax.lines:
        ax.legend(loc="best", fontsize=8, frameon=False, ncol=2)
    fig.suptitle(f"{title} — {LABELS.get(controller, controller)}", fontsize=11)
    return fig


def overlay_figure(
    results: Mapping[str, SimResult],
    *,
    title: str,
    steady: Sequence[Sequence[float]] = (),
) -> Figure:
    """Every controller on one scenario: outputs, errors, and errors in the steady windows.

    Row 3 zooms on the steady-state windows (shaded in row 2), where slow vibrations and
    steady-state offsets are otherwise invisible beside the step transients.
    """
    rows = 3 if steady else 2
    ncol = 3 if len(results) > 3 else len(results) + 1  # legend: the reference, then each
    # (three a line: four clipped the long label of the row beyond the paper at 10 in)
    lines = -(-(len(results) + 1) // ncol)
    base = 3.0 * rows + 0.6
    height = base + 0.25 * (lines - 1)  # inches: a second legend line adds a quarter inch
    top = 1 - ((0.09 if steady else 0.13) * base + 0.25 * (lines - 1)) / height
    fig = new_figure(10.0, height, top=top, bottom=0.06 if steady else 0.08)
    axs = fig.subplots(rows, 2, squeeze=False)
    first = next(iter(results.values()))
    t0 = first.t
    axs[0, 0].plot(t0, first["F_ref"], color=REF_COLOR, lw=1.2, label="reference")
    axs[0, 1].plot(t0, 1e3 * first["x_ref"], color=REF_COLOR, lw=1.2, label="reference")
    for name, r in results.items():
        c = _color(name)
        lab = LABELS.get(name, name)
        ls, els = RESPONSE_LS.get(name, "--"), ERROR_LS.get(name, "-")
        e_f, e_x = r.errors()
        axs[0, 0].plot(r.t, r["F"], color=c, lw=1.3, ls=ls, label=lab)
        axs[0, 1].plot(r.t, 1e3 * r["x"], color=c, lw=1.3, ls=ls, label=lab)
        axs[1, 0].plot(r.t, e_f, color=c, lw=0.9, ls=els, label=lab)
        axs[1, 1].plot(r.t, 1e3 * e_x, color=c, lw=0.9, ls=els, label=lab)
        if steady:
            m = window_mask(r.t, [tuple(w) for w in steady])  # type: ignore[misc]
            tt = np.where(m, r.t, np.nan)
            axs[2, 0].plot(tt, np.where(m, e_f, np.nan), color=c, lw=0.9, ls=els)
            axs[2, 1].plot(tt, np.where(m, 1e3 * e_x, np.nan), color=c, lw=0.9, ls=els)
    for j in range(2):
        _shade(axs[1, j], steady)
    style_axes(axs[0, 0], "force F [N]", "force: reference solid, responses dashed")
    style_axes(axs[0, 1], "position x [mm]", "position: reference solid, responses dashed")
    style_axes(axs[1, 0], "e_f [N]", "force error")
    style_axes(axs[1, 1], "e_x [mm]", "position error")
    if steady:
        style_axes(axs[2, 0], "e_f [N]", "force error, steady-state windows", "time t [s]")
        style_axes(axs[2, 1], "e_x [mm]", "position error, steady-state windows", "time t [s]")
    else:
        axs[1, 0].set_xlabel("time t [s]")
        axs[1, 1].set_xlabel("time t [s]")
    handles, labels = axs[0, 1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=ncol, fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 1 - 0.025 * base / height))  # fmt: skip
    fig.suptitle(title, fontsize=12, y=1 - 0.005 * base / height)
    return fig


def _db(h: np.ndarray) -> np.ndarray:
    """20 log10 |h| [dB], an exact zero (a decoupled channel) at the floor."""
    return np.asarray(20.0 * np.log10(np.maximum(np.abs(h), _OFF_DIAGONAL_FLOOR)), dtype=float)


def _mag_plot(ax: Axes, w: np.ndarray, h: np.ndarray, **kw: Any) -> None:
    ax.semilogx(w, _db(h), **kw)


def classical_margins(omega: np.ndarray, loop: np.ndarray) -> tuple[float | None, ...]:
    """Gain margin [dB] at the first phase crossover of -180 deg, and phase margin [deg] at
    the first gain crossover of 0 dB, with their frequencies, from a sampled loop ``l(jw)``
    (linear interpolation between samples): ``(gm_db, w_180, pm_deg, w_c)``, None where the
    loop does not cross in the band."""
    mag = _db(loop)
    ph = np.degrees(np.unwrap(np.angle(loop)))
    gm = w180 = pm = wc = None
    down = np.flatnonzero((mag[:-1] >= 0.0) & (mag[1:] < 0.0))
    if down.size:
        k = int(down[0])
        f = mag[k] / (mag[k] - mag[k + 1])
        wc = float(np.exp(np.log(omega[k]) + f * np.log(omega[k + 1] / omega[k])))
        pm = float(180.0 + ph[k] + f * (ph[k + 1] - ph[k]))
        pm = (pm + 180.0) % 360.0 - 180.0
    rel = (ph + 180.0) % 360.0  # 0 (mod 360) at a crossing of -180 deg
    cross = np.flatnonzero(np.abs(np.diff(rel)) > 180.0)  # wrapped through 0
    if cross.size:
        k = int(cross[0])
        phi = ph[k : k + 2] + 180.0
        target = 360.0 * round(float(phi.mean()) / 360.0)
        f = float((phi[0] - target) / (phi[0] - phi[1]))
        w180 = float(np.exp(np.log(omega[k]) + f * np.log(omega[k + 1] / omega[k])))
        gm = float(-(mag[k] + f * (mag[k + 1] - mag[k])))
    return gm, w180, pm, wc


def controller_figure(responses: Sequence[FrequencyResponse]) -> Figure:
    """|u/y| of each controller's feedback part (the four entries of -C_y(jw))."""
    fig = new_figure(10.0, 6.4)
    axs = fig.subplots(2, 2, sharex=True)
    units = (("V/N", "V/m"), ("V/N", "V/m"))
    outs, ins = ("u_a", "u_b"), ("F", "x")
    for fr in responses:
        c = _color(fr.controller)
        for i in range(2):
            for j in range(2):
                _mag_plot(
                    axs[i, j], fr.omega, -fr.C[:, i, 2 + j], color=c, lw=1.4,
                    label=LABELS.get(fr.controller, fr.controller),
                )  # fmt: skip
    for i in range(2):
        for j in range(2):
            style_axes(
                axs[i, j], f"|{outs[i]} / {ins[j]}| [dB re 1 {units[i][j]}]",
                f"{outs[i]} from {ins[j]}",
            )  # fmt: skip
            if i == 1:
                axs[i, j].set_xlabel("angular frequency ω [rad/s]")
    axs[0, 0].legend(loc="best", fontsize=8, frameon=False)
    fig.suptitle("Controllers' feedback frequency responses (continuous realizations)", fontsize=11)
    return fig


_PLANT_STYLE = {"H": ("-", "H(s), Eq. 11"), "rig": (":", "virtual rig, linearized")}


def robustness_figure(responses: Sequence[LoopResponse]) -> Figure:
    """Bode magnitude [dB] and phase of each channel's loop (broken at u_i, the other closed)
    with the classical margins of H(s)'s loops marked and listed, and the singular values
    of S_in and T_in [dB], for each controller and plant (H(s) solid, the virtual rig's
    linearization dotted)."""
    fig = new_figure(10.0, 7.2, top=0.91)
    axs = fig.subplots(2, 2, sharex=True)
    margins: list[str] = []
    for lr in responses:
        ls, pl = _PLANT_STYLE.get(lr.plant, ("--", lr.plant))
        c = _color(lr.controller)
        label = f"{LABELS.get(lr.controller, lr.controller)}, {pl}"
        for i, lw in ((0, 1.5), (1, 0.9)):
            lab = label if i == 0 else None
            axs[0, 0].semilogx(lr.omega, _db(lr.loop[:, i]), ls=ls, color=c, lw=lw, label=lab)
            axs[1, 0].semilogx(
                lr.omega, np.degrees(np.unwrap(np.angle(lr.loop[:, i]))), ls=ls, color=c, lw=lw
            )
        axs[0, 1].semilogx(lr.omega, _db(lr.sigma_S[:, 0]), ls=ls, color=c, lw=1.5)
        axs[0, 1].semilogx(lr.omega, _db(lr.sigma_S[:, 1]), ls=ls, color=c, lw=0.7)
        axs[1, 1].semilogx(lr.omega, _db(lr.sigma_T[:, 0]), ls=ls, color=c, lw=1.5)
        axs[1, 1].semilogx(lr.omega, _db(lr.sigma_T[:, 1]), ls=ls, color=c, lw=0.7)
        if lr.plant != "H":
            continue
        for i, ch in enumerate(("u_a", "u_b")):  # the classical margins, marked on H's loops
            gm, w180, pm, wc = classical_margins(lr.omega, lr.loop[:, i])
            if wc is not None and pm is not None:
                axs[0, 0].plot([wc], [0.0], "o", ms=4, color=c, mfc="white")
                axs[1, 0].plot([wc], [pm - 180.0], "o", ms=4, color=c, mfc="white")
            if w180 is not None and gm is not None:
                axs[0, 0].plot([w180], [-gm], "s", ms=4, color=c, mfc="white")
                axs[1, 0].plot([w180], [-180.0], "s", ms=4, color=c, mfc="white")
            margins.append(
                f"{LABELS.get(lr.controller, lr.controller)}, {ch}: "
                + (f"PM {pm:.0f}° at {wc:.3g} rad/s" if pm is not None else "no 0 dB crossing")
                + (f", GM {gm:.1f} dB at {w180:.3g} rad/s" if gm is not None else ", GM ∞")
            )
    for ax in (axs[0, 0], axs[0, 1], axs[1, 1]):
        ax.axhline(0.0, color=REF_COLOR, lw=0.6)
    axs[1, 0].axhline(-180.0, color=REF_COLOR, lw=0.6)
    style_axes(axs[0, 0], "|l_i| [dB]", "loop gain of each channel (thick u_a, thin u_b)")
    style_axes(axs[1, 0], "phase of l_i [deg]", xlabel="angular frequency ω [rad/s]")
    style_axes(axs[0, 1], "σ(S_in) [dB]",
               "input sensitivity: largest σ (thick), smallest (thin)")  # fmt: skip
    style_axes(axs[1, 1], "σ(T_in) [dB]", "complementary sensitivity",
               "angular frequency ω [rad/s]")  # fmt: skip
    axs[0, 0].set_ylim(bottom=-80.0)
    axs[1, 1].set_ylim(bottom=-80.0)
    if margins:
        axs[1, 0].text(0.01, 0.01, "H(s): ○ gain crossover (PM), □ phase crossover (GM)\n"
                       + "\n".join(margins), transform=axs[1, 0].transAxes, fontsize=6,
                       va="bottom", ha="left", color=REF_COLOR)  # fmt: skip
    axs[0, 0].legend(loc="lower left", fontsize=7, frameon=False)
    fig.suptitle(
        "Loops broken at the plant input, u = -K y (pneutrack design; docs/robustness.md)",
        fontsize=11,
    )
    return fig


def decoupling_figure(
    responses: Sequence[FrequencyResponse],
    *,
    H_YR: np.ndarray | None = None,
    Hm: np.ndarray | None = None,
) -> Figure:
    """|Y/R| of each controller closed with H(s) (Eq. 11): tracking and interaction.

    Parameters
    ----------
    responses : sequence of FrequencyResponse
    H_YR, Hm : ndarray (k, 2), optional
        Diagonals of the reference model (Eq. 31) and the internal model (Eq. 28) at the
        same frequencies, drawn as thin black lines.
    """
    fig = new_figure(10.0, 6.6)
    axs = fig.subplots(2, 2, sharex=True)
    w = responses[0].omega
    scale = ((1.0, 1e-3), (1e3, 1.0))  # to |F/F_ref|, |F/x_ref| N/mm; |x/F_ref| mm/N, |x/x_ref|
    for fr in responses:
        c = _color(fr.controller)
        lab = LABELS.get(fr.controller, fr.controller)
        for i in range(2):
            for j in range(2):
                _mag_plot(
                    axs[i, j], fr.omega, scale[i][j] * fr.T[:, i, j], color=c, lw=1.5, label=lab
                )
    for k, (ref, ls, lab) in enumerate(((H_YR, "--", "H_YR (Eq. 31)"), (Hm, ":", "Hm (Eq. 28)"))):
        if ref is None:
            continue
        for i in range(2):
            _mag_plot(
                axs[i, i], w, ref[:, i], color="black", lw=1.0, ls=ls, label=lab, zorder=5 + k
            )
    titles = (
        ("|F / F_ref| [dB]", "|F / x_ref| [dB re 1 N/mm]"),
        ("|x / F_ref| [dB re 1 mm/N]", "|x / x_ref| [dB]"),
    )
    names = (
        ("force tracking", "interaction: F from x_ref"),
        ("interaction: x from F_ref", "position tracking"),
    )
    for i in range(2):
        axs[i, i].set_ylim(-80.0, 14.0)
    for i in range(2):
        for j in range(2):
            style_axes(axs[i, j], titles[i][j], names[i][j])
            if i == 1:
                axs[i, j].set_xlabel("angular frequency ω [rad/s]")
    for i, j in ((0, 1), (1, 0)):
        axs[i, j].axhline(_OFF_DIAGONAL_FLOOR * 1.5, color="#999999", lw=0.6)
        axs[i, j].text(
            w[0], _OFF_DIAGONAL_FLOOR * 3, "floor 1e-12: exact decoupling (round-off)",
            fontsize=7, color="#666666",
        )  # fmt: skip
    axs[0, 0].legend(loc="lower left", fontsize=8, frameon=False)
    fig.suptitle(
        "Closed loops with the linear model H(s) of Eq. (11): tracking and decoupling", fontsize=11
    )
    return fig


PNG_COLORS = 64
"""Colours of the palette PNGs: line plots in a few colours, antialiased, need no more
(a third of the RGBA PNG's bytes, measured on fig8a's run figure and overlay)."""


def _palette_png(fig: Figure) -> bytes:
    """``fig`` drawn by Agg, as a palette PNG of :data:`PNG_COLORS` colours (Pillow, which
    matplotlib itself depends on).

    The canvas's RGBA buffer goes straight to the quantizer: no RGBA PNG is encoded and
    decoded on the way, and zlib runs at its default level (``optimize`` cost eight times
    the encoding for 16 % fewer bytes). Together a third of a figure's time
    (``benchmarks/bench_figures.py``).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    canvas = FigureCanvasAgg(fig)
    canvas.draw()  # type: ignore[no-untyped-call]  # (matplotlib's Agg canvas is unannotated)
    w, h = canvas.get_width_height(physical=True)
    rgba = canvas.buffer_rgba()  # type: ignore[no-untyped-call]
    im = Image.frombuffer("RGBA", (w, h), rgba, "raw", "RGBA", 0, 1)
    pal = im.convert("RGB").quantize(colors=PNG_COLORS, method=Image.Quantize.FASTOCTREE)
    buf = io.BytesIO()
    pal.save(buf, format="PNG", dpi=(_DPI, _DPI))
    return buf.getvalue()


def render(fig: Figure, formats: Sequence[str] = ("png", "svg")) -> dict[str, bytes]:
    """The bytes of ``fig`` in each of ``formats``: ``{"png": ..., "svg": ...}``; the PNG
    is a palette image (:func:`_palette_png`)."""
    out: dict[str, bytes] = {}
    for fmt in formats:
        if fmt == "png":
            out[fmt] = _palette_png(fig)
            continue
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=_DPI, metadata={"Date": None} if fmt == "svg" else None)
        out[fmt] = buf.getvalue()
    return out


def save(fig: Figure, stem: str | Path, *, svg: bool = False) -> dict[str, Path]:
    """Render ``fig`` and write ``stem.png`` (and ``stem.svg`` with ``svg``) atomically.

    PNG is what the reports embed; the SVG copy (vector, for papers) doubles the drawing
    time, so it is written on request only. Without ``svg`` an SVG left by an earlier run is
    removed, so a directory never holds a figure that no longer matches its data.
    """
    stem = Path(stem)
    data = render(fig, ("png", "svg") if svg else ("png",))
    if not svg:
        stem.with_suffix(".svg").unlink(missing_ok=True)
    return {fmt: atomic_write_bytes(stem.with_suffix(f".{fmt}"), b) for fmt, b in data.items()}
