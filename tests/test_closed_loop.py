"""Issue 3 behaviour in the sampled simulator: all three controllers on both plants.

These pin what the simulation shows, with the reason where the paper's claims need a
qualifier: Coulomb friction plus the proposed controller's integrators produce a small
stick-slip hunting cycle in x, so "zero steady-state error" is checked on the
frictionless paper plant, and on the friction plants as a mean.
"""

from __future__ import annotations

import numpy as np
import pytest

from pneutrack.discrete import build_controller
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.results import SimResult
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate


def _run(
    rig: RigParams, plant: str, name: str, scenario: str = "fig8a", duration: float = 8.0
) -> SimResult:
    sc = load_scenario(scenario).with_duration(duration)
    return simulate(make_plant(rig, plant), build_controller(rig, name), sc.references(rig))


def _steady(res: SimResult, t0: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    e_f, e_x = res.errors()
    m = res.t >= t0
    return e_f[m], e_x[m]


def test_proposed_reaches_the_references_on_the_frictionless_paper_plant() -> None:
    rig = RigParams().with_overrides(paper={"F_c": 0.0})
    res = _run(rig, "paper", "proposed")
    e_f, e_x = _steady(res)
    # From 5 s the leak pole (0.77 s) still leaves ~1e-2 N in F; x is exact to 1e-8 m.
    assert np.abs(e_f).max() < 0.05 and np.abs(e_x).max() < 1e-7  # N, m
    assert abs(res.errors()[0][-1]) < 2e-3


def test_p_leaves_the_offsets_of_eqs_7_to_13_on_the_frictionless_paper_plant() -> None:
    rig = RigParams().with_overrides(paper={"F_c": 0.0})
    e_f, e_x = _steady(_run(rig, "paper", "p"))
    # fig8a: F_r = 500 N -> e_f = (500 - F_bias) / (1 + G) = 12.46 N; e_x = 1.055 mm.
    np.testing.assert_allclose([e_f.mean(), e_x.mean()], [12.46, 1.055e-3], rtol=2e-3, atol=0)


def test_coulomb_friction_makes_the_proposed_controller_hunt_by_under_a_millimetre(
    rig: RigParams,
) -> None:
    e_f, e_x = _steady(_run(rig, "paper", "proposed"))
    assert abs(e_x.mean()) < 0.05e-3 and abs(e_f.mean()) < 0.1
    assert 0.2e-3 < np.abs(e_x).max() < 1.5e-3  # the stick-slip cycle, F_c = 30 N


def test_noninteracting_has_no_cross_coupling_on_the_paper_plant() -> None:
    """Unsaturated single-channel steps: the other output stays (nearly) where it was.

    An F_ref step leaves x exactly still. An x_ref step moves F by 3 % of what the P
    controller lets through: the residue is the nonlinearity that Eq. (11) linearizes away
    (chamber volumes and the P A v terms change with x) plus sampling.
    """
    rig = RigParams().with_overrides(paper={"F_c": 0.0})
    plant = make_plant(rig, "paper")
    n = 3000
    dev: dict[tuple[str, int], float] = {}
    for name in ("p", "noninteracting"):
        ctrl = build_controller(rig, name)
        for col, h in ((0, 40.0), (1, 0.004)):  # small steps: the valves stay unsaturated
            r = np.tile([rig.paper.F0, rig.paper.x0], (n, 1))
            r[100:, col] += h
            res = simulate(plant, ctrl, r)
            assert np.abs(res[["u_a", "u_b"][col]]).max() < rig.valve.u_max
            other = res["x"] - rig.paper.x0 if col == 0 else res["F"] - rig.paper.F0
            dev[name, col] = float(np.abs(other).max())
    assert dev["noninteracting", 0] < 1e-12  # m
    assert dev["noninteracting", 1] < 0.05 * dev["p", 1]  # N
    assert dev["p", 0] > 1e-4 and dev["p", 1] > 10.0  # the P controller does couple


@pytest.mark.parametrize("scenario", ["fig8a", "fig8b", "fig9a", "fig9b", "fig10a", "fig10b"])
def test_on_the_rig_the_proposed_controller_has_the_smallest_steady_offsets(
    rig: RigParams, scenario: str
) -> None:
    """Errors over the scenario's steady window: the observer integrates both channels.

    x: the proposed controller's mean error is the smallest of the three. F: its mean is
    within the noise floor (load cell: 1 N noise, 0.49 N counts, ~1500 samples -> 0.05 N),
    where comparing means is meaningless, and its RMS is below the P controller's.
    """
    sc = load_scenario(scenario)
    stats: dict[str, tuple[float, float, float]] = {}
    for name in ("p", "noninteracting", "proposed"):
        res = _run(rig, "rig", name, scenario, sc.duration)
        e_f, e_x = _steady(res, sc.steady[0][0])
        stats[name] = (abs(e_x.mean()), abs(e_f.mean()), float(np.sqrt(np.mean(e_f**2))))
    p, ni, pr = stats["p"], stats["noninteracting"], stats["proposed"]
    assert pr[0] < min(p[0], ni[0]), stats
    assert pr[1] < 0.1 and pr[2] < p[2] / 5, stats


def test_stiction_makes_the_proposed_controller_hunt_on_the_rig(rig: RigParams) -> None:
    """A finding, not tuned away: the x error's spread on fig8a comes from friction.

    With the default friction (F_c 30 N, breakaway 50 N) the integrators of the proposed
    controller drive a stick-slip cycle of about 1.5 mm RMS (the paper reports a 0.2 mm
    standard deviation); without friction it falls below 0.02 mm.
    """
    sc = load_scenario("fig8a")
    std: dict[str, float] = {}
    for label, r in (
        ("default", rig),
        ("frictionless", rig.with_overrides(paper={"F_c": 0.0}, friction={"F_s": 0.0})),
    ):
        res = _run(r, "rig", "proposed", "fig8a", sc.duration)
        std[label] = float(_steady(res, sc.steady[0][0])[1].std())
    assert 0.5e-3 < std["default"] < 3e-3 and std["frictionless"] < 2e-5, std
