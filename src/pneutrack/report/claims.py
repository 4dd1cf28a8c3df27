"""The paper's Section 5 claims, judged from the reproduction's metrics.

:func:`evaluate_claims` reads the :class:`~pneutrack.report.summary.ReproduceSummary` built
by :func:`pneutrack.reproduce.summarize` (every run's metrics, the interaction runs, the
transient invariance, the linear loops) and returns one :class:`~pneutrack.report.summary.Claim`
per claim with the values that decide it, a verdict computed from them, and — where the
simulation does not agree — an explanation assembled from further metrics (saturation, the
linear loop's overshoot, steady-state vibration, the diagnostic runs). Nothing is
hard-coded but the paper's statements and the thresholds below.

Runs are selected by their scenario's ``[paper]`` metadata (:mod:`pneutrack.scenarios`),
never by name: a claim about Fig. 7 reads the scenarios whose figure is "Fig. 7(...)" with
the controllers the paper shows on them; P is compared with the proposed controller on the
same references (:meth:`~pneutrack.report.evidence.RunIndex.same_references`: fig8a is both
Fig. 7(a) and Fig. 8(a)); the interaction and diagnostic runs
are found by their group and variant and named by the scenario they were derived from.
Step heights quoted in the prose are the scenarios' own.

Verdicts: ``agrees``, ``partly`` (some of the compared cases agree), ``disagrees``,
``indeterminate`` (a mean whose interval of two standard errors spans the limit: the data
cannot say), or ``not assessed`` (the runs needed are not in the set, or one of them
diverged: a run that did not reach its end feeds no verdict and no explanation, and the
claim names it).

Thresholds (documented choices, not tuned to the results)
---------------------------------------------------------
PAPER_FACTOR = 3
    A reported number is matched when the simulated one lies within a factor 3 of it;
    for means, which are zero up to noise, when ``|mean| <= max(3 |paper|, 1 A/D count)``,
    judged with the mean's interval of two standard errors (:func:`mean_interval`): below
    the limit agrees, above disagrees, across it indeterminate.
MUCH_SMALLER = 0.5
    "Much smaller" errors: the proposed controller's RMS error at most half the P
    controller's, on the same references.
INVARIANT_TOL = 0.05
    "The transient does not change with the reference": step responses normalized by the
    step height differ by at most 5 % of the height over the first second.
VISIBLE = 0.02
    Interaction is "shown" when one output's excursion caused by the other reference is
    at least the 2 % settling band of its own step.
VIBRATION_COUNTS = 4, VIBRATION_HZ = 10
    "Slow vibration near steady state": the de-meaned steady-state error has a
    peak-to-peak of at least 4 A/D counts at a zero-crossing frequency below 10 Hz.

References
----------
Paper, Section 5, Figs. 7-10; Eq. (30) (H_YR is type 3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pneutrack.metrics import ErrorKey, RunMetrics
from pneutrack.report.evidence import (
    Fmt,
    RunIndex,
    baseline_explanation,
    baseline_rows,
    demand_text,
    heights_text,
    join_parts,
    mm,
    newton,
    pct,
    pooled_stats,
    saturation_text,
    transient_explanation,
    vibration_explanation,
)
from pneutrack.report.friction_study import study_text
from pneutrack.report.summary import Claim, ReproduceSummary, RunRecord, Verdict, names_text

__all__ = [
    "PAPER",
    "PAPER_FACTOR",
    "MUCH_SMALLER",
    "INVARIANT_TOL",
    "VISIBLE",
    "VIBRATION_COUNTS",
    "VIBRATION_HZ",
    "P_STEPS",
    "PROPOSED_STEPS",
    "evaluate_claims",
    "pooled_stats",
]

PAPER = {"mean_e_x": -0.021e-3, "mean_e_f": 0.093, "std_e_x": 0.2e-3, "std_e_f": 2.3}
"""Fig. 8 statistics the paper reports (SI: m, N)."""

PAPER_FACTOR = 3.0
MUCH_SMALLER = 0.5
INVARIANT_TOL = 0.05
VISIBLE = 0.02
VIBRATION_COUNTS = 4
VIBRATION_HZ = 10.0

P_STEPS = ("Fig. 7", "p")
"""The paper's step experiments with the P controller: (figure, controller)."""
PROPOSED_STEPS = ("Fig. 8", "proposed")
"""The paper's step experiments with the proposed controller, whose statistics it reports."""


