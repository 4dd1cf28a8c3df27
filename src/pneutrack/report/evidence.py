"""The evidence the claims read: runs by (scenario, controller), formatting, explanation prose.

:class:`RunIndex` is the summary's runs with the scenario :class:`~pneutrack.report.summary.
Catalogue`; its :meth:`~RunIndex.get` returns only runs that went to their end, so a
diverged run never feeds a number into a verdict or an explanation. The explanation
functions assemble, from further metrics, why the simulation disagrees with a claim: the
linear loop's overshoot (H_YR is type 3, Eq. 30) and the unsaturated commands (above the
valves' +-u_max the integrators wind up), saturation,
the steady-state limit cycle against friction, and the diagnostic runs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Protocol

from pneutrack.lti import LinearSummary
from pneutrack.metrics import ErrorStats, RunMetrics
from pneutrack.report.summary import Catalogue, Claim, ReproduceSummary, RunRecord

__all__ = [
    "Fmt",
    "mm",
    "newton",
    "pct",
    "heights_text",
    "pooled_stats",
    "RunIndex",
    "not_used",
    "saturation_text",
    "transient_explanation",
    "vibration_explanation",
]


class Fmt(Protocol):
    """A formatter of a value in SI to mm or N text (:func:`mm`, :func:`newton`)."""

    def __call__(self, v: float | None, digits: int = ...) -> str: ...


def mm(v: float | None, digits: int = 3) -> str:
    """Metres as a millimetre string."""
    return "n/a" if v is None else f"{1e3 * v:.{digits}f} mm"


def newton(v: float | None, digits: int = 2) -> str:
    """Newtons as a string."""
    return "n/a" if v is None else f"{v:.{digits}f} N"


def pct(v: float | None, digits: int = 1) -> str:
    """A percentage as a string."""
    return "n/a" if v is None else f"{v:.{digits}f} %"


def heights_text(heights: Iterable[float], unit: str) -> str:
    """Step heights as prose: "±500 N" for +500 and -500, else "+500, -250 N"."""
    hs = list(heights)
    mags = {abs(h) for h in hs}
    if len(mags) == 1:
        sign = {h > 0 for h in hs}
        pre = "±" if len(sign) == 2 else ("+" if True in sign else "-")
        return f"{pre}{mags.pop():g} {unit}"
    return ", ".join(f"{h:+g}" for h in hs) + f" {unit}"


def pooled_stats(stats: Iterable[ErrorStats]) -> ErrorStats:
    """Mean, std, RMS and max |e| over the union of samples of several :class:`ErrorStats`."""
    n = 0
    s1 = 0.0
    s2 = 0.0
    peak: float | None = None
    for st in stats:
        if st.n == 0 or st.mean is None or st.rms is None:
            continue
        n += st.n
        s1 += st.n * st.mean
        s2 += st.n * st.rms**2
        if st.max_abs is not None:
            peak = st.max_abs if peak is None else max(peak, st.max_abs)
    if n == 0:
        return ErrorStats(None, None, None, None, 0)
    mean = s1 / n
    return ErrorStats(mean, math.sqrt(max(s2 / n - mean * mean, 0.0)), math.sqrt(s2 / n), peak, n)


class RunIndex:
    """The summary's runs by (scenario, controller), and the scenarios' metadata."""

    def __init__(self, summary: ReproduceSummary) -> None:
        self.s = summary
        self.by = {(r.name, r.controller): r for r in summary.runs}
        self.cat = Catalogue.of(summary.runs)

    def get(self, scenario: str, controller: str) -> RunRecord | None:
        """The run if it is present and went to its end; a diverged run is never returned."""
        r = self.by.get((scenario, controller))
        return r if r is not None and r.ok else None

    def have(self, pairs: Iterable[tuple[str, str]]) -> bool:
        """Every run is present (whatever its status)."""
        return all(p in self.by for p in pairs)

    def diverged(self, pairs: Iterable[tuple[str, str]]) -> list[RunRecord]:
        """The runs among ``pairs`` that are present and did not reach their end."""
        return [r for p in pairs if (r := self.by.get(p)) is not None and not r.ok]

    def names(self, figure: tuple[str, str]) -> list[str]:
        """Names of the scenarios of ``(figure, controller)``, in the paper's order."""
        return [s.name for s in self.cat.figure(*figure)]

    def same_references(self, figure: tuple[str, str], other: str) -> list[tuple[str, str]]:
        """(scenario of ``figure``, scenario with its references on which the paper shows the
        controller ``other``) for every scenario of ``(figure, controller)`` that has one:
        the scenario itself when one of its figures shows ``other`` (fig8a is Fig. 7(a) with
        P and Fig. 8(a) with the proposed controller), else its ``compare_with``."""
        out = []
        for s in self.cat.figure(*figure):
            q = self.cat.same_references(s, other)
            if q is not None:
                out.append((s.name, q.name))
        return out

    def diagnostic(
        self, names: Sequence[str], *, anti_windup: bool = False, viscous_only: bool = False
    ) -> RunRecord | None:
        """The proposed controller's diagnostic run with this variant (any status),
        preferring one derived from a scenario of ``names``."""
        found = [
            r
            for r in self.s.runs
            if r.group == "diagnostic"
            and r.controller == "proposed"
            and r.variant.anti_windup == anti_windup
            and r.variant.viscous_only == viscous_only
        ]
        preferred = [r for r in found if r.scenario.derived_from in names]
        return next(iter(preferred or found), None)

    def base(self, key: tuple[str, str]) -> str:
        """The scenario a derived run was built from ('the base scenario' if unknown)."""
        r = self.by.get(key)
        if r is None or not r.scenario.derived_from:
            return "the base scenario"
        return r.scenario.derived_from


