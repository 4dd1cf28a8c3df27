"""The friction study: how much friction a rig may have for the paper's Fig. 8 figures.

The paper reports, for the steps of Fig. 8 with the proposed controller, steady standard
deviations of 0.2 mm (e_x) and 2.3 N (e_f). On the virtual rig both depend on the cylinders'
friction: the disturbance observer's integrators hunt against stiction in a limit cycle
whose size grows with the breakaway force. The reproduction runs fig8a with the paper's
proposed controller on a small grid of friction values (:data:`FRICTION_GRID`: Coulomb
friction F_c, the breakaway force F_s equal to it or 5/3 of it, the ratio of the default
rig) and records the steady statistics of each point (:class:`FrictionPoint`), both of the
true signals (what the claims judge) and of the measured ones (the sensors' noise and A/D
counts included, what a lab computes from its logs).

:func:`matching_friction` reads the grid: the friction at which the steady std of e_x
crosses the paper's 0.2 mm, and the std of e_f there. It tells whether one friction
reproduces both of the paper's numbers, and a lab how much friction its rig may have.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pneutrack.codec import Record

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FRICTION_GRID",
    "BREAKAWAY_RATIOS",
    "FrictionPoint",
    "FrictionMatch",
    "matching_friction",
    "study_text",
    "friction_figure",
    "friction_rows",
    "FRICTION_HEADER",
    "FRICTION_NOTE",
]

FRICTION_GRID = (0.0, 2.5, 5.0, 10.0, 20.0, 30.0, 60.0)
"""Coulomb friction F_c of the study [N], both cylinders together."""
BREAKAWAY_RATIOS = (1.0, 5.0 / 3.0)
"""Breakaway over Coulomb friction, F_s / F_c: no stiction, and the default rig's 50/30."""
PAPER_STD_E_X = 0.2e-3
"""The paper's steady std of e_x for the Fig. 8 steps [m]."""
PAPER_STD_E_F = 2.3
"""The paper's steady std of e_f for the Fig. 8 steps [N]."""


@dataclass(frozen=True)
class FrictionPoint(Record):
    """Steady statistics of fig8a with the proposed controller at one friction (SI).

    Attributes
    ----------
    F_c, F_s : float
        Coulomb and breakaway friction of the plant [N].
    std_e_x, std_e_f : float
        Steady-window standard deviations of the true errors [m], [N].
    std_e_x_meas, std_e_f_meas : float
        The same from the measured signals (sensor noise and A/D counts included).
    """

    F_c: float
    F_s: float
    std_e_x: float
    std_e_f: float
    std_e_x_meas: float
    std_e_f_meas: float


@dataclass(frozen=True)
class FrictionMatch:
    """Where one series of the study (one F_s / F_c) crosses the paper's steady std of e_x.

    Attributes
    ----------
    ratio : float
        F_s / F_c of the series.
    F_c : float
        Coulomb friction at the crossing [N], interpolated linearly between grid points.
    std_e_f, std_e_f_meas : float
        Steady std of e_f at that friction, true and measured [N], interpolated.
    """

    ratio: float
    F_c: float
    std_e_f: float
    std_e_f_meas: float


def _series(points: Sequence[FrictionPoint], ratio: float) -> list[FrictionPoint]:
    """The points of one F_s / F_c series, by F_c (F_c = 0 belongs to every series)."""
    out = [p for p in points if p.F_c == 0.0 or abs(p.F_s / p.F_c - ratio) < 1e-9]
    return sorted(out, key=lambda p: p.F_c)


def matching_friction(points: Sequence[FrictionPoint]) -> list[FrictionMatch]:
    """For each series, the first crossing of the paper's 0.2 mm by the steady std of e_x
    with growing friction (none when the series never crosses it)."""
    out = []
    for ratio in BREAKAWAY_RATIOS:
        s = _series(points, ratio)
        for a, b in zip(s, s[1:], strict=False):
            if a.std_e_x <= PAPER_STD_E_X < b.std_e_x:
                w = (PAPER_STD_E_X - a.std_e_x) / (b.std_e_x - a.std_e_x)
                out.append(
                    FrictionMatch(
                        ratio,
                        a.F_c + w * (b.F_c - a.F_c),
                        a.std_e_f + w * (b.std_e_f - a.std_e_f),
                        a.std_e_f_meas + w * (b.std_e_f_meas - a.std_e_f_meas),
                    )
                )
                break
    return out