def _claim(
    cid: str, figure: str, claim: str, measure: str, verdict: Verdict,
    values: Sequence[tuple[str, str]], explanation: str = "", paper: str = "",
) -> Claim:  # fmt: skip
    return Claim(cid, figure, claim, measure, paper, tuple(values), verdict, explanation)


def _not_assessed(cid: str, figure: str, claim: str, what: str) -> Claim:
    return _claim(
        cid, figure, claim, what, "not assessed", [], "the runs needed are not in this set"
    )


def _diverged(cid: str, figure: str, claim: str, measure: str, bad: Sequence[RunRecord]) -> Claim:
    """A claim whose runs include diverged ones: not assessed, and which ones."""
    keys = ", ".join(r.key for r in bad)
    return _claim(
        cid, figure, claim, measure, "not assessed",
        [(f"{r.key} status", r.status) for r in bad],
        f"{keys} did not reach the end of the run ({bad[0].status}); a diverged run feeds "
        "no verdict",
    )  # fmt: skip


def mean_interval(runs: Sequence[RunMetrics], key: ErrorKey) -> tuple[float | None, float]:
    """The pooled steady mean of ``key`` over ``runs`` and its standard error.

    The samples of a steady window are not independent: a limit cycle repeats, and one
    cycle is one independent look at the mean. Each run's window counts as
    ``max(1, f T)`` independent cycles (f its zero-crossing frequency, T its steady
    duration), or as its samples where no frequency was measured; its standard error is
    ``std / sqrt(cycles)``, and the pooled mean's is that of the sample-weighted mean.
    """
    W = sum(m.steady.of(key).n for m in runs)
    if W == 0:
        return None, math.inf
    mean = 0.0
    var = 0.0
    for m in runs:
        st = m.steady.of(key)
        if st.n == 0 or st.mean is None or st.std is None:
            continue
        T = sum(b - a for a, b in m.steady_windows)
        f = m.vibration.of(key).freq_hz
        cycles = max(1.0, f * T) if f else float(st.n)
        w = st.n / W
        mean += w * st.mean
        var += (w * st.std) ** 2 / cycles
    return mean, math.sqrt(var)


def _within_factor(sim: float | None, paper: float) -> bool:
    """A reported spread matched: the simulated one within :data:`PAPER_FACTOR` of it."""
    return sim is not None and paper / PAPER_FACTOR <= abs(sim) <= paper * PAPER_FACTOR


def _mean_verdict(mean: float, half_width: float, limit: float) -> Verdict:
    """A mean judged with its interval ``|mean| +- half_width`` against ``limit``."""
    if abs(mean) + half_width <= limit:
        return "agrees"
    return "disagrees" if abs(mean) - half_width > limit else "indeterminate"