def not_used(bad: Sequence[RunRecord]) -> str:
    """A sentence naming the diverged runs left out of an explanation ('' when none)."""
    if not bad:
        return ""
    return "Not used (diverged): " + "; ".join(f"{r.key} ({r.status})" for r in bad) + "."


def saturation_text(runs: Sequence[RunRecord], u_max: float) -> str:
    """How often each run's valves sat at the ``u_max`` [V] limit."""
    parts = []
    for r in runs:
        sat = r.metrics.saturation
        parts.append(
            f"{r.name}/{r.controller}: u_a {100 * sat.u_a:.1f} %, "
            f"u_b {100 * sat.u_b:.1f} % of samples"
        )
    return f"valves at the ±{u_max:g} V limit ({'; '.join(parts)})"


def _overshoots(m: RunMetrics) -> dict[str, float]:
    out: dict[str, float] = {}
    for s in m.steps:
        out[s.channel] = max(out.get(s.channel, 0.0), s.overshoot_pct)
    return out


def demand_text(lin: LinearSummary, hF: float, hx: float) -> str:
    """What the linear loop asks of the valves for steps of ``hF`` [N] and ``hx`` [m] taken
    at once: the summed responses where they are the pair the summary holds
    (:attr:`~pneutrack.lti.LinearSummary.u_a_pair`), else each step's own demand, said so."""
    pF, px, ua, ub = lin.pair_F, lin.pair_x, lin.u_a_pair, lin.u_b_pair
    same = (
        pF is not None and px is not None and ua is not None and ub is not None
        and math.isclose(abs(hF), abs(pF)) and math.isclose(abs(hx), abs(px))
        and (hF * hx > 0) == (pF * px > 0)  # the same relative sign: the same demand
    )  # fmt: skip
    if same:
        return (
            f"{ua:.1f} V on u_a and {ub:.1f} V on u_b with both steps at "
            f"once (alone, the force step asks {lin.u_a_per_N * abs(hF):.1f} V of u_a and the "
            f"position step {lin.u_b_per_m * abs(hx):.1f} V of u_b; the cross terms are "
            f"{lin.u_b_per_N * abs(hF):.1f} V on u_b and {lin.u_a_per_m * abs(hx):.1f} V on u_a)"
        )
    return (
        f"{lin.u_a_per_N * abs(hF):.1f} V on u_a for the force step alone and "
        f"{lin.u_b_per_m * abs(hx):.1f} V on u_b for the position step alone"
    )


PART = "\n\n"
"""Separates the parts of an explanation (:func:`join_parts`): a part that an earlier claim
already explained is rendered once and linked (:func:`written_once`)."""


def join_parts(*parts: str) -> str:
    """An explanation of the non-empty ``parts``, each kept whole (:data:`PART`)."""
    return PART.join(p.strip() for p in parts if p.strip())


def written_once(claims: Sequence[Claim]) -> dict[str, list[tuple[str, Claim | None]]]:
    """Claim id -> its explanation's parts, each with None where it is written, or the
    earlier claim that wrote the same part (where a report links to it instead)."""
    first: dict[str, Claim] = {}
    out: dict[str, list[tuple[str, Claim | None]]] = {}
    for c in claims:
        items: list[tuple[str, Claim | None]] = []
        for part in c.explanation.split(PART) if c.explanation else ():
            if part.strip():
                f = first.setdefault(part.strip(), c)
                items.append((part.strip(), None if f is c else f))
        out[c.id] = items
    return out


BASELINE = "paper plant, linear, unsaturated"
"""The label of the baseline: the scenario on the paper's own linear model (H(s) of Eq. 11
with the sampled controller, no saturation, no Coulomb friction or stiction, no noise)."""


def baseline_ratios(R: RunIndex, name: str) -> tuple[float, float] | None:
    """Whole-run RMS ratios proposed / P (e_f, e_x) of scenario ``name`` on the baseline
    (:data:`BASELINE`); None when the summary has no baseline for it."""
    row = R.s.baseline.get(name, {})
    p, q = row.get("p"), row.get("proposed")
    if p is None or q is None or not p.rms_e_f or not p.rms_e_x:
        return None
    return q.rms_e_f / p.rms_e_f, q.rms_e_x / p.rms_e_x


