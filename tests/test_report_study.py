"""The report's linear baseline, friction study and explanations written once.

The baseline (the scenario on the paper's own linear model) is checked against the paper
plant simulated by the nonlinear kernels with small steps, friction off and no saturation:
two independent codes of one model. The friction study's reading (where std e_x crosses the
paper's 0.2 mm, and what it says of std e_f) is checked on hand-made points, and its runs
against the simulator called directly.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pneutrack.design import design
from pneutrack.discrete import build_controller
from pneutrack.loops import sampled_closed_loop
from pneutrack.lti import forced_response, step_response
from pneutrack.metrics import window_mask
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.report.evidence import join_parts, written_once
from pneutrack.report.friction_study import (
    PAPER_STD_E_X,
    FrictionPoint,
    friction_rows,
    matching_friction,
    study_text,
)
from pneutrack.report.summary import Claim
from pneutrack.reproduce.friction_study import friction_point, study_frictions
from pneutrack.reproduce.summary import linear_baseline
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate


def test_forced_response_of_a_step_is_the_step_response() -> None:
    rng = np.random.default_rng(1)
    A = 0.3 * rng.standard_normal((5, 5))
    B, C, D = rng.standard_normal((5, 2)), rng.standard_normal((3, 5)), rng.standard_normal((3, 2))
    u = np.zeros((40, 2))
    u[:, 1] = 1.0
    y = forced_response(A, B, C, D, u)
    np.testing.assert_allclose(y, step_response(A, B, C, D, 40)[:, :, 1], rtol=1e-12, atol=1e-12)


def test_the_baseline_is_the_paper_plant_with_small_steps() -> None:
    """linear_baseline's RMS errors equal, scaled, those of the nonlinear paper plant driven
    by the same steps 100 times smaller, with Coulomb friction off and no saturation (less
    the plant's response at rest: under P it drifts by 0.4 N from its initial state)."""
    rig = RigParams()
    sc = load_scenario("fig8a")
    base = linear_baseline(rig, ["p", "proposed"], [sc])["fig8a"]
    k = 100.0
    small = replace(sc, steps=tuple(replace(s, height=s.height / k) for s in sc.steps))
    quiet = rig.with_overrides(paper={"F_c": 0.0})
    plant = make_plant(quiet, "paper")
    rest = replace(sc, steps=())
    for c in ("p", "proposed"):
        res = simulate(plant, build_controller(rig, c), small.references(rig))
        at_rest = simulate(plant, build_controller(rig, c), rest.references(rig))
        assert np.abs(res["u_b"]).max() < 0.5 * rig.valve.u_max
        e_f = (res["F_ref"] - res["F"]) - (at_rest["F_ref"] - at_rest["F"])
        e_x = (res["x_ref"] - res["x"]) - (at_rest["x_ref"] - at_rest["x"])
        rms_f, rms_x = k * np.sqrt(np.mean(e_f**2)), k * np.sqrt(np.mean(e_x**2))
        assert rms_f == pytest.approx(base[c].rms_e_f, rel=2e-3), c
        assert rms_x == pytest.approx(base[c].rms_e_x, rel=2e-3), c
        m = window_mask(res.t, sc.steady)
        assert base[c].steady_rms_e_x is not None
        assert k * np.sqrt(np.mean(e_x[m] ** 2)) == pytest.approx(
            base[c].steady_rms_e_x, rel=0.05, abs=2e-6
        )
    # The ratio the claims quote: out of reach of 0.5 on the paper's own model.
    assert base["proposed"].rms_e_f / base["p"].rms_e_f > 0.5
    assert base["proposed"].rms_e_x / base["p"].rms_e_x > 0.5


def test_the_baseline_loop_is_the_sampled_loop_of_the_design() -> None:
    """The loop the baseline runs holds the design's controller: unit steps through it
    settle at the references (the proposed controller has integral action)."""
    d = design(RigParams())
    loop = sampled_closed_loop(d, "proposed")
    y = step_response(loop.A, loop.B, loop.C, loop.D, 8000)
    np.testing.assert_allclose(y[-1, :2, :], np.eye(2), atol=1e-6)


def _pt(F_c: float, ratio: float, std_x_mm: float, std_f: float) -> FrictionPoint:
    return FrictionPoint(F_c, ratio * F_c, std_x_mm * 1e-3, std_f, std_x_mm * 1e-3, std_f + 0.8)


def test_matching_friction_interpolates_the_crossing() -> None:
    pts = [_pt(0.0, 1.0, 0.0, 0.2), _pt(4.0, 1.0, 0.1, 0.2), _pt(8.0, 1.0, 0.3, 0.4),
           _pt(4.0, 5 / 3, 0.15, 0.2), _pt(8.0, 5 / 3, 0.35, 0.5)]  # fmt: skip
    m = matching_friction(pts)
    assert [x.ratio for x in m] == [1.0, 5 / 3]
    assert m[0].F_c == pytest.approx(6.0) and m[0].std_e_f == pytest.approx(0.3)
    assert m[1].F_c == pytest.approx(4.0 + 4.0 * 0.05 / 0.2)
    assert m[0].std_e_f_meas == pytest.approx(1.1)
    # A series that never reaches 0.2 mm has no crossing; no crossing, no text.
    assert matching_friction([_pt(0.0, 1.0, 0.0, 1.0), _pt(5.0, 1.0, 0.1, 1.0)]) == []
    assert study_text([_pt(0.0, 1.0, 0.0, 1.0)], 3.0, 30.0, 50.0) == ""
    assert len(friction_rows(pts)) == 5


def test_study_text_calls_a_coincidence_only_when_it_is_one() -> None:
    own = FrictionPoint(30.0, 50.0, 1.5e-3, 1.3, 1.5e-3, 1.6)
    low = [_pt(0.0, 5 / 3, 0.0, 0.26), _pt(5.0, 5 / 3, 0.26, 0.26), own]
    text = study_text(low, 3.0, 30.0, 50.0)
    assert "no friction on the grid reproduces both" in text and "coincidence" in text
    # std e_f inside the band at the matching friction: nothing to call a coincidence.
    fine = [_pt(0.0, 5 / 3, 0.0, 2.0), _pt(5.0, 5 / 3, 0.26, 2.0), own]
    text = study_text(fine, 3.0, 30.0, 50.0)
    assert text and "coincidence" not in text and "reproduces both" not in text


def test_friction_points_are_the_simulator_s_own_numbers() -> None:
    rig = RigParams()
    sc = load_scenario("fig8a")
    pts = study_frictions(rig, "rig")
    assert (0.0, 0.0) in pts and (rig.paper.F_c, rig.friction.F_s) in pts
    assert len(pts) == len(set(pts)) == 13
    assert study_frictions(rig, "paper") == [(0.0, 0.0), *((f, f) for f in
                                              (2.5, 5.0, 10.0, 20.0, 30.0, 60.0))]  # fmt: skip
    p = friction_point(rig, "rig", 10.0, 10.0, 0, sc)
    varied = rig.with_overrides(paper={"F_c": 10.0}, friction={"F_s": 10.0})
    res = simulate(make_plant(varied, "rig"), build_controller(rig, "proposed"),
                   sc.references(rig), seed=0)  # fmt: skip
    m = window_mask(res.t, sc.steady)
    assert p.std_e_x == float(np.std((res["x_ref"] - res["x"])[m]))
    assert p.std_e_f_meas == float(np.std((res["F_ref"] - res["F_meas"])[m]))
    # More stiction, more hunting: the default rig's friction is far above the paper's 0.2 mm.
    hi = friction_point(rig, "rig", rig.paper.F_c, rig.friction.F_s, 0, sc)
    assert hi.std_e_x > 3 * PAPER_STD_E_X > p.std_e_x / 2


def test_an_explanation_part_is_written_once_and_linked_after() -> None:
    a = "The valves saturate."
    b = "The integrators hunt."

    def claim(cid: str, expl: str) -> Claim:
        return Claim(cid, "Fig. 8", f"claim {cid}", "m", "", (), "disagrees", expl)

    claims = [claim("one", join_parts(a, "")), claim("two", join_parts(b, a)), claim("three", "")]
    w = written_once(claims)
    assert w["one"] == [(a, None)]
    assert w["two"] == [(b, None), (a, claims[0])]
    assert w["three"] == []


def test_the_study_renders_in_both_reports(tmp_path: Path) -> None:
    """The study's table parses as a Markdown table with a cell per header; the HTML has the
    section, its entry in the table of contents, and the figure when it exists."""
    from markdown_it import MarkdownIt

    from pneutrack.report.html import render_html
    from pneutrack.report.markdown import markdown
    from pneutrack.report.summary import ReproduceSummary, RigFigures
    from pneutrack.reproduce.execution import friction_figures

    rig = RigParams()
    pts = tuple(
        FrictionPoint(Fc, Fs, 1e-5 * Fc, 0.26 + Fc / 50, 1e-5 * Fc + 1e-5, 1.05)
        for Fc, Fs in study_frictions(rig, "rig")
    )
    s = ReproduceSummary(runs=(), rig=RigFigures.of(rig), friction_study=pts)
    md = markdown(s)
    assert "## Friction study" in md and "(figures/friction.png)" in md
    part = md.split("## Friction study", 1)[1].split("\n## ", 1)[0]
    tokens = MarkdownIt("commonmark").enable("table").parse(part)
    heads = [t for t in tokens if t.type == "th_open"]
    rows = [t for t in tokens if t.type == "tr_open"]
    cells = [t for t in tokens if t.type == "td_open"]
    assert len(heads) == 6 and len(rows) == 1 + len(pts) and len(cells) == 6 * len(pts)
    friction_figures(str(tmp_path), pts, rig, svg=False)
    assert (tmp_path / "figures" / "friction.png").stat().st_size > 5000
    html = render_html(s, tmp_path)
    assert '<a href="#friction">Friction study</a>' in html and '<h2 id="friction">' in html
    assert 'alt="steady errors against friction"' in html
