"""Eq. (11) against numerical linearizations of both plants."""

from __future__ import annotations

import numpy as np

from pneutrack.linear import H_eval, H_tf, compare, linearize
from pneutrack.params import RigParams
from pneutrack.plant import Plant, make_plant


def test_paper_plant_linearization_equals_eq_11() -> None:
    # Linearize where Eq. (11) is derived: P = P10, P20 exactly, i.e. F0 = 2 (A1 P10 - A2 P20).
    p = RigParams().paper
    rig = RigParams().with_overrides(paper={"F0": 2 * (p.A1 * p.P10 - p.A2 * p.P20)})
    plant = make_plant(rig, "paper")
    np.testing.assert_allclose(
        plant.equilibrium.X[2:6], [p.P10, p.P20, p.P10, p.P20], rtol=1e-15, atol=0
    )
    c = compare(plant)
    # Central differences of a bilinear right-hand side: round-off only.
    assert c.max_rel_diff < 1e-6, (c.max_rel_diff, c.worst_entry, c.worst_omega)


def test_paper_plant_at_F0_zero_differs_only_through_K_E(paper_plant: Plant) -> None:
    # At F0 = 0 the pressures shift by -/+3250 Pa, which changes K_E by 0.06 %.
    c = compare(paper_plant)
    assert 1e-5 < c.max_rel_diff < 2e-3


def test_closed_form_matches_python_control(rig: RigParams) -> None:
    s = (1j * np.logspace(-1, 3, 50)).astype(np.complex128)
    H = H_tf(rig.paper)
    ref = np.moveaxis(H(s), -1, 0)
    np.testing.assert_allclose(H_eval(rig.paper, s), ref, rtol=1e-12, atol=0)


def test_paper_linearization_sees_table_1_gains(paper_plant: Plant, rig: RigParams) -> None:
    lin = linearize(paper_plant)
    for ch in ("a1", "a2"):
        np.testing.assert_allclose(lin.k_q[ch], rig.paper.k_qa, rtol=1e-8, atol=0)
    for ch in ("b1", "b2"):
        np.testing.assert_allclose(lin.k_q[ch], rig.paper.k_qb, rtol=1e-8, atol=0)
    for v in lin.k_p.values():
        np.testing.assert_allclose(v, rig.paper.k_p0, rtol=1e-8, atol=0)


def test_rig_linearization_gives_table_1_within_10_percent(
    rig_plant: Plant, rig: RigParams
) -> None:
    lin = linearize(rig_plant)
    p = rig.paper
    for ch, ref in (("a1", p.k_qa), ("a2", p.k_qa), ("b1", p.k_qb), ("b2", p.k_qb)):
        assert abs(lin.k_q[ch] / ref - 1) < 0.10, (ch, lin.k_q[ch])
        assert abs(lin.k_p[ch] / p.k_p0 - 1) < 0.10, (ch, lin.k_p[ch])
    c = compare(rig_plant)
    # Below the valves' 100 Hz the rig's F/u DC gain is that of Eq. (11) within 5 %.
    np.testing.assert_allclose(c.dc_F_lin, c.dc_F_model, rtol=0.05, atol=0)
    np.testing.assert_allclose(c.vel_gain_x_lin, c.vel_gain_x_model, rtol=0.05, atol=0)
    # The spool dynamics add two complex pole pairs near 2 pi 100 rad/s.
    fast = c.poles_lin[np.abs(c.poles_lin) > 300]
    np.testing.assert_allclose(np.abs(fast), 2 * np.pi * 100, rtol=1e-6, atol=0)
