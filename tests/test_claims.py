"""What the simulation shows for each of the paper's Section 5 claims, pinned with numbers.

Each test names a claim (Figs. 7-10) and checks what the virtual rig (or the paper plant,
where the claim is about the model) does. Where the simulation does not support a claim,
the test pins the finding and its reason; nothing is tuned to make a claim pass.

Reference values: the P controller's steady-state errors are a hand derivation. At rest
(v = 0, dP/dt = 0) the deviation-form valve flows of Eqs. (7)-(10) vanish, so each chamber
holds ``k_p0 (P - P_0) = k_q u``; the force is then
F = F* + (A1 + A2)(k_qa u_a + k_qb u_b)/k_p0 with F* = 2 (A1 P10 - A2 P20) = 15.6 N (Table 1's
pressures do not make F0 = 0: the plant holds F0 with small valve offsets, which a P
controller only has as errors) and, without Coulomb friction, the piston balance gives
k_qb u_b = k_qa u_a. With u_a = K_PF e_f, u_b = K_PX e_x::

    e_f = (F0 + F_step - F*) / (1 + 2 K_PF k_qa (A1 + A2) / k_p0),
    e_x = K_PF k_qa e_f / (K_PX k_qb)

independent of the chamber volumes, hence exact for the nonlinear paper plant.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pneutrack._types import CHANNELS
from pneutrack.design import design
from pneutrack.discrete import build_controller
from pneutrack.loops import linear_summary
from pneutrack.lti import LinearSummary
from pneutrack.metrics import (
    RunMetrics,
    interaction_metrics,
    normalized_step_response,
    run_metrics,
)
from pneutrack.params import RigParams
from pneutrack.plant import Plant
from pneutrack.report.claims import evaluate_claims, pooled_stats
from pneutrack.report.summary import (
    Claim,
    InteractionRecord,
    Invariance,
    ReproduceSummary,
    RigFigures,
    RunRecord,
)
from pneutrack.reproduce import interaction_scenarios
from pneutrack.reproduce.planning import diagnostic_scenario
from pneutrack.results import SimResult
from pneutrack.scenarios import SCENARIOS, PaperInfo, Scenario, Step, load_scenario
from pneutrack.sim import simulate

DISTINCT = ("fig7a", "fig7b", "fig9a", "fig9b", "fig10a", "fig10b")  # fig8x = fig7x references
DATA = Path(__file__).parent / "data"


def run(
    plant: Plant, rig: RigParams, controller: str, scenario: str
) -> tuple[SimResult, RunMetrics]:
    sc = load_scenario(scenario, rig)
    res = simulate(plant, build_controller(rig, controller), sc.references(rig), seed=0)
    m = run_metrics(
        res, steps=sc.steps, steady=sc.steady, scenario=scenario, controller=controller,
        plant=plant.name, u_max=rig.valve.u_max,
    )  # fmt: skip
    return res, m


def test_p_steady_state_error_equals_hand_derivation(rig: RigParams, paper_plant: Plant) -> None:
    """Fig. 7: 'a serious error occurs in the steady state' with P: the leak k_p0 needs a
    standing command, which a P controller only gets from a standing error."""
    p = rig.paper
    K_PF, K_PX = rig.design.K_PF, rig.design.K_PX
    F_star = 2.0 * (p.A1 * p.P10 - p.A2 * p.P20)
    e_f = (p.F0 + 500.0 - F_star) / (1.0 + 2.0 * K_PF * p.k_qa * (p.A1 + p.A2) / p.k_p0)
    e_x = K_PF * p.k_qa * e_f / (K_PX * p.k_qb)
    sc = load_scenario("fig7a", rig).with_duration(12.0)
    res = simulate(
        paper_plant.with_viscous_friction_only(), build_controller(rig, "p"), sc.references(rig)
    )
    ef, ex = res.errors()
    # The nonlinear plant away from x0 settles slowly (0.1 % of e_f still moving at 4 s), so
    # compare the last 0.5 s of a 12 s run; 1e-5 is what remains of that mode.
    np.testing.assert_allclose(ef[-500:].mean(), e_f, rtol=1e-5, atol=0)
    np.testing.assert_allclose(ex[-500:].mean(), e_x, rtol=1e-5, atol=0)
    assert e_f == pytest.approx(12.47, abs=0.01) and e_x == pytest.approx(1.055e-3, abs=1e-6)


def test_p_steady_state_error_on_the_rig(rig: RigParams, rig_plant: Plant) -> None:
    """On the rig the mean errors match the derivation to a few per cent (the rig's orifice
    valves are calibrated to Table 1's k_q, k_p0) and P hunts about them (stiction)."""
    _, m = run(rig_plant, rig, "p", "fig7a")
    assert m.steady.e_f.mean == pytest.approx(12.47, rel=0.05)
    assert m.steady.e_x.mean == pytest.approx(1.055e-3, rel=0.15)
    v = m.vibration.e_x
    assert v.p2p is not None and v.freq_hz is not None
    assert v.p2p > 1e-3 and 0.5 < v.freq_hz < 10.0  # 'slack vibrations', ~2 mm at ~2 Hz


@pytest.mark.parametrize("controller", ["p", "proposed"])
def test_interaction_single_channel_runs(rig: RigParams, rig_plant: Plant, controller: str) -> None:
    """Fig. 7 shows interaction with P; Eq. (19) says the proposed controller removes it.
    On the rig P moves x by ~16 mm (32 % of the x step) for a 500 N force step and F by
    ~200 N (40 %) for a 0.05 m position step; the proposed controller cuts both by 4-7x but
    not to the 2 % band: saturation and the rig's unmodelled dynamics."""
    fo, xo = interaction_scenarios(load_scenario("fig7a", rig))
    ctrl = build_controller(rig, controller)
    rf = simulate(rig_plant, ctrl, fo.references(rig))
    rx = simulate(rig_plant, ctrl, xo.references(rig))
    i = interaction_metrics(rf, rx, F_height=500.0, x_height=0.05)
    if controller == "p":
        assert i.x_from_F.relative > 0.2 and i.F_from_x.relative > 0.2
    else:
        assert 0.02 < i.x_from_F.relative < 0.1
        assert 0.02 < i.F_from_x.relative < 0.15


def test_linear_loops_decouple_exactly(rig: RigParams) -> None:
    """Eq. (19) for the model: with H(s) the cross responses vanish to round-off."""
    for name in ("noninteracting", "proposed"):
        lin = linear_summary(design(rig), name)
        assert lin.x_per_F < 1e-15 and lin.F_per_x < 1e-9
    lin = linear_summary(design(rig), "p")
    assert lin.x_per_F > 1e-5 and lin.F_per_x > 1e3


@pytest.mark.parametrize("scenario", DISTINCT)
def test_proposed_steady_errors_smaller_than_p(
    rig: RigParams, rig_plant: Plant, scenario: str
) -> None:
    """Figs. 8-10: steady-window RMS errors of the proposed controller are below P's in
    every scenario, by 10x or more for the force; for the position in the step scenarios
    only barely (1.51 vs 1.60 mm in fig7a), because the proposed controller hunts too."""
    _, mp = run(rig_plant, rig, "p", scenario)
    _, mq = run(rig_plant, rig, "proposed", scenario)
    for key in ("e_f", "e_x"):
        q, p = mq.steady.of(key).rms, mp.steady.of(key).rms
        assert q is not None and p is not None and q < p, key
    assert (mq.steady.e_f.rms or 0.0) < 0.15 * (mp.steady.e_f.rms or 0.0)


@pytest.mark.parametrize("scenario", ["fig10a", "fig10b"])
def test_proposed_much_smaller_errors_sine_sine(
    rig: RigParams, rig_plant: Plant, scenario: str
) -> None:
    """Fig. 10: whole-run RMS errors at most a quarter of P's on both channels."""
    _, mp = run(rig_plant, rig, "p", scenario)
    _, mq = run(rig_plant, rig, "proposed", scenario)
    for key in ("e_f", "e_x"):
        q, p = mq.whole.of(key).rms, mp.whole.of(key).rms
        assert q is not None and p is not None and q < 0.25 * p, key


def test_proposed_step_errors_not_smaller_finding(rig: RigParams, rig_plant: Plant) -> None:
    """Fig. 8 claims much smaller errors for steps. Not supported over whole runs: H_YR is
    type 3 (Eq. 30) and overshoots 20 % / 58 % even linearly; on the rig the valves
    saturate and the integrators wind up, 34 % / 90 %. Whole-run RMS is then
    *larger* than P's."""
    _, mp = run(rig_plant, rig, "p", "fig8a")
    _, mq = run(rig_plant, rig, "proposed", "fig8a")
    lin = linear_summary(design(rig), "proposed")
    assert lin.overshoot_F_pct == pytest.approx(20.1, abs=0.5)
    assert lin.overshoot_x_pct == pytest.approx(57.8, abs=0.5)
    os = {s.channel: s.overshoot_pct for s in mq.steps}
    assert os["F"] > lin.overshoot_F_pct and os["x"] > lin.overshoot_x_pct
    assert mq.saturation.u_b > 0.01
    assert (mq.whole.e_x.rms or 0.0) > (mp.whole.e_x.rms or 0.0)


def test_proposed_limit_cycle_is_friction(rig: RigParams, rig_plant: Plant) -> None:
    """Why Fig. 8's std e_x = 0.2 mm is not reproduced: with the rig's Coulomb friction and
    stiction the proposed controller's integrators hunt, ~3 mm peak-to-peak at ~3 Hz; with
    viscous friction only the steady std drops below 0.02 mm."""
    _, m = run(rig_plant, rig, "proposed", "fig8a")
    v = m.vibration.e_x
    assert v.p2p is not None and v.freq_hz is not None
    assert v.p2p > 2e-3 and 1.0 < v.freq_hz < 6.0
    assert (m.steady.e_x.std or 0.0) > 3 * 0.2e-3
    _, mv = run(rig_plant.with_viscous_friction_only(), rig, "proposed", "fig8a")
    assert (mv.steady.e_x.std or 1.0) < 2e-5
    assert (mv.vibration.e_x.p2p or 1.0) < 1e-4


def _small_steps(
    plant: Plant, rig: RigParams, hF: float, hx: float
) -> tuple[np.ndarray, np.ndarray, float]:
    n = int(round(1.5 / rig.timing.Ts))
    refs = np.zeros((n, 2))
    refs[:, 0] = rig.paper.F0
    refs[:, 1] = rig.paper.x0
    k = int(round(0.2 / rig.timing.Ts))
    refs[k:, 0] += hF
    refs[k:, 1] += hx
    r = simulate(plant, build_controller(rig, "proposed"), refs)
    u = float(max(np.abs(r["u_a"]).max(), np.abs(r["u_b"]).max()))
    return (
        normalized_step_response(r, Step(0.2, "F", hF), 1.0),
        normalized_step_response(r, Step(0.2, "x", hx), 1.0),
        u,
    )


def test_proposed_transient_invariant_with_step_width_on_paper_plant(
    rig: RigParams, paper_plant: Plant
) -> None:
    """Fig. 8: 'the transient ... is not changed by the variation of reference inputs'. On the
    paper plant with viscous friction, unsaturated (|u| < 3 V), steps of 40 N / 2 mm and half
    of them give normalized responses equal to 1e-3 of the step. Not to 1e-9: Eqs. (1)-(4)
    are nonlinear (P V products), and the residual shrinks with the step."""
    plant = paper_plant.with_viscous_friction_only()
    F1, x1, u1 = _small_steps(plant, rig, 40.0, 0.002)
    F2, x2, u2 = _small_steps(plant, rig, 20.0, 0.001)
    assert max(u1, u2) < 0.6 * rig.valve.u_max
    np.testing.assert_allclose(F2, F1, rtol=0, atol=1e-3)
    np.testing.assert_allclose(x2, x1, rtol=0, atol=2e-3)


def test_coulomb_friction_breaks_small_step_invariance_finding(
    rig: RigParams, paper_plant: Plant
) -> None:
    """Finding: with the paper's own Coulomb term F_c sgn(v) (30 N assumed: not in Table 1) the
    position transient of a 2 mm step is not that of a 1 mm step: friction is a constant
    force, relatively larger for smaller steps (normalized responses differ by > 50 %)."""
    _, x1, _ = _small_steps(paper_plant, rig, 40.0, 0.002)
    _, x2, _ = _small_steps(paper_plant, rig, 20.0, 0.001)
    assert np.max(np.abs(x1 - x2)) > 0.5


def test_pooled_stats_equals_concatenation() -> None:
    from pneutrack.metrics import error_stats

    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 2.0, 500), rng.normal(-0.5, 1.0, 300)
    got = pooled_stats([error_stats(a), error_stats(b)])
    ref = error_stats(np.concatenate([a, b]))
    np.testing.assert_allclose(
        np.array([got.mean, got.std, got.rms, got.max_abs], dtype=float),
        np.array([ref.mean, ref.std, ref.rms, ref.max_abs], dtype=float),
        rtol=1e-12,
        atol=0,
    )
    assert got.n == ref.n


