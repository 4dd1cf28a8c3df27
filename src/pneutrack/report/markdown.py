"""Markdown summary and plain-text tables of a reproduction (mm and N at the edges).

Reads the :class:`~pneutrack.report.summary.ReproduceSummary` of
:func:`pneutrack.reproduce.summarize`; no plotting.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

from pneutrack.metrics import StepMetrics
from pneutrack.report.beyond import NOT_IN_VERDICT, beyond_lines
from pneutrack.report.evidence import written_once
from pneutrack.report.friction_study import FRICTION_HEADER, FRICTION_NOTE, friction_rows
from pneutrack.report.summary import BEYOND, BEYOND_LABEL, ReproduceSummary, RunRecord, row_label
from pneutrack.results import atomic_write_text

__all__ = [
    "format_text_table",
    "metrics_rows",
    "text_table",
    "text_summary",
    "TERMINAL_WIDTH",
    "markdown",
    "write_markdown",
    "VERDICT_MARK",
]

VERDICT_MARK = {
    "agrees": "✔ agrees",
    "partly": "◐ partly",
    "disagrees": "✘ disagrees",
    "indeterminate": "? indeterminate",
    "not assessed": "– not assessed",
}

HEADER = (
    "scenario", "controller", "RMS e_x [mm]", "max|e_x| [mm]", "RMS e_f [N]", "max|e_f| [N]",
    "steady mean e_x [mm]", "steady std e_x [mm]", "steady mean e_f [N]", "steady std e_f [N]",
    "overshoot F/x [%]", "settling F/x [s]", "saturated u_a/u_b [%]",
)  # fmt: skip


def _f(v: float | None, scale: float = 1.0, digits: int = 3) -> str:
    return "–" if v is None else f"{scale * v:.{digits}f}"


def _step_pair(
    steps: Sequence[StepMetrics],
    key: Literal["overshoot_pct", "settling_time"],
    scale: float,
    digits: int,
) -> str:
    out = []
    for ch in ("F", "x"):
        vals: list[float | None] = [getattr(s, key) for s in steps if s.channel == ch]
        if not vals:
            out.append("–")
        elif any(v is None for v in vals):
            out.append("n.s." if key == "settling_time" else "–")
        else:
            out.append(f"{scale * max(v for v in vals if v is not None):.{digits}f}")
    return " / ".join(out)


def metrics_rows(
    summary: ReproduceSummary,
    groups: Sequence[str] = ("paper",),
    label: Callable[[str], str] = row_label,
) -> list[list[str]]:
    """One row per run of the given groups, columns :data:`HEADER` (mm and N); ``label``
    names a row from its key."""
    rows = []
    for r in summary.runs:
        if r.group not in groups:
            continue
        m = r.metrics
        w, s, sat = m.whole, m.steady, m.saturation
        name = m.scenario + ("" if m.ok else " (diverged)")
        rows.append(
            [
                name,
                label(m.controller),
                _f(w.e_x.rms, 1e3),
                _f(w.e_x.max_abs, 1e3, 2),
                _f(w.e_f.rms, 1.0, 2),
                _f(w.e_f.max_abs, 1.0, 1),
                _f(s.e_x.mean, 1e3),
                _f(s.e_x.std, 1e3),
                _f(s.e_f.mean, 1.0, 3),
                _f(s.e_f.std, 1.0, 3),
                _step_pair(m.steps, "overshoot_pct", 1.0, 0),
                _step_pair(m.steps, "settling_time", 1.0, 3),
                f"{100 * sat.u_a:.1f} / {100 * sat.u_b:.1f}",
            ]
        )
    return rows


def format_text_table(
    header: Sequence[str], rows: Sequence[Sequence[str]], width: int | None = None
) -> str:
    """Fixed-width text table: the first two columns left-aligned, the rest right-aligned.

    With ``width``, a table wider than that is split into stacked tables of at most
    ``width`` columns each, every one led by the first two (key) columns.
    """
    allr = [list(header), *[list(r) for r in rows]]
    widths = [max(len(r[i]) for r in allr) for i in range(len(header))]
    groups: list[list[int]] = [list(range(2, len(header)))]
    if width is not None and sum(widths) + 2 * (len(widths) - 1) > width:
        groups = [[]]
        used = widths[0] + widths[1] + 2
        for i in range(2, len(header)):
            if groups[-1] and used + 2 + widths[i] > width:
                groups.append([])
                used = widths[0] + widths[1] + 2
            groups[-1].append(i)
            used += 2 + widths[i]
    blocks = []
    for g in groups:
        cols = [0, 1, *g]
        lines = []
        for k, r in enumerate(allr):
            cells = (r[i].rjust(widths[i]) if i > 1 else r[i].ljust(widths[i]) for i in cols)
            lines.append("  ".join(cells).rstrip())
            if k == 0:
                lines.append("  ".join("-" * widths[i] for i in cols))
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


TERMINAL_WIDTH = 100
"""The widest line the terminal summary prints."""


def text_table(summary: ReproduceSummary, groups: Sequence[str] = ("paper",)) -> str:
    """Fixed-width text table of :func:`metrics_rows` for a terminal, at most
    :data:`TERMINAL_WIDTH` columns: split into stacked tables, the rows named by their
    short keys, and a legend for a key that is not the label."""
    rows = metrics_rows(summary, groups, label=str)
    legend = sorted({r[1] for r in rows if row_label(r[1]) != r[1]})
    notes = [f"{k}: {row_label(k)}" for k in legend]
    return "\n".join([format_text_table(HEADER, rows, TERMINAL_WIDTH), *notes])


def text_summary(summary: ReproduceSummary) -> str:
    """What ``reproduce`` and ``report`` print: the metrics table, then one line per claim."""
    claims = [
        textwrap.fill(
            c.claim,
            TERMINAL_WIDTH,
            initial_indent=f"{VERDICT_MARK[c.verdict]:<16s} ",
            subsequent_indent=" " * 17,
        )  # fmt: skip
        for c in summary.claims
    ]
    return "\n".join([text_table(summary), "", *claims])


def _md_cell(text: str) -> str:
    """A table cell: ``|`` escaped (``max|e_x|`` would split the cell), no line breaks."""
    return text.replace("|", "\\|").replace("\n", " ")


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(map(_md_cell, cells)) + " |"

    out = [line(header), "|" + "|".join("---" for _ in header) + "|"]
    out += [line(r) for r in rows]
    return "\n".join(out)


def interaction_rows(summary: ReproduceSummary) -> list[list[str]]:
    """One row per controller of the interaction runs, columns :data:`INTERACTION_HEADER`."""
    rows = []
    for c, rec in summary.interaction.items():
        i = rec.metrics
        rows.append(
            [
                row_label(c),
                f"{1e3 * i.x_from_F.max_abs:.3f}",
                f"{100 * i.x_from_F.relative:.2f}",
                f"{i.F_from_x.max_abs:.2f}",
                f"{100 * i.F_from_x.relative:.2f}",
            ]
        )
    return rows


INVARIANCE_HEADER = ("controller", "compared", "force [% of step]", "position [% of step]")


def invariance_rows(summary: ReproduceSummary) -> list[list[str]]:
    """One row per controller of the transient invariance, in % of the step."""
    return [
        [row_label(c), ", ".join(d.scenarios), _f(d.F, 100, 2), _f(d.x, 100, 2)]
        for c, d in summary.transient_invariance.items()
    ]


INTERACTION_HEADER = (
    "controller", "max|e_x| from the F step [mm]", "% of the x step",
    "max|e_f| from the x step [N]", "% of the F step",
)  # fmt: skip


def markdown(summary: ReproduceSummary) -> str:
    """The Markdown summary (tables, claims with verdicts, figure list)."""
    runs = summary.runs
    plant = summary.plant
    lines = [
        "# pneutrack reproduction of the paper's Section 5 (Figs. 7–10)",
        "",
        f"Plant: **{plant}**. Errors e = reference − true output. Steady statistics over each "
        "scenario's steady-state windows; settling within a 2 % band of the step height "
        "(n.s.: not settled by the end of the window). Units: mm and N.",
        "",
        *([beyond_note(), ""] if any(r.controller == BEYOND for r in runs) else []),
        "## Metrics per scenario and controller",
        "",
        _md_table(HEADER, metrics_rows(summary)),
        "",
    ]
    if summary.interaction:
        lines += [
            f"## Interaction (single-channel step runs derived from {interaction_base(runs)})",
            "",
            _md_table(INTERACTION_HEADER, interaction_rows(summary)),
            "",
        ]
    if summary.transient_invariance:
        lines += [
            "## Transient invariance",
            "",
            _md_table(INVARIANCE_HEADER, invariance_rows(summary)),
            "",
        ]
    if summary.friction_study:
        lines += [
            "## Friction study",
            "",
            FRICTION_NOTE,
            "",
            "![steady errors against friction](figures/friction.png)",
            "",
            _md_table(FRICTION_HEADER, friction_rows(summary.friction_study)),
            "",
        ]
    diag = [r for r in runs if r.group != "paper"]
    if diag:
        lines += [
            "## Interaction and diagnostic runs",
            "",
            _md_table(HEADER, metrics_rows(summary, ("interaction", "diagnostic"))),
            "",
        ]
    lines += ["## The paper's claims", ""]
    extra = beyond_lines(summary)
    why = written_once(summary.claims)
    for c in summary.claims:
        lines.append(f"### {VERDICT_MARK[c.verdict]}: {c.claim}")
        lines.append("")
        lines.append(f"*Measured as:* {c.measure}.")
        lines.append("")
        for label, val in c.values:
            lines.append(f"- {label}: {val}")
        if c.id in extra:
            lines += ["", f"*{NOT_IN_VERDICT}:*", ""]
            lines += [f"- {label}: {val}" for label, val in extra[c.id]]
        for i, (text, first) in enumerate(why[c.id]):
            said = text if first is None else f"as explained under “{first.claim}” above."
            lines += ["", (f"*Why:* {said}" if i == 0 else said)]
        lines.append("")
    lines += ["## Figures", ""]
    seen: list[str] = []
    for r in runs:
        if r.name not in seen:
            seen.append(r.name)
            lines.append(f"- [{r.name} overlay]({r.name}/overlay.png)")
    lines += [
        "- [controllers' frequency responses](figures/controllers.png)",
        "- [closed loops with H(s): decoupling](figures/decoupling.png)",
        "- [loops broken at the plant input: Bode and singular values of S, T]"
        "(figures/robustness.png)",
        "",
        f"Per-run figures, logs and metrics: `<scenario>/<controller>/` (`{BEYOND}` for the "
        "row beyond the paper).",
        "",
    ]
    return "\n".join(lines)


def interaction_base(runs: Sequence[RunRecord]) -> str:
    """The scenario the interaction runs were derived from (fig8a), for their headings."""
    return next(
        (r.scenario.derived_from for r in runs if r.group == "interaction"), "the paper's steps"
    )


def beyond_note(markdown: bool = True) -> str:
    """What the row beyond the paper is, for the top of a report (Markdown or plain text)."""
    b, c = ("**", "`") if markdown else ("", "")
    return (
        f"Beyond the paper: the rows {b}{BEYOND_LABEL}{b} ({c}{BEYOND}{c}) are the proposed "
        f"controller with anti-windup, reference shaping and friction compensation "
        f"({c}--anti-windup --shape-refs --friction-comp{c}, "
        "docs/controller-options.md), not the paper's controller. They run every scenario the "
        "paper's controllers run and are shown beside them; no verdict counts them."
    )


def write_markdown(path: str | Path, summary: ReproduceSummary) -> Path:
    """Write :func:`markdown` atomically."""
    return atomic_write_text(path, markdown(summary))