def _fig8_numbers(R: RunIndex) -> list[Claim]:
    s = R.s
    fig, ctrl = PROPOSED_STEPS
    names = R.names(PROPOSED_STEPS)
    claim_base = f"{fig} (proposed controller, steps): "
    pairs = [(n, ctrl) for n in names]
    if not names or not R.have(pairs):
        return [_not_assessed("fig8-stats", fig, claim_base + "error statistics", ", ".join(names))]
    measure_base = (
        f"pooled over the steady-state windows of {' and '.join(names)} (the paper does not "
        "say over which samples; over whole runs the step transients dominate); "
        f"matched within a factor {PAPER_FACTOR:g}"
    )
    bad = R.diverged(pairs)
    if bad:
        return [_diverged("fig8-stats", fig, claim_base + "error statistics", measure_base, bad)]
    runs = [R.by[p].metrics for p in pairs]
    out = []
    keys: tuple[tuple[ErrorKey, Fmt, float], ...] = (
        ("e_x", mm, s.rig.lsb_x),
        ("e_f", newton, s.rig.lsb_F),
    )
    for key, unit_fmt, lsb in keys:
        st = pooled_stats(m.steady.of(key) for m in runs)
        wh = pooled_stats(m.whole.of(key) for m in runs)
        for stat in ("mean", "std"):
            paper = PAPER[f"{stat}_{key}"]
            value, whole = getattr(st, stat), getattr(wh, stat)
            shown = unit_fmt(value, 3)
            verdict: Verdict
            if stat == "std":
                verdict = "agrees" if _within_factor(value, paper) else "disagrees"
            elif value is None:
                verdict = "disagrees"
            else:
                _, se = mean_interval(runs, key)
                limit = max(PAPER_FACTOR * abs(paper), lsb)
                verdict = _mean_verdict(value, 2.0 * se, limit)
                shown += (
                    f" ± {unit_fmt(2.0 * se, 3)} (two standard errors; limit {unit_fmt(limit, 3)})"
                )
            expl = ""
            if verdict == "indeterminate":
                expl = (
                    "the interval of two standard errors spans the limit: the steady "
                    "windows hold too few independent cycles of the error to tell"
                )
            elif verdict != "agrees":
                expl = vibration_explanation(R, names) if key == "e_x" or stat == "std" else ""
                if not expl:
                    expl = transient_explanation(R, names)
            if stat == "std":
                rig = s.rig
                expl = join_parts(
                    expl, study_text(s.friction_study, PAPER_FACTOR, rig.F_c, rig.F_s)
                )
            out.append(
                _claim(
                    f"fig8-{stat}-{key}",
                    fig,
                    f"{claim_base}{stat} of {key} is {unit_fmt(paper, 3)}",
                    measure_base
                    + (
                        f" or below {PAPER_FACTOR:g}x|paper| / one A/D count, with the "
                        "mean's standard error from the number of independent cycles"
                        if stat == "mean"
                        else ""
                    ),
                    verdict,
                    [
                        ("paper", unit_fmt(paper, 3)),
                        ("simulated, steady windows", shown),
                        ("simulated, whole runs", unit_fmt(whole, 3)),
                    ],
                    expl,
                    paper=unit_fmt(paper, 3),
                )
            )
    return out