def test_claims_without_runs_are_not_assessed(rig: RigParams) -> None:
    claims = evaluate_claims(ReproduceSummary(runs=(), rig=RigFigures.of(rig)))
    assert claims and all(c.verdict == "not assessed" for c in claims)
    # What each needs is named from the builtin scenarios' [paper] metadata.
    by = {c.id: c for c in claims}
    assert by["fig8-stats"].measure == "fig8a, fig8b"
    assert by["p-large-errors"].measure == "fig8a/b with P and fig8a/b with proposed"
    assert [c.id for c in claims if c.id.startswith("smaller-")] == [
        "smaller-steps", "smaller-step-sine", "smaller-sine-sine",
    ]  # fmt: skip


def split_fig7_fig8(duration: float) -> list[Scenario]:
    """The scenarios of a tree written when Figs. 7 and 8 were two scenarios with the same
    references (fig7a with P, fig8a with the proposed controller), cut to ``duration``: the
    paper's two, the interaction halves of fig7a and the diagnostics of fig8a."""
    steps = load_scenario("fig8a").with_duration(duration)
    fig7a = replace(steps, name="fig7a", paper=PaperInfo("Fig. 7(a)", ("p",), "fig8a"))
    fig8a = replace(steps, paper=PaperInfo("Fig. 8(a)", ("proposed",), "fig7a"))
    diag = [
        diagnostic_scenario(fig8a, sfx, what)
        for sfx, what in (
            ("viscous-friction", "plant with viscous friction only"),
            ("anti-windup", "proposed controller with anti-windup"),
        )
    ]
    return [fig7a, fig8a, *interaction_scenarios(fig7a), *diag]