def study_text(points: Sequence[FrictionPoint], factor: float, F_c: float, F_s: float) -> str:
    """What the study says of the paper's two steady stds: the friction at which std e_x is
    the paper's 0.2 mm, std e_f there, and whether one friction gives both within ``factor``
    (the claims' band); ``F_c``, ``F_s``: the rig's friction. "" without a crossing."""
    matches = matching_friction(points)
    if not matches:
        return ""
    lo, hi = PAPER_STD_E_F / factor, PAPER_STD_E_F * factor
    at = "; ".join(
        f"F_c {m.F_c:.1f} N with F_s = {'F_c' if m.ratio == 1.0 else f'{m.ratio:.3g} F_c'}, "
        f"where std e_f is {m.std_e_f:.2f} N ({m.std_e_f_meas:.2f} N measured)"
        for m in matches
    )
    text = (
        f"The friction study (section Friction study: fig8a) puts the paper's steady std e_x of "
        f"{1e3 * PAPER_STD_E_X:g} mm at {at}; this rig has F_c {F_c:g} N, F_s {F_s:g} N."
    )
    if any(lo <= m.std_e_f <= hi for m in matches):
        return text
    text += (
        f" There std e_f is outside the factor-{factor:g} band of the paper's "
        f"{PAPER_STD_E_F:g} N ({lo:.2f}-{hi:.1f} N): no friction on the grid reproduces both "
        "of the paper's numbers."
    )
    own = [p for p in points if abs(p.F_c - F_c) < 1e-9 and abs(p.F_s - F_s) < 1e-9]
    if own and lo <= own[0].std_e_f <= hi and own[0].std_e_x > factor * PAPER_STD_E_X:
        text += (
            f" At this rig's friction fig8a's std e_f ({own[0].std_e_f:.2f} N) is inside the "
            "band only because the friction is larger, which also makes its std e_x "
            f"{1e3 * own[0].std_e_x:.2f} mm: the agreement of std e_f is a coincidence, not a "
            "reproduction."
        )
    return text


FRICTION_NOTE = (
    "How much friction a rig may have for the paper's Fig. 8 figures: fig8a with the paper's "
    "proposed controller on the same plant with other friction, Coulomb F_c and breakaway F_s "
    "(equal to F_c, or 5/3 of it as on the default rig), the controller unchanged. Steady "
    "standard deviations over the scenario's steady window, of the true errors (what the "
    "claims judge) and of the measured ones (sensor noise and A/D counts included, what a "
    "lab computes from its logs). The paper reports 0.2 mm and 2.3 N."
)
"""The study's paragraph in the reports."""

FRICTION_HEADER = (
    "F_c [N]", "F_s [N]", "std e_x [mm]", "std e_x measured [mm]", "std e_f [N]",
    "std e_f measured [N]",
)  # fmt: skip
"""Columns of the study's table (:func:`friction_rows`)."""


def friction_rows(points: Sequence[FrictionPoint]) -> list[tuple[str, ...]]:
    """The study's table rows, in grid order."""
    return [
        (
            f"{p.F_c:g}",
            f"{p.F_s:g}",
            f"{1e3 * p.std_e_x:.3f}",
            f"{1e3 * p.std_e_x_meas:.3f}",
            f"{p.std_e_f:.2f}",
            f"{p.std_e_f_meas:.2f}",
        )  # fmt: skip
        for p in sorted(points, key=lambda p: (p.F_s / p.F_c if p.F_c else 0.0, p.F_c))
    ]


def friction_figure(points: Sequence[FrictionPoint], rig_F_c: float, rig_F_s: float) -> Figure:
    """Steady std of e_x and e_f against F_c, one line per F_s / F_c, true solid and measured
    dotted; the paper's 0.2 mm and 2.3 N as horizontal lines, the rig's F_c as a vertical one."""
    from pneutrack.report.figures import new_figure, style_axes

    fig = new_figure(10, 3.4, top=0.86, bottom=0.16)
    axes = fig.subplots(1, 2)
    colors = ("#1b9e77", "#d95f02")
    for ratio, color in zip(BREAKAWAY_RATIOS, colors, strict=True):
        s = _series(points, ratio)
        if not s:
            continue
        Fc = np.array([p.F_c for p in s])
        lab = "F_s = F_c" if ratio == 1.0 else f"F_s = {ratio:.3g} F_c"
        for ax, true, meas in (
            (axes[0], [1e3 * p.std_e_x for p in s], [1e3 * p.std_e_x_meas for p in s]),
            (axes[1], [p.std_e_f for p in s], [p.std_e_f_meas for p in s]),
        ):
            ax.plot(Fc, true, "-o", color=color, ms=3, lw=1.2, label=f"{lab}, true")
            ax.plot(Fc, meas, ":", color=color, lw=1.2, label=f"{lab}, measured")
    for ax, paper, unit in ((axes[0], 1e3 * PAPER_STD_E_X, "mm"), (axes[1], PAPER_STD_E_F, "N")):
        ax.axhline(paper, color="#222222", lw=1.0, ls="--", label=f"paper: {paper:g} {unit}")
        ax.axvline(rig_F_c, color="#888888", lw=0.8, ls="-.", label=f"this rig: F_c {rig_F_c:g} N")
        ax.set_yscale("log")  # every std is > 0: the sensors' noise alone gives some
    style_axes(axes[0], "steady std e_x [mm]", "fig8a, proposed: position", "F_c [N]")
    style_axes(axes[1], "steady std e_f [N]", "force", "F_c [N]")
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    for ax in axes:
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(
        f"Friction study: steady errors against Coulomb friction (this rig: F_c {rig_F_c:g} N, "
        f"F_s {rig_F_s:g} N)",
        fontsize=10,
    )
    return fig
