"""Evidence lines of the row beyond the paper, beside the claims, never inside a verdict.

The claims of :mod:`pneutrack.report.claims` compare the paper's controllers only: they
select 'p' and 'proposed' by name, and the row beyond the paper
(:data:`~pneutrack.report.summary.BEYOND`, the proposed controller with anti-windup,
reference shaping and friction compensation) has its own name, so it never feeds a verdict.
:func:`beyond_lines` gives, for the claims that compare controllers, the same measurement
taken on that row, labelled as beyond the paper; the Markdown and HTML reports print them
under the claim. They are computed from the runs when a report is written, so
``metrics.json`` holds the claims exactly as the paper's controllers alone give them.
"""

from __future__ import annotations

from pneutrack.metrics import ErrorKey
from pneutrack.report.claims import P_STEPS, PROPOSED_STEPS
from pneutrack.report.evidence import Fmt, RunIndex, mm, newton, pct, pooled_stats
from pneutrack.report.summary import BEYOND, BEYOND_LABEL, Claim, ReproduceSummary

__all__ = ["NOT_IN_VERDICT", "beyond_lines"]

NOT_IN_VERDICT = f"{BEYOND_LABEL}, not in the verdict"
"""The heading of the evidence lines under a claim."""

_KEYS: tuple[tuple[ErrorKey, Fmt], ...] = (("e_x", mm), ("e_f", newton))


def _fig8(R: RunIndex, c: Claim) -> list[tuple[str, str]]:
    """The row's pooled statistic of claim ``fig8-<stat>-<key>`` on the Fig. 8 steps."""
    _, stat, name = c.id.split("-", 2)
    key: ErrorKey = "e_x" if name == "e_x" else "e_f"
    fmt = mm if key == "e_x" else newton
    runs = [r.metrics for n in R.names(PROPOSED_STEPS) if (r := R.get(n, BEYOND)) is not None]
    if not runs or stat not in ("mean", "std") or name != key:
        return []
    st = pooled_stats(m.steady.of(key) for m in runs)
    wh = pooled_stats(m.whole.of(key) for m in runs)
    return [
        ("steady windows", fmt(getattr(st, stat), 3)),
        ("whole runs", fmt(getattr(wh, stat), 3)),
    ]


def _interaction(R: RunIndex) -> list[tuple[str, str]]:
    q = R.s.interaction.get(BEYOND)
    if q is None or R.diverged(q.runs):
        return []
    xf, fx = q.metrics.x_from_F, q.metrics.F_from_x
    return [
        ("x from the F step", f"{mm(xf.max_abs)} ({pct(100 * xf.relative)})"),
        ("F from the x step", f"{newton(fx.max_abs)} ({pct(100 * fx.relative)})"),
    ]


def _invariance(R: RunIndex) -> list[tuple[str, str]]:
    d = R.s.transient_invariance.get(BEYOND)
    if d is None or R.diverged((n, BEYOND) for n in d.scenarios):
        return []
    return [
        ("force, largest difference", pct(None if d.F is None else 100 * d.F) + " of the step"),
        ("position, largest difference", pct(None if d.x is None else 100 * d.x) + " of the step"),
    ]


def _against_p(R: RunIndex, pairs: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """Whole-run RMS of the row on ``q`` against P on ``n`` for each ``(n, q)``."""
    out = []
    for n, q in pairs:
        p, b = R.get(n, "p"), R.get(q, BEYOND)
        if p is None or b is None:
            continue
        for key, fmt in _KEYS:
            pr, br = p.metrics.whole.of(key).rms, b.metrics.whole.of(key).rms
            ratio = f" (ratio {(br or 0.0) / pr:.2f})" if pr else ""
            out.append((f"{q} {key} whole-run RMS", f"{fmt(br)} vs P {fmt(pr)}{ratio}"))
    return out


def beyond_lines(summary: ReproduceSummary) -> dict[str, tuple[tuple[str, str], ...]]:
    """Claim id -> (label, value) lines of the row beyond the paper (module docstring);
    empty when the row has no runs."""
    R = RunIndex(summary)
    if not any(r.controller == BEYOND for r in summary.runs):
        return {}
    out: dict[str, tuple[tuple[str, str], ...]] = {}
    for c in summary.claims:
        lines: list[tuple[str, str]] = []
        if c.id.startswith("fig8-") and c.id != "fig8-stats":
            lines = _fig8(R, c)
        elif c.id == "proposed-interaction":
            lines = _interaction(R)
        elif c.id == "proposed-transient-invariant":
            lines = _invariance(R)
        elif c.id == "p-large-errors":
            lines = _against_p(R, R.same_references(P_STEPS, "proposed"))
        elif c.id.startswith("smaller-"):
            names = [s.name for s in R.cat.figure(c.figure, "proposed")]
            lines = _against_p(R, [(n, n) for n in names])
        if lines:
            out[c.id] = tuple(lines)
    return out