def _p_interaction(R: RunIndex) -> list[Claim]:
    inter = R.s.interaction
    out = []
    claim = "Fig. 7: the P controller shows interaction between force and position"
    p = inter.get("p")
    if p is None:
        out.append(_not_assessed("p-interaction", "Fig. 7", claim, "interaction runs"))
    else:
        measure = (
            f"single-channel step runs ({R.base(p.runs[0])}'s force step alone, its position "
            "step alone): the held channel's largest |e|, relative to that channel's own step; "
            f"shown when >= {100 * VISIBLE:g} % (the settling band)"
        )
        bad = R.diverged(p.runs)
        if bad:
            out.append(_diverged("p-interaction", "Fig. 7", claim, measure, bad))
        else:
            xf, fx = p.metrics.x_from_F, p.metrics.F_from_x
            ok = xf.relative >= VISIBLE and fx.relative >= VISIBLE
            part = xf.relative >= VISIBLE or fx.relative >= VISIBLE
            out.append(
                _claim(
                    "p-interaction",
                    "Fig. 7",
                    claim,
                    measure,
                    "agrees" if ok else ("partly" if part else "disagrees"),
                    [
                        (
                            "x excursion from the F step",
                            f"{mm(xf.max_abs, 2)} ({pct(100 * xf.relative)} of the x step)",
                        ),
                        (
                            "F excursion from the x step",
                            f"{newton(fx.max_abs, 1)} ({pct(100 * fx.relative)} of the F step)",
                        ),
                    ],
                )
            )
    claim = "Eq. (19): the proposed controller removes the interaction"
    q = inter.get("proposed")
    if q is None or p is None:
        out.append(_not_assessed("proposed-interaction", "Figs. 7-8", claim, "interaction runs"))
        return out
    measure = (
        "same single-channel runs as for P; agrees when the proposed controller's "
        f"excursions are smaller than P's and below {100 * VISIBLE:g} % of the own step"
    )
    bad = R.diverged([*q.runs, *p.runs])
    if bad:
        out.append(_diverged("proposed-interaction", "Figs. 7-8", claim, measure, bad))
        return out
    rows = []
    ok_all = True
    for lab, fmt, qe, pe in (
        ("x from the F step", mm, q.metrics.x_from_F, p.metrics.x_from_F),
        ("F from the x step", newton, q.metrics.F_from_x, p.metrics.F_from_x),
    ):
        smaller = qe.relative < pe.relative
        ok_all &= smaller and qe.relative < VISIBLE
        rows.append(
            (lab, f"proposed {fmt(qe.max_abs)} ({pct(100 * qe.relative)}) vs P "
                  f"{fmt(pe.max_abs)} ({pct(100 * pe.relative)})")
        )  # fmt: skip
    expl = ""
    if not ok_all:
        lin = R.s.linear.get("proposed")
        nan = float("nan")
        expl = (
            f"With the linear model the cross terms are zero to round-off "
            f"({lin.x_per_F if lin else nan:.1e} m/N, "
            f"{lin.F_per_x if lin else nan:.1e} N/m). "
        )
        single = [r for key in q.runs if (r := R.by.get(key)) is not None]
        hF = [h for r in single for h in r.scenario.step_heights("F")]
        hx = [h for r in single for h in r.scenario.step_heights("x")]
        if lin is not None and hF and hx:
            expl += (
                f"Unsaturated, the {heights_text(hF, 'N')} step alone asks "
                f"{lin.u_a_per_N * max(map(abs, hF)):.1f} V of u_a and "
                f"{lin.u_b_per_N * max(map(abs, hF)):.1f} V of u_b, the "
                f"{heights_text(hx, 'm')} step alone {lin.u_a_per_m * max(map(abs, hx)):.1f} V "
                f"of u_a and {lin.u_b_per_m * max(map(abs, hx)):.1f} V of u_b. "
            )
        expl += (
            f"On the rig, {saturation_text(single, R.s.rig.u_max)}: a valve held at its "
            "limit breaks the cancellation the non-interaction controller relies on, and the "
            "other channel moves. The rest of what the model leaves out (orifice flow, "
            "friction, valve dynamics) adds to it."
        )
    out.append(
        _claim(
            "proposed-interaction",
            "Figs. 7-8",
            claim,
            measure,
            "agrees" if ok_all else "disagrees",
            rows,
            expl,
        )  # fmt: skip
    )
    return out


def _p_vibration(R: RunIndex) -> Claim:
    fig, ctrl = P_STEPS
    claim = f"{fig}: with the P controller slow vibrations appear near the steady state"
    names = [n for n in R.names(P_STEPS) if (n, ctrl) in R.by]
    if not names:
        what = ", ".join(R.names(P_STEPS)) or fig
        return _not_assessed("p-vibration", fig, claim, f"{what} with P")
    lim_x = VIBRATION_COUNTS * R.s.rig.lsb_x
    measure = (
        f"de-meaned e_x in the steady window: peak-to-peak >= {VIBRATION_COUNTS} A/D counts "
        f"({mm(lim_x, 2)}) at a zero-crossing frequency below {VIBRATION_HZ:g} Hz"
    )
    bad = R.diverged((n, ctrl) for n in names)
    if bad:
        return _diverged("p-vibration", fig, claim, measure, bad)
    rows = []
    hits = 0
    for n in names:
        v = R.by[(n, ctrl)].metrics.vibration.e_x
        if v.p2p is None or v.freq_hz is None:
            continue
        hit = v.p2p >= lim_x and 0 < v.freq_hz < VIBRATION_HZ
        hits += hit
        rows.append(
            (f"{n} e_x, steady window", f"{mm(v.p2p, 2)} peak-to-peak at {v.freq_hz:.1f} Hz")
        )
    verdict: Verdict = (
        "agrees" if hits == len(rows) and rows else ("partly" if hits else "disagrees")
    )
    expl = ""
    if verdict != "agrees":
        expl = "On a plant without stiction (e.g. --plant paper) a P loop settles without hunting."
    return _claim("p-vibration", fig, claim, measure, verdict, rows, expl)