def test_claims_rejudged_from_the_pre_typed_json_are_the_stored_ones() -> None:
    """The summary JSON as the code before the typed records wrote it (tests/data: reproduce
    of commit a8de49d, fig7a and fig8a with p and proposed, 1.5 s, interaction and diagnostic
    runs) loads into a ReproduceSummary that writes the same JSON back, and judging it again
    gives the stored claims, text for text. The one change: claims that are not assessed
    now get the same id as assessed ones ('smaller-step-sine', not 'smaller-step/sine')."""
    data = json.loads((DATA / "summary-a8de49d.json").read_text(encoding="utf-8"))
    scenarios = {sc.name: sc for sc in split_fig7_fig8(duration=1.5)}
    summary = ReproduceSummary.from_dict(data, scenarios.__getitem__)
    # The one addition since: the valve demand of the paper's step pair (None here).
    pair_keys = ("pair_F", "pair_x", "u_a_pair", "u_b_pair")
    written = summary.to_dict()
    for lin in written["linear"].values():  # type: ignore[union-attr]
        assert all(lin.pop(k) is None for k in pair_keys)  # type: ignore[union-attr]
    # Added since, empty here: the linear baseline and the friction study.
    assert written.pop("baseline") == {} and written.pop("friction_study") == []
    assert written == data
    fixed = {"smaller-step/sine": "smaller-step-sine", "smaller-sine/sine": "smaller-sine-sine"}
    stored = [replace(c, id=fixed.get(c.id, c.id)) for c in summary.claims]
    judged = list(evaluate_claims(summary))
    # The explanations that quote the valve demand now say it is each step's alone (this
    # file holds no demand of the pair taken at once); everything else is as stored.
    reworded = {"p-large-errors", "smaller-steps", "proposed-interaction"}
    # fig7b, absent from this tree, is now fig8b (Figs. 7(b) and 8(b) are one scenario): the
    # measure of the P claim names it so.
    by = {c.id: c for c in judged}
    assert by["p-large-errors"].measure.startswith("P (fig7a, fig8b) against the proposed ")
    assert next(c for c in stored if c.id == "p-large-errors").measure.startswith("P (fig7a/b)")
    assert [replace(c, explanation="", measure="") if c.id in reworded else c for c in judged] == [
        replace(c, explanation="", measure="") if c.id in reworded else c for c in stored
    ]
    for c in judged:
        if c.id in reworded:
            assert "alone" in c.explanation, c.id