def baseline_rows(R: RunIndex, names: Sequence[str]) -> list[tuple[str, str]]:
    """A claim's evidence rows of the baseline: proposed against P per scenario of ``names``."""
    rows = []
    for n in names:
        row = R.s.baseline.get(n, {})
        p, q, ratio = row.get("p"), row.get("proposed"), baseline_ratios(R, n)
        if p is None or q is None or ratio is None:
            continue
        rows.append(
            (
                f"{n} whole-run RMS, {BASELINE}",
                f"e_x proposed {mm(q.rms_e_x)} vs P {mm(p.rms_e_x)} (ratio {ratio[1]:.2f}); "
                f"e_f {newton(q.rms_e_f)} vs {newton(p.rms_e_f)} (ratio {ratio[0]:.2f})",
            )
        )
    return rows


def baseline_explanation(R: RunIndex, names: Sequence[str], limit: float) -> str:
    """Why a ratio threshold is missed when the paper's own linear model misses it too."""
    over = []
    for n in names:
        ratio = baseline_ratios(R, n)
        if ratio is None:
            continue
        over += [
            f"{n} {k} {v:.2f}" for k, v in zip(("e_f", "e_x"), ratio, strict=True) if v > limit
        ]
    if not over:
        return ""
    return (
        f"The threshold is out of reach of the paper's own model: on the {BASELINE} loop "
        f"(H(s) of Eq. 11 with the same sampled controllers) the ratios are already above "
        f"{limit:g} ({'; '.join(over)}). The type-3 reference model's overshoot costs the "
        "proposed controller RMS during every step (docs/derivations.md), so the rig's "
        "ratios are to be read against these, not against the threshold alone."
    )


def transient_explanation(R: RunIndex, names: Sequence[str]) -> str:
    """Why the proposed controller's step transients are large: the type-3 reference model
    and the valve demand, measured."""
    s = R.s
    lin = s.linear.get("proposed")
    runs = [r for n in names if (r := R.get(n, "proposed")) is not None]
    if lin is None or not runs:
        return ""
    obs = [_overshoots(r.metrics) for r in runs]
    obs_F = max((o.get("F", 0.0) for o in obs), default=0.0)
    obs_x = max((o.get("x", 0.0) for o in obs), default=0.0)

    def height(ch: str) -> float:
        return max(
            (abs(st.height) for r in runs for st in r.metrics.steps if st.channel == ch),
            default=0.0,
        )

    hF, hx = height("F"), height("x")
    text = (
        f"H_YR is type 3 (Eq. 30; docs/derivations.md): the step error has zero integral, so "
        f"the linear loop with "
        f"H(s) overshoots by {lin.overshoot_F_pct:.0f} % (force) and "
        f"{lin.overshoot_x_pct:.0f} % (position) by design; observed "
        f"{obs_F:.0f} % and {obs_x:.0f} %. "
    )
    if hF or hx:
        text += (
            f"Unsaturated, these steps would ask for {demand_text(lin, hF, hx)}; "
            f"{saturation_text(runs, s.rig.u_max)}, "
            f"and the controller's integrators wind up. "
        )
    aw = R.diagnostic(names, anti_windup=True)
    if aw is not None and aw.ok:
        o = _overshoots(aw.metrics)
        w = aw.metrics.whole
        text += (
            f"Diagnostic {aw.scenario.derived_from} with anti-windup (not the paper's "
            f"controller): overshoot {o.get('F', 0.0):.0f} % (force) and {o.get('x', 0.0):.0f} % "
            f"(position), whole-run RMS e_x {mm(w.e_x.rms)}, e_f {newton(w.e_f.rms)}."
        )
    bad = R.diverged([(n, "proposed") for n in names]) + ([aw] if aw and not aw.ok else [])
    return text.rstrip() + " " + not_used(bad) if bad else text


def vibration_explanation(R: RunIndex, names: Sequence[str]) -> str:
    """Why the proposed controller's steady errors are large: the limit cycle against
    friction, measured on ``names``, and the viscous-friction diagnostic."""
    s = R.s
    parts = []
    for n in names:
        r = R.get(n, "proposed")
        if r is None:
            continue
        v = r.metrics.vibration.e_x
        if v.p2p is None or v.freq_hz is None:
            continue
        if not v.reference_constant:
            continue  # a tracking error, not a vibration about a steady state
        parts.append(f"{n}: {mm(v.p2p, 2)} peak-to-peak at {v.freq_hz:.1f} Hz")
    text = ""
    if parts:
        text = (
            "The proposed controller's position error hunts in a limit cycle near steady state ("
            + "; ".join(parts)
            + f"): its integrators against the rig's Coulomb friction ({s.rig.F_c:g} N) "
            f"and stiction (breakaway {s.rig.F_s:g} N) make the pistons stick and slip. "
        )
    vis = R.diagnostic(names, viscous_only=True)
    if vis is not None and vis.ok and vis.metrics.steady.e_x.std is not None:
        m = vis.metrics
        text += (
            f"Diagnostic {vis.scenario.derived_from} with viscous friction only: steady std e_x "
            f"{mm(m.steady.e_x.std)}, e_f {newton(m.steady.e_f.std)}, "
            f"vibration {mm(m.vibration.e_x.p2p, 3)} peak-to-peak."
        )
    bad = R.diverged([(n, "proposed") for n in names]) + ([vis] if vis and not vis.ok else [])
    return (text + " " + not_used(bad)).strip() if bad else text