def _p_large_errors(R: RunIndex) -> Claim:
    fig, ctrl = P_STEPS
    claim = f"{fig}: the P controller leaves large errors in the transient and the steady state"
    pairs = R.same_references(P_STEPS, "proposed")
    p_text = names_text([n for n, _ in pairs])
    q_text = names_text([q for _, q in pairs])
    names = [(n, q) for n, q in pairs if (n, ctrl) in R.by and (q, "proposed") in R.by]
    if not names:
        return _not_assessed(
            "p-large-errors", fig, claim, f"{p_text} with P and {q_text} with proposed"
        )
    measure = (
        f"P ({p_text}) against the proposed controller on the same references ({q_text}): "
        "steady-window and whole-run RMS errors larger for P"
    )
    bad = R.diverged([x for n, q in names for x in ((n, ctrl), (q, "proposed"))])
    if bad:
        return _diverged("p-large-errors", fig, claim, measure, bad)
    rows = []
    ok_steady = True
    ok_whole = True
    keys: tuple[tuple[ErrorKey, Fmt], ...] = (("e_x", mm), ("e_f", newton))
    for n, qn in names:
        p, q = R.by[(n, ctrl)].metrics, R.by[(qn, "proposed")].metrics
        for key, fmt in keys:
            ps, qs = p.steady.of(key), q.steady.of(key)
            pw, qw = p.whole.of(key), q.whole.of(key)
            if ps.rms is not None and qs.rms is not None:
                ok_steady &= ps.rms > qs.rms
                rows.append(
                    (
                        f"{n} {key} steady mean / RMS",
                        f"P {fmt(ps.mean)} / {fmt(ps.rms)} vs proposed "
                        f"{fmt(qs.mean)} / {fmt(qs.rms)}",
                    )
                )  # fmt: skip
            ok_whole &= (pw.rms or 0.0) > (qw.rms or 0.0)
            rows.append((f"{n} {key} whole-run RMS", f"P {fmt(pw.rms)} vs proposed {fmt(qw.rms)}"))
    verdict: Verdict = (
        "agrees" if ok_steady and ok_whole else ("partly" if ok_steady or ok_whole else "disagrees")
    )
    rows += baseline_rows(R, list(dict.fromkeys(q for _, q in names)))
    expl = ""
    if verdict != "agrees":
        steps = R.names(PROPOSED_STEPS)
        expl = join_parts(
            transient_explanation(R, steps) if not ok_whole else "",
            vibration_explanation(R, steps) if not ok_steady else "",
        )
    return _claim("p-large-errors", fig, claim, measure, verdict, rows, expl)


def _invariance(R: RunIndex) -> list[Claim]:
    inv = R.s.transient_invariance
    out = []
    for cid, ctrl, fig, claim, want_invariant in (
        ("p-transient-changes", "p", "Fig. 7",
         "Fig. 7: the P controller's transient changes with the reference", False),
        ("proposed-transient-invariant", "proposed", "Fig. 8",
         "Fig. 8: the proposed controller's transient does not change with the reference", True),
    ):  # fmt: skip
        d = inv.get(ctrl)
        if d is None or d.F is None and d.x is None:
            out.append(_not_assessed(cid, fig, claim, "both step scenarios"))
            continue
        measure = (
            "step responses normalized by their height, (y - y(t_s)) / h, over "
            f"{d.horizon:g} s, compared across {', '.join(d.scenarios)}; unchanged "
            "when they differ by at most "
            f"{100 * INVARIANT_TOL:g} % of the step"
        )
        bad = R.diverged((n, ctrl) for n in d.scenarios)
        if bad:
            out.append(_diverged(cid, fig, claim, measure, bad))
            continue
        spreads = [v for v in (d.F, d.x) if v is not None]
        invariant = all(v <= INVARIANT_TOL for v in spreads)
        ok = invariant if want_invariant else not invariant
        rows = [
            ("force, largest difference", pct(None if d.F is None else 100 * d.F) + " of the step"),
            (
                "position, largest difference",
                pct(None if d.x is None else 100 * d.x) + " of the step",
            ),
        ]
        expl = ""
        lin = R.s.linear.get(ctrl)
        if not ok and want_invariant and lin is not None:
            runs = [r for n in d.scenarios if (r := R.get(n, ctrl)) is not None]
            hF = [h for r in runs for h in r.scenario.step_heights("F")]
            hx = [h for r in runs for h in r.scenario.step_heights("x")]
            asks = ""
            if hF and hx:
                asks = (
                    f": unsaturated, the {heights_text(hF, 'N')} / {heights_text(hx, 'm')} "
                    f"steps ask for {demand_text(lin, hF[0], hx[0])}"
                )
            expl = (
                "Shape invariance holds for a linear loop. Here "
                f"{saturation_text(runs, R.s.rig.u_max)}{asks}"
                ", so the response depends on the step's size and direction "
                "(A1 != A2, supply and exhaust flows differ), and friction adds a "
                "direction-dependent force. On the paper plant, with steps small enough not to "
                "saturate, the normalized responses agree (checked by the project's tests)."
            )
        out.append(_claim(cid, fig, claim, measure, "agrees" if ok else "disagrees", rows, expl))
    return out


