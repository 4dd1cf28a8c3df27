"""Identification of rigs the fit does not know (issue 12's acceptance): rigs drawn at random
(hypothesis, derandomized), the plan's experiments run on each under the base file's P
gains with the rig's sensor noise and quantization, and only the measured columns fitted
from the base file (Table 1's values)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from pneutrack._types import CHANNELS
from pneutrack.discrete import build_controller
from pneutrack.errors import ParameterError
from pneutrack.experiments import plan_scenarios
from pneutrack.identify.fit import FitData, fit
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.sim import simulate

BASE = RigParams()
COL = {n: i for i, n in enumerate(CHANNELS)}
#: The acceptance bounds of issue 12 [relative error].
BOUNDS = {"k_qa": 0.05, "k_qb": 0.05, "k_p0": 0.30, "B": 0.15, "F_c": 0.20, "F_s": 0.25}


def _plan_logs(true: RigParams, seed: int, pressures: bool = False) -> list[FitData]:
    plant = make_plant(true, "rig")
    out = []
    rng = np.random.default_rng(seed)
    for sc, ctrl in plan_scenarios(rig=BASE):
        d = simulate(plant, build_controller(BASE, ctrl), sc.references(BASE), seed=seed).data
        P = None
        if pressures:  # pressure transducers: 0.2 kPa of noise
            P = d[:, [COL[c] for c in ("P_a1", "P_a2", "P_b1", "P_b2")]]
            P = P + rng.normal(0.0, 200.0, P.shape)
        out.append(FitData(sc.name, BASE.timing.Ts,
                           np.ascontiguousarray(d[:, [COL["u_a"], COL["u_b"]]]),
                           d[:, COL["x_meas"]].copy(), d[:, COL["F_meas"]].copy(), P))  # fmt: skip
    return out


rigs = st.fixed_dictionaries(
    {
        "k_qa": st.floats(0.6, 1.4),
        "k_qb": st.floats(0.6, 1.4),
        "k_p0": st.floats(math.log(0.3), math.log(3.0)),
        "B": st.floats(math.log(0.5), math.log(2.0)),
        "F_c": st.floats(5.0, 60.0),
        "F_s": st.floats(1.0, 2.0),
        "seed": st.integers(0, 2**16),
    }
)


@pytest.mark.integration
@settings(derandomize=True, max_examples=4, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
@given(draw=rigs)
def test_rigs_drawn_at_random_are_identified_within_the_acceptance_bounds(
    draw: dict[str, float],
) -> None:
    p = BASE.paper
    true_values = {
        "k_qa": p.k_qa * draw["k_qa"],
        "k_qb": p.k_qb * draw["k_qb"],
        "k_p0": p.k_p0 * math.exp(draw["k_p0"]),
        "B": p.B * math.exp(draw["B"]),
        "F_c": draw["F_c"],
    }
    F_s = draw["F_c"] * draw["F_s"]
    true = BASE.with_overrides(paper=true_values, friction={"F_s": F_s})
    try:
        logs = _plan_logs(true, int(draw["seed"]))
    except ParameterError:  # no equilibrium holds (x0, F0) on this rig: not a rig
        assume(False)
    r = fit(BASE, logs)
    want = {**true_values, "F_s": F_s}
    errors = {k: r.value(k) / v - 1.0 for k, v in want.items()}
    for k, bound in BOUNDS.items():
        assert abs(errors[k]) <= bound, (k, errors, want)
        assert r.identified[r.names.index(k)], k


@pytest.mark.integration
def test_logged_pressures_determine_the_volumes_and_the_polytropic_exponent() -> None:
    """With the four chamber pressures logged (0.2 kPa of noise), a rig whose V0 and kappa
    differ from the base file's (x1.2, 1.3 against 1.4), with 2.5 times Table 1's leakage:
    V0 and kappa within 5 %, k_p0 within 10 % (measured: all within 0.5 %). The same logs
    without the pressures leave V0 and kappa at the base file's values, and the other
    parameters absorb them (measured: k_qb -5.8 %, F_s +30 %)."""
    p = BASE.paper
    true = BASE.with_overrides(paper={"k_p0": p.k_p0 * 2.5, "F_c": 20.0, "V0": p.V0 * 1.2,
                                      "kappa": 1.3}, friction={"F_s": 30.0})  # fmt: skip
    r = fit(BASE, _plan_logs(true, 7, pressures=True))
    assert r.value("V0") == pytest.approx(true.paper.V0, rel=0.05)
    assert r.value("kappa") == pytest.approx(1.3, rel=0.05)
    assert r.value("k_p0") == pytest.approx(true.paper.k_p0, rel=0.10)
    assert r.value("k_qa") == pytest.approx(true.paper.k_qa, rel=0.05)
    assert r.value("k_qb") == pytest.approx(true.paper.k_qb, rel=0.05)
    assert all(r.identified[r.names.index(k)] for k in ("V0", "kappa", "k_p0"))
    assert all("P" in v and v["P"] < 400.0 for v in r.rms.values())  # the noise, 0.2 kPa