# ------------------------------------------------------------ synthetic summaries

_LIN = LinearSummary(20.1, 57.8, 1e-21, 1e-13, 0.02, 400.0, 80.0, 0.01)


def _synthetic(sc: Scenario, controller: str, rig: RigParams, hunt: float) -> RunRecord:
    """A run that tracks the references with a steady hunt of ``hunt`` m amplitude at 3 Hz
    on x and 1 N on F (no simulation: claims read only metrics)."""
    refs = sc.references(rig)
    t = np.arange(len(refs)) * rig.timing.Ts
    data = np.zeros((len(refs), len(CHANNELS)))
    col = CHANNELS.index
    data[:, col("t")] = t
    data[:, col("F_ref")], data[:, col("x_ref")] = refs[:, 0], refs[:, 1]
    data[:, col("F")] = refs[:, 0] - np.sin(2 * np.pi * 5.0 * t)
    data[:, col("x")] = refs[:, 1] - hunt * np.sin(2 * np.pi * 3.0 * t)
    m = run_metrics(
        SimResult(data, {"status": "ok"}), steps=sc.steps, steady=sc.steady, scenario=sc.name,
        controller=controller, plant="rig", u_max=rig.valve.u_max,
    )  # fmt: skip
    return RunRecord(m, sc)


def _summary(rig: RigParams, scenarios: dict[str, Scenario] | None = None) -> ReproduceSummary:
    """Every builtin with p and proposed; fig8b/proposed hunts with a distinctive 7.77 mm
    peak-to-peak; interaction figures that make the proposed-interaction claim disagree."""
    sc = scenarios or {n: load_scenario(n) for n in SCENARIOS}
    runs = tuple(
        _synthetic(sc[n], c, rig, 3.885e-3 if (n, c) == ("fig8b", "proposed") else 1e-3)
        for n in SCENARIOS
        for c in ("p", "proposed")
    )
    inter = {
        c: InteractionRecord(
            interaction_metrics(r, r, F_height=500.0, x_height=0.05),
            (("fig7a-F-only", c), ("fig7a-x-only", c)),
        )
        for c, r in (("p", _raw(rig, 0.02)), ("proposed", _raw(rig, 0.004)))
    }
    return ReproduceSummary(
        runs=runs,
        rig=RigFigures.of(rig),
        interaction=inter,
        transient_invariance={"proposed": Invariance(("fig8a", "fig8b"), 1.0, 0.3, 0.6)},
        linear={"p": _LIN, "proposed": _LIN},
    )


