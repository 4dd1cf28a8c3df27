"""The reproduction's summary from its runs: interaction, transient invariance, linear loops.

:func:`summarize` builds the :class:`~pneutrack.report.summary.ReproduceSummary` from the runs'
records, without reading any file: the interaction comes from the two single-channel runs'
metrics (:func:`pneutrack.metrics.interaction_from_runs`), the transient invariance from the
step runs' normalized responses (:func:`step_responses`, computed where the run's log is in
memory), and the claims from :func:`pneutrack.report.claims.evaluate_claims`.

Which runs: the interaction halves are the ``interaction`` runs derived from the same
scenario (the one with force steps only, the one with position steps only); the
transient invariance of a controller compares the step scenarios of the figure that shows
it (:meth:`~pneutrack.report.summary.Catalogue.step_figure`: Fig. 7 for P, Fig. 8 for the
proposed controller, the first step figure for a controller the paper does not show).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from pneutrack._types import Array
from pneutrack.lti import LinearErrors, LinearSummary, forced_response
from pneutrack.metrics import (
    StepLike,
    interaction_from_runs,
    normalized_step_response,
    response_spread,
)
from pneutrack.params import RigParams
from pneutrack.report.claims import evaluate_claims
from pneutrack.report.friction_study import FrictionPoint
from pneutrack.report.summary import (
    Catalogue,
    InteractionRecord,
    Invariance,
    ReproduceSummary,
    RigFigures,
    RunRecord,
    controller_order,
    is_beyond,
    row_base,
    scenario_order,
)
from pneutrack.results import SimResult
from pneutrack.scenarios import Scenario

__all__ = [
    "TRANSIENT_HORIZON",
    "StepResponses",
    "step_responses",
    "linear_baseline",
    "linear_loops",
    "paper_scenarios",
    "summarize",
]

TRANSIENT_HORIZON = 1.0
"""Seconds of each step response compared by the transient-invariance metric."""

StepResponses = tuple[tuple[str, Array], ...]
"""A run's normalized step responses: ``(channel, (y - y(t_s)) / h)`` per step, in order."""


def step_responses(
    result: SimResult, steps: Sequence[StepLike], horizon: float = TRANSIENT_HORIZON
) -> StepResponses:
    """:func:`pneutrack.metrics.normalized_step_response` of every non-zero step."""
    return tuple(
        (s.channel, normalized_step_response(result, s, horizon)) for s in steps if s.height != 0.0
    )


def linear_loops(rig: RigParams, controllers: Sequence[str]) -> dict[str, LinearSummary]:
    """:func:`pneutrack.loops.linear_summary` of each controller, as report records."""
    from pneutrack.design import design
    from pneutrack.loops import linear_summary
    from pneutrack.scenarios import load_scenario

    d = design(rig)
    steps = load_scenario("fig8a", rig)  # the paper's simultaneous steps (Figs. 7-8)
    pair = (steps.step_heights("F")[0], steps.step_heights("x")[0])
    return {c: linear_summary(d, c, pair=pair) for c in controllers}


def paper_scenarios(runs: Sequence[RunRecord]) -> list[Scenario]:
    """The scenarios of the paper's figures among ``runs`` (each once), as run."""
    by: dict[str, Scenario] = {}
    for r in runs:
        if r.group == "paper" and r.scenario.paper.figure:
            by.setdefault(r.name, r.scenario)
    return list(by.values())


def linear_baseline(
    rig: RigParams, controllers: Sequence[str], scenarios: Sequence[Scenario]
) -> dict[str, dict[str, LinearErrors]]:
    """Scenario -> controller -> RMS errors of the scenario's references on the paper's own
    linear model (:class:`~pneutrack.lti.LinearErrors`): the sampled loop of H(s) with the
    discrete controller, unsaturated, from the operating point."""
    from pneutrack.design import design
    from pneutrack.loops import sampled_closed_loop

    d = design(rig)
    Ts = rig.timing.Ts
    loops = {c: sampled_closed_loop(d, c) for c in controllers}
    out: dict[str, dict[str, LinearErrors]] = {}
    for sc in scenarios:
        t = np.arange(sc.n_samples(rig), dtype=np.float64) * Ts
        r = sc.deviations(t)
        steady = np.zeros(len(t), dtype=bool)
        for a, b in sc.steady:
            steady |= (t >= a) & (t <= b)
        row = {}
        for c, loop in loops.items():
            e = r - forced_response(loop.A, loop.B, loop.C[:2], loop.D[:2], r)
            rms = np.sqrt(np.mean(e**2, axis=0))
            st = np.sqrt(np.mean(e[steady] ** 2, axis=0)) if steady.any() else (None, None)
            row[c] = LinearErrors(
                float(rms[0]), float(rms[1]),
                None if st[0] is None else float(st[0]), None if st[1] is None else float(st[1]),
            )  # fmt: skip
        out[sc.name] = row
    return out