def _smaller_errors(R: RunIndex) -> list[Claim]:
    out = []
    for fig in R.cat.figures("proposed"):
        scen = R.cat.figure(fig, "proposed")
        kinds = sorted({s.reference_kind for s in scen})
        label = kinds[0] if len(kinds) == 1 else "mixed"
        cid = f"smaller-{label.replace('/', '-')}"
        names = [s.name for s in scen]
        claim = f"{fig}: the proposed controller's errors are much smaller than P's ({label})"
        pairs = [n for n in names if (n, "p") in R.by and (n, "proposed") in R.by]
        if not pairs:
            out.append(_not_assessed(cid, fig, claim, ", ".join(names)))
            continue
        measure = (
            f"whole-run RMS of e_x and e_f, proposed / P <= {MUCH_SMALLER:g} on each "
            "scenario and channel"
        )
        bad = R.diverged((n, c) for n in pairs for c in ("p", "proposed"))
        if bad:
            out.append(_diverged(cid, fig, claim, measure, bad))
            continue
        rows = []
        n_ok = 0
        n_all = 0
        keys: tuple[tuple[ErrorKey, Fmt], ...] = (("e_x", mm), ("e_f", newton))
        for n in pairs:
            p, q = R.by[(n, "p")].metrics, R.by[(n, "proposed")].metrics
            for key, fmt in keys:
                pr, qr = p.whole.of(key).rms, q.whole.of(key).rms
                ratio = (qr or 0.0) / pr if pr else math.inf
                good = ratio <= MUCH_SMALLER
                n_ok += good
                n_all += 1
                rows.append(
                    (
                        f"{n} {key} whole-run RMS",
                        f"proposed {fmt(qr)} vs P {fmt(pr)} (ratio {ratio:.2f})",
                    )
                )
        verdict: Verdict = "agrees" if n_ok == n_all else ("partly" if n_ok else "disagrees")
        rows += baseline_rows(R, pairs)
        expl = ""
        if verdict != "agrees":
            expl = join_parts(
                baseline_explanation(R, pairs, MUCH_SMALLER),
                transient_explanation(R, [n for n in pairs if R.by[(n, "proposed")].metrics.steps]),
                vibration_explanation(R, pairs),
            )
        out.append(_claim(cid, fig, claim, measure, verdict, rows, expl))
    return out


def evaluate_claims(summary: ReproduceSummary) -> tuple[Claim, ...]:
    """Judge every claim of Section 5 from ``summary`` (see the module docstring).

    ``summary.claims`` is not read. Returns the claims in a fixed order: the Fig. 8
    statistics, interaction, vibration and errors of P, transient invariance, and the
    errors of the proposed controller against P per figure.
    """
    R = RunIndex(summary)
    claims: list[Claim] = []
    claims += _fig8_numbers(R)
    claims += _p_interaction(R)
    claims.append(_p_vibration(R))
    claims.append(_p_large_errors(R))
    claims += _invariance(R)
    claims += _smaller_errors(R)
    return tuple(claims)