def _raw(rig: RigParams, err: float) -> SimResult:
    """A log whose x error is ``err`` m and F error ``err * 1e4`` N throughout."""
    data = np.zeros((100, len(CHANNELS)))
    data[:, CHANNELS.index("x")] = -err
    data[:, CHANNELS.index("F")] = -1e4 * err
    return SimResult(data)


def _text(c: Claim) -> str:
    return " ".join([c.measure, c.explanation, *(v for _, v in c.values)])


def test_a_diverged_run_feeds_no_verdict_and_is_named(rig: RigParams) -> None:
    """A diverged run's metrics (those of its partial log) must not decide a verdict or
    appear in an explanation; every claim that needs it says which run diverged. Before
    the fix, claims._Runs.get returned the diverged run on both branches, so its numbers
    fed the explanations (here its 7.77 mm hunt) and the Fig. 8 statistics were judged."""
    ok = _summary(rig)
    # Control: while fig8b/proposed is ok its hunt is quoted.
    assert any("fig8b: 7.77 mm peak-to-peak" in c.explanation for c in evaluate_claims(ok))
    status = "diverged: state not finite at t = 2.100 s"
    runs = tuple(
        replace(r, metrics=replace(r.metrics, status=status))
        if r.key == "fig8b/proposed" else r
        for r in ok.runs
    )  # fmt: skip
    claims = {c.id: c for c in evaluate_claims(replace(ok, runs=runs))}
    for cid in ("fig8-stats", "p-large-errors", "proposed-transient-invariant", "smaller-steps"):
        c = claims[cid]
        assert c.verdict == "not assessed", cid
        assert "fig8b/proposed" in c.explanation and status in c.explanation, cid
    assert "fig8-std-e_x" not in claims  # not judged on fig8a alone either
    for c in claims.values():
        assert "7.77" not in _text(c), c.id
        assert "fig8b:" not in c.explanation, c.id
    # The interaction claim rests on its own single-channel runs (saturation), not on
    # Fig. 8's: it quotes neither Fig. 8 run.
    expl = claims["proposed-interaction"].explanation
    assert claims["proposed-interaction"].verdict == "disagrees"
    assert "fig8" not in expl and "limit" in expl


