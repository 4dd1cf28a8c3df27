"""The sampled closed-loop simulator: hand-derived steady states, RK4 order, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from pneutrack._types import CHANNELS
from pneutrack.discrete import build_controller
from pneutrack.errors import ParameterError, SimulationDiverged
from pneutrack.params import RigParams
from pneutrack.plant import Plant, make_plant
from pneutrack.rig.virtual import VirtualRig
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate


def _steps(n: int, k0: int, dF: float, dx: float, rig: RigParams) -> np.ndarray:
    r = np.zeros((n, 2))
    r[:, 0] = rig.paper.F0 + np.where(np.arange(n) >= k0, dF, 0.0)
    r[:, 1] = rig.paper.x0 + np.where(np.arange(n) >= k0, dx, 0.0)
    return r


def test_p_controller_settles_where_eqs_7_to_13_say() -> None:
    r"""P controller on the frictionless paper plant, by hand.

    At rest every mass flow of Eqs. (7)-(10) vanishes, so with the valve commands held,
    P_a1 - P10 = k_qa u_a / k_p0 = -(P_a2 - P20), and likewise for b. Eq. (6) then gives
    F = F_bias + (A1 + A2)(k_qa u_a + k_qb u_b) / k_p0 with F_bias = 2 (A1 P10 - A2 P20),
    and Eq. (5) at rest without Coulomb friction gives F_b - F_a =
    (A1 + A2)(k_qb u_b - k_qa u_a) / k_p0 = 0, i.e. k_qa u_a = k_qb u_b = q.
    With u_a = K_PF (F_r - F) and u_b = K_PX (x_r - x):
    F = (F_bias + G F_r) / (1 + G), G = 2 (A1 + A2) k_qa K_PF / k_p0 (= 37.86 for Table 1),
    q = k_qa K_PF (F_r - F), x = x_r - q / (k_qb K_PX).
    """
    rig = RigParams().with_overrides(paper={"F_c": 0.0})
    p, d = rig.paper, rig.design
    plant = make_plant(rig, "paper")
    ctrl = build_controller(rig, "p")
    n = 12_000  # 12 s: the leak pole (0.77 s) and the slow x mode settle
    Fr, xr = 200.0, p.x0 + 0.02
    res = simulate(plant, ctrl, _steps(n, 100, Fr, 0.02, rig))
    G = 2 * (p.A1 + p.A2) * p.k_qa * d.K_PF / p.k_p0
    np.testing.assert_allclose(G, 37.864, rtol=1e-4, atol=0)
    F_bias = 2 * (p.A1 * p.P10 - p.A2 * p.P20)
    F_ss = (F_bias + G * Fr) / (1 + G)
    q = p.k_qa * d.K_PF * (Fr - F_ss)
    x_ss = xr - q / (p.k_qb * d.K_PX)
    # 12 s is ~15 time constants of the slowest mode: residual transient < 1e-6 relative.
    np.testing.assert_allclose(res["F"][-1], F_ss, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(res["x"][-1], x_ss, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(res["u_a"][-1], d.K_PF * (Fr - F_ss), rtol=1e-5, atol=1e-9)
    assert 4.5 < Fr - F_ss < 5.0 and 0.35e-3 < xr - x_ss < 0.45e-3  # the P controller's offsets


def test_halving_the_step_shrinks_the_error_as_rk4_predicts() -> None:
    """A smooth loop (viscous friction, no saturation): error(h) ~ h^4, ratio 16 per halving."""
    rig = RigParams()
    plant = make_plant(rig, "paper").with_viscous_friction_only()
    ctrl = build_controller(rig, "p")
    refs = _steps(600, 100, 20.0, 0.002, rig)
    x = {ns: simulate(plant, ctrl, refs, substeps=ns)["x"] for ns in (1, 2, 4, 64)}
    assert np.abs(simulate(plant, ctrl, refs)["u_b"]).max() < 1.0  # unsaturated
    err = [np.abs(x[ns] - x[64]).max() for ns in (1, 2, 4)]
    ratios = [err[0] / err[1], err[1] / err[2]]
    assert all(12.0 < r < 20.0 for r in ratios), (err, ratios)


def test_default_substeps_are_within_0p1_percent_of_ten_times_finer(
    rig: RigParams, rig_plant: Plant
) -> None:
    """Justifies [timing] substeps = 2: fig7a with P on the rig, 10 s, noise off."""
    ctrl = build_controller(rig, "p")
    refs = load_scenario("fig7a").with_duration(10.0).references(rig)
    ns = rig.timing.substeps
    a = simulate(rig_plant, ctrl, refs, ideal_sensors=True)
    b = simulate(rig_plant, ctrl, refs, ideal_sensors=True, substeps=10 * ns)
    for ch in ("x", "F"):
        rel = np.abs(a[ch] - b[ch]).max() / np.ptp(b[ch])
        assert rel < 1e-3, (ch, rel)


def test_result_layout_and_determinism(rig: RigParams, rig_plant: Plant) -> None:
    ctrl = build_controller(rig, "proposed")
    refs = load_scenario("fig8a").with_duration(1.0).references(rig)
    a = simulate(rig_plant, ctrl, refs, seed=3)
    b = simulate(rig_plant, ctrl, refs, seed=3)
    c = simulate(rig_plant, ctrl, refs, seed=4)
    assert a.channels == CHANNELS and a.data.shape == (1000, 13) and a.data.dtype == np.float64
    np.testing.assert_array_equal(a.data, b.data)
    assert not np.array_equal(a["F_meas"], c["F_meas"])
    np.testing.assert_allclose(a.t, np.arange(1000) * 1e-3, rtol=0, atol=1e-15)
    # Measurements sit on the 12-bit grids; commands within the valve limits.
    lsb = rig.sensors.lsb("x")
    counts = (a["x_meas"] - rig.sensors.x_min) / lsb
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    assert np.abs(a["u_a"]).max() <= rig.valve.u_max


def test_paper_plant_sensors_are_ideal(rig: RigParams, paper_plant: Plant) -> None:
    res = simulate(paper_plant, build_controller(rig, "p"), _steps(300, 10, 100.0, 0.01, rig))
    np.testing.assert_array_equal(res["F_meas"], res["F"])
    np.testing.assert_array_equal(res["x_meas"], res["x"])


def test_computation_delay_shifts_the_command_by_one_sample(rig: RigParams) -> None:
    r1 = rig.with_overrides(timing={"delay_samples": 1})
    plant0, plant1 = make_plant(rig, "rig"), make_plant(r1, "rig")
    refs = _steps(50, 5, 100.0, 0.01, rig)
    a = simulate(plant0, build_controller(rig, "p"), refs, ideal_sensors=True)
    b = simulate(plant1, build_controller(r1, "p"), refs, ideal_sensors=True)
    # Until the step acts on the plant, both see the same plant; the delayed one moves later.
    k = np.argmax(np.abs(a["x"] - rig.paper.x0) > 1e-9)
    kd = np.argmax(np.abs(b["x"] - rig.paper.x0) > 1e-9)
    assert kd == k + 1


def test_virtual_rig_reproduces_simulate_at_count_level(rig: RigParams, rig_plant: Plant) -> None:
    ctrl = build_controller(rig, "proposed")
    refs = load_scenario("fig8a").with_duration(0.8).references(rig)
    ref = simulate(rig_plant, ctrl, refs, seed=11)
    vr = VirtualRig(rig_plant, seed=11, n_samples=len(refs) + 1)
    s = rig.sensors
    ctrl.reset()
    centre = 0.5 * (s.da_min + s.da_max)
    out = np.zeros((len(refs), 2))
    for k in range(len(refs)):
        cF, cx = vr.read()
        y = (s.F_min + s.lsb("F") * cF, s.x_min + s.lsb("x") * cx)
        w = np.array(
            [
                refs[k, 0] - rig.paper.F0,
                refs[k, 1] - rig.paper.x0,
                y[0] - rig.paper.F0,
                y[1] - rig.paper.x0,
            ]
        )
        u = ctrl.step(w).copy()
        out[k] = u
        ca, cb = (int(np.floor((ui + centre - s.da_min) / s.lsb("da") + 0.5)) for ui in u)
        vr.write((ca, cb))
    np.testing.assert_allclose(out, ref.data[:, 7:9], rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        vr.true_outputs()[1],
        simulate(rig_plant, ctrl, np.vstack([refs, refs[-1:]]), seed=11)["x"][-1],
        rtol=0,
        atol=1e-12,
    )


def test_divergence_raises_with_the_partial_result(rig: RigParams, paper_plant: Plant) -> None:
    from pneutrack.discrete import StateSpaceController

    # Positive feedback on F drives the paper plant's unconstrained pressures below zero.
    D = np.array([[0.0, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, 0.0]])
    bad = StateSpaceController(
        "bad", np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((2, 0)), D, 1e-3, 5.0
    )
    refs = _steps(20_000, 0, 0.0, 0.0, rig)
    refs[:, 0] += 1.0
    with pytest.raises(SimulationDiverged) as exc:
        simulate(paper_plant, bad, refs)
    part = exc.value.partial
    assert 0 < len(part) < 20_000
    assert "pressure" in str(exc.value) and f"t = {part.t[-1]:.4f} s" in str(exc.value)


def test_virtual_rig_refuses_to_run_on_past_a_divergence(rig: RigParams) -> None:
    """A valve too fast for RK4 at the default step makes the virtual rig diverge; it must
    raise at the sample where simulate() would stop, not go on reporting frozen counts."""
    from pneutrack.errors import RigFault
    from pneutrack.sensors import Calibration

    fast = rig.with_overrides(valve={"bandwidth_hz": 1000.0})
    plant = make_plant(fast, "rig")
    cal = Calibration.from_rig(fast)
    vr = VirtualRig(plant, n_samples=5000)
    counts = (cal.da_counts(2.0), cal.da_counts(-2.0))
    with pytest.raises(RigFault, match="virtual rig diverged at t = .* NaN"):
        for _ in range(4000):
            vr.read()
            vr.write(counts)
    assert 0 < vr.k < 4000


def test_bad_references_are_refused(rig: RigParams, paper_plant: Plant) -> None:
    ctrl = build_controller(rig, "p")
    with pytest.raises(ParameterError, match="shape"):
        simulate(paper_plant, ctrl, np.zeros((10, 3)))
    bad = np.zeros((10, 2))
    bad[3, 1] = np.nan
    with pytest.raises(ParameterError, match="NaN"):
        simulate(paper_plant, ctrl, bad)
