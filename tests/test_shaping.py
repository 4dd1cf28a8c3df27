"""Reference shaping inside the controller (beyond the paper): exact S-curves, exact
pass-through, the same numbers in the simulator and the real-time loop."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from pneutrack.design import design
from pneutrack.discrete import build_controller
from pneutrack.errors import DesignError
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.rig import FakeClock, run_loop
from pneutrack.rig.sim import SimBackend
from pneutrack.scenarios import load_scenario
from pneutrack.shaping import SHAPER_LEN, ReferenceShaping, ramp_demand, shape_references
from pneutrack.sim import simulate

TS = 1e-3
SHAPING = ReferenceShaping(rate_F=2000.0, rate_x=0.5, tau_F=0.08, tau_x=0.04)


def shaped(sh: ReferenceShaping, R: np.ndarray) -> np.ndarray:
    """Run the compiled shaper over references R (n, 2) (deviations)."""
    st = sh.state(TS)
    assert st.shape == (SHAPER_LEN,)
    out = np.empty_like(R)
    w = np.zeros(4)
    for k in range(R.shape[0]):
        w[0], w[1] = R[k]
        shape_references(st, w)
        out[k] = w[:2]
    return out


def test_a_step_becomes_the_exact_s_curve() -> None:
    """Height H at k0: the allowed rate Ts passes at once, the excess e = H - rate Ts is
    released as H - e p^m (1 + m a + (m a)^2 / 2), p = exp(-Ts/tau), a = Ts/tau."""
    n, k0 = 800, 100
    H = np.array([500.0, -0.05])
    R = np.zeros((n, 2))
    R[k0:] = H
    got = shaped(SHAPING, R)
    assert np.array_equal(got[:k0], R[:k0])
    rate = np.array([SHAPING.rate_F, SHAPING.rate_x]) * TS
    tau = np.array([SHAPING.tau_F, SHAPING.tau_x])
    e = H - np.sign(H) * rate
    m = np.arange(n - k0)[:, None]
    a = TS / tau
    g = np.exp(-TS / tau) ** m * (1 + m * a + 0.5 * (m * a) ** 2)
    err = np.abs(got[k0:] - (H - e * g)) / np.abs(H)
    assert err.max() < 1e-12
    # Monotonic, never beyond H (no overshoot of the shaped reference) ...
    d = np.diff(got[k0:], axis=0) * np.sign(H)
    assert np.all(d >= -1e-15 * np.abs(H))
    assert np.all(np.abs(got) <= np.abs(H) * (1 + 1e-15))
    # ... peak rate (2/e^2) e / tau of 1/(tau s + 1)^3's step response, to sampling error.
    peak = np.max(np.abs(np.diff(got[k0 + 1 :], axis=0)), axis=0) / TS
    np.testing.assert_allclose(peak, 2 / math.e**2 * np.abs(e) / tau, rtol=0.02)


def test_slow_references_pass_bit_for_bit_also_after_a_step_was_released() -> None:
    t = np.arange(20000) * TS
    slow = np.column_stack(
        [
            300 * np.sin(2 * np.pi * 1.0 * t),  # 1885 N/s < 2000 N/s
            0.04 * np.sin(2 * np.pi * 0.5 * t),  # 0.126 m/s < 0.5 m/s
        ]
    )
    assert np.array_equal(shaped(SHAPING, slow), slow)
    R = slow.copy()
    R[1000:] += [400.0, 0.03]  # a step on top, released within a few seconds
    got = shaped(SHAPING, R)
    assert not np.array_equal(got[1000:1500], R[1000:1500])
    assert np.array_equal(got[15000:], R[15000:])  # exact pass-through again


def test_derived_rates_keep_a_ramp_inside_the_valve_range() -> None:
    rig = RigParams()
    sh = ReferenceShaping.derive(rig, "proposed")
    peaks = ramp_demand(design(rig), "proposed")
    np.testing.assert_allclose(
        [sh.rate_F * peaks[0], sh.rate_x * peaks[1]], 0.9 * rig.valve.u_max, rtol=1e-12
    )
    # The design steps release at half the rate: tau = (2/e^2) H / (rate / 2).
    np.testing.assert_allclose(sh.tau_x, 2 / math.e**2 * (rig.paper.L / 6) / (sh.rate_x / 2))
    np.testing.assert_allclose(sh.tau_F, 2 / math.e**2 * (rig.sensors.F_max / 2) / (sh.rate_F / 2))
    with pytest.raises(DesignError, match="tau_x = -1"):
        ReferenceShaping(1.0, 1.0, 1.0, -1)


def test_the_loop_and_the_simulator_shape_alike() -> None:
    """One controller object: the compiled simulator and the real-time loop (sim back-end,
    fake clock) give the same run with shaping and anti-windup on."""
    no_limit = {"ref_rate_x": 1e3, "ref_rate_F": 1e8}  # the loop's own limiter out of the way
    rig = RigParams().with_overrides(safety=no_limit)
    plant = make_plant(rig, "rig")
    refs = load_scenario("fig8a", rig).with_duration(1.5).references(rig)
    ctrl = build_controller(rig, "proposed", anti_windup=True, shaping=True)
    ref = simulate(plant, ctrl, refs, seed=3)
    res = run_loop(
        SimBackend(plant, seed=3, n_samples=1600), ctrl, refs, rig=rig, clock=FakeClock()
    )
    assert res.status == "completed"
    np.testing.assert_allclose(res.data[:, 1:13], ref.data[:, 1:13], rtol=1e-9, atol=1e-9)
    assert ref.meta["shaping"] == ctrl.shaping.to_dict()  # type: ignore[union-attr]


def test_paper_sines_are_untouched_and_fig8_steps_no_longer_saturate() -> None:
    rig = RigParams()
    plant = make_plant(rig, "rig")
    refs = load_scenario("fig10b", rig).references(rig)
    paper = simulate(plant, build_controller(rig, "proposed"), refs)
    opts = simulate(plant, build_controller(rig, "proposed", anti_windup=True, shaping=True), refs)
    assert np.array_equal(paper.data, opts.data)  # neither option acts: bit for bit
    refs = load_scenario("fig8a", rig).references(rig)
    paper = simulate(plant, build_controller(rig, "proposed"), refs)
    opts = simulate(plant, build_controller(rig, "proposed", shaping=True), refs)
    assert np.max(np.abs(paper["u_b"])) == rig.valve.u_max
    assert np.max(np.abs(opts["u_b"])) < 0.5 * rig.valve.u_max

    def overshoot_F(res: object) -> float:
        return float((np.max(res["F"]) - rig.paper.F0 - 500.0) / 500.0)  # type: ignore[index]

    assert overshoot_F(paper) > 0.3  # the type-3 loop and windup: 36 %
    assert overshoot_F(opts) < 0.05  # the S-curve asks for no jerk the loop cannot follow


def test_the_design_export_carries_the_shaping_and_none_when_off() -> None:
    from pneutrack.export import export_design

    rig = RigParams()
    on: Any = export_design(rig, "proposed", shaping=True)["discrete"]
    off: Any = export_design(rig, "proposed")["discrete"]
    assert on["shaping"] == ReferenceShaping.derive(rig, "proposed").to_dict()
    assert off["shaping"] is None