def test_step_heights_in_the_prose_are_the_scenarios_own(rig: RigParams) -> None:
    """The invariance explanation quotes the step heights of the compared scenarios (±500 N /
    ±0.05 m for fig8a/b) and the commands they ask for: with ±250 N / ±0.02 m steps it
    says so, and the unsaturated commands scale with them."""
    base = {n: load_scenario(n) for n in SCENARIOS}
    c = {c.id: c for c in evaluate_claims(_summary(rig, base))}["proposed-transient-invariant"]
    assert ("the ±500 N / ±0.05 m steps ask for 10.0 V on u_a for the force step alone and "
            "20.0 V on u_b for the position step alone") in c.explanation  # fmt: skip
    small = dict(base)
    for n, sign in (("fig8a", 1.0), ("fig8b", -1.0)):
        small[n] = replace(
            base[n], steps=(Step(0.5, "F", sign * 250.0), Step(0.5, "x", sign * 0.02))
        )
    c = {c.id: c for c in evaluate_claims(_summary(rig, small))}["proposed-transient-invariant"]
    assert ("the ±250 N / ±0.02 m steps ask for 5.0 V on u_a for the force step alone and "
            "8.0 V on u_b for the position step alone") in c.explanation  # fmt: skip


def test_the_valve_demand_of_the_paper_steps_is_that_of_both_at_once(rig: RigParams) -> None:
    """The linear loop's demand for the paper's simultaneous steps sums the two responses in
    time: for the proposed controller 8.2 V on u_a and 46.6 V on u_b, not the 13.3 V and
    28.6 V that each step alone asks (the cross terms add 18.0 V and 21.1 V)."""
    from pneutrack.report.evidence import demand_text

    lin = linear_summary(design(rig), "proposed", pair=(500.0, 0.05))
    assert lin.u_a_pair == pytest.approx(8.2, abs=0.05)
    assert lin.u_b_pair == pytest.approx(46.6, abs=0.05)
    assert lin.u_a_per_N * 500 == pytest.approx(13.3, abs=0.05)
    assert lin.u_b_per_m * 0.05 == pytest.approx(28.6, abs=0.05)
    assert demand_text(lin, -500.0, -0.05).startswith(
        "8.2 V on u_a and 46.6 V on u_b with both steps at once"
    )  # a linear loop: the negative pair asks as much
    assert "alone" in demand_text(lin, 500.0, -0.05)  # another pair: each step's own
    assert "for the force step alone" in demand_text(lin, 250.0, 0.02)


def test_the_mean_e_x_verdict_does_not_flip_with_the_steady_window(
    rig: RigParams, rig_plant: Plant
) -> None:
    """Fig. 8's mean e_x hinged on 0.076 mm against a limit of 0.073 mm, and flipped with
    shifted windows: for a limit cycle of about +-1.6 mm the mean's standard error is far
    larger. With its interval the verdict is the same for every shift of -0.2 .. +0.2 s
    (measured: indeterminate, 0.076 +- 1.1 mm at the paper's windows)."""
    from pneutrack.report.claims import mean_interval
    from pneutrack.report.summary import RigFigures

    results = {}
    for name in ("fig8a", "fig8b"):
        sc = load_scenario(name, rig)
        results[name] = (sc, simulate(rig_plant, build_controller(rig, "proposed"),
                                      sc.references(rig), seed=0))  # fmt: skip
    verdicts = set()
    for shift in (-0.2, -0.1, 0.0, 0.1, 0.2):
        runs = []
        for name, (sc, res) in results.items():
            steady = tuple((a + shift, min(b + shift, sc.duration)) for a, b in sc.steady)
            m = run_metrics(res, steps=sc.steps, steady=steady, scenario=name,
                            controller="proposed", plant="rig", u_max=rig.valve.u_max)  # fmt: skip
            runs.append(RunRecord(m, sc))
        claims = evaluate_claims(ReproduceSummary(runs=tuple(runs), rig=RigFigures.of(rig)))
        c = {c.id: c for c in claims}["fig8-mean-e_x"]
        verdicts.add(c.verdict)
        mean, se = mean_interval([r.metrics for r in runs], "e_x")
        assert mean is not None and se > abs(mean)  # the cycle dwarfs the mean
    assert len(verdicts) == 1, verdicts
    assert verdicts == {"indeterminate"}