def _interaction(runs: Sequence[RunRecord], controller: str) -> InteractionRecord | None:
    halves: dict[str, dict[str, RunRecord]] = {}
    for r in runs:
        if r.group == "interaction" and r.controller == controller and r.scenario.derived_from:
            chans = {s.channel for s in r.scenario.steps if s.height != 0.0}
            if len(chans) == 1:
                halves.setdefault(r.scenario.derived_from, {})[chans.pop()] = r
    for pair in halves.values():
        if "F" in pair and "x" in pair:
            fo, xo = pair["F"], pair["x"]
            m = interaction_from_runs(fo.metrics, xo.metrics)
            return InteractionRecord(m, ((fo.name, controller), (xo.name, controller)))
    return None


def _invariance(
    runs: Sequence[RunRecord],
    catalogue: Catalogue,
    controller: str,
    responses: Callable[[RunRecord], StepResponses],
) -> Invariance | None:
    fig = catalogue.step_figure(row_base(controller))  # the row beyond: Fig. 8's, as proposed
    if fig is None:
        return None
    by = {(r.name, r.controller): r for r in runs if r.group == "paper"}
    chosen = [
        by[(s.name, controller)]
        for s in catalogue.figure(fig)
        if s.reference_kind == "steps" and (s.name, controller) in by
    ]
    if not chosen:
        return None
    resp = [responses(r) for r in chosen]

    def spread(ch: str) -> float | None:
        return response_spread([y for rr in resp for c, y in rr if c == ch])

    return Invariance(tuple(r.name for r in chosen), TRANSIENT_HORIZON, spread("F"), spread("x"))


def summarize(
    runs: Sequence[RunRecord],
    rig: RigParams,
    responses: Callable[[RunRecord], StepResponses],
    linear: Mapping[str, LinearSummary] | None = None,
    baseline: Mapping[str, Mapping[str, LinearErrors]] | None = None,
    friction_study: Sequence[FrictionPoint] = (),
) -> ReproduceSummary:
    """The top-level summary: runs, interaction, transient invariance, linear loops, claims.

    Parameters
    ----------
    runs : sequence of RunRecord
        Every run, in any order (sorted here: paper order, then controller order).
    rig : RigParams
        The figures the claims quote (valve limit, A/D counts, friction).
    responses : callable
        ``responses(run)``: the run's :func:`step_responses`; asked only for the step runs
        the transient invariance compares.
    linear : mapping, optional
        :func:`linear_loops` per controller, computed when not given.
    baseline : mapping, optional
        :func:`linear_baseline` of the paper's scenarios, computed when not given.
    friction_study : sequence of FrictionPoint
        The friction study's points (:mod:`pneutrack.reproduce.friction_study`), if run.
    """
    ordered = tuple(
        sorted(runs, key=lambda r: (*scenario_order(r.name), controller_order(r.controller)))
    )
    ctrls = sorted({r.controller for r in ordered}, key=controller_order)
    catalogue = Catalogue.of(ordered)
    interaction = {c: i for c in ctrls if (i := _interaction(ordered, c)) is not None}
    invariance = {
        c: v for c in ctrls if (v := _invariance(ordered, catalogue, c, responses)) is not None
    }
    paper_ctrls = [c for c in ctrls if not is_beyond(c)]
    if baseline is None:
        baseline = linear_baseline(rig, paper_ctrls, paper_scenarios(ordered))
    summary = ReproduceSummary(
        runs=ordered,
        rig=RigFigures.of(rig),
        interaction=interaction,
        transient_invariance=invariance,
        linear=dict(linear) if linear is not None else linear_loops(rig, paper_ctrls),
        baseline={n: dict(v) for n, v in baseline.items()},
        friction_study=tuple(friction_study),
    )
    return replace(summary, claims=evaluate_claims(summary))
