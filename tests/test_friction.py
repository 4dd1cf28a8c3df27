"""Friction compensation (--friction-comp): the kernel's rules, exactness while off, the
closed loop on the virtual rig against the open issue's figures, and its edges."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pneutrack.discrete import build_controller
from pneutrack.errors import DesignError
from pneutrack.friction import FC_LEN, FC_MODE, FC_TRIALS, FrictionCompensation, friction_override
from pneutrack.metrics import run_metrics
from pneutrack.metrics.records import RunMetrics
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.rig import FakeClock, run_loop
from pneutrack.rig.sim import SimBackend
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate

RIG = RigParams()
RIG2 = RIG.with_overrides(paper={"F_c": 60.0}, friction={"F_s": 100.0})
LSB = 0.3 / 4095


def _fc(rig: RigParams = RIG) -> tuple[FrictionCompensation, np.ndarray]:
    f = FrictionCompensation.derive(rig)
    return f, f.state(rig.timing.Ts, rig.valve.u_max)


def _drive(f: FrictionCompensation, c: np.ndarray) -> float:
    return float(0.5 * (f.k_qb * c[1] - f.k_qa * c[0]))


def _force(f: FrictionCompensation, c: np.ndarray) -> float:
    return float(0.5 * (f.k_qa * c[0] + f.k_qb * c[1]))


def test_the_kernel_waits_pulses_balanced_toward_the_target_and_keeps_the_force_part() -> None:
    f, fc = _fc()
    n_enter = round(f.T_enter / RIG.timing.Ts)
    v = (0.3, 0.4)  # the controller's own command: a force part and a drive part
    w = np.array([0.0, 0.0, 0.0, -5 * LSB])  # stuck 5 counts below a still target
    c = np.zeros(2)
    for _ in range(n_enter):  # the reference must stand still for T_enter first
        friction_override(fc, 0.0, w, v[0], v[1], c)
        assert tuple(c) == v and fc[FC_MODE] == 0.0
    n_on = int(np.ceil(fc[0] / f.amp))  # samples of the first half: area Q0 at amplitude amp
    betas = []
    for _ in range(f.rest + 2 * n_on + f.rest):  # the first rest, then one trial
        friction_override(fc, 0.0, w, v[0], v[1], c)
        assert fc[FC_MODE] == 1.0
        assert _force(f, c) == pytest.approx(_force(f, np.array(v)), abs=1e-15)
        betas.append(_drive(f, c))
    b = np.array(betas)
    assert np.all(b[: f.rest] == 0.0)  # a rest phase first, then the first pulse
    pulse = b[f.rest :]
    on = pulse[pulse > 0]
    assert on.size == n_on and np.all(pulse[:n_on] > 0)  # toward +x first, then back
    assert np.all(pulse[n_on : 2 * n_on] < 0) and np.all(pulse[2 * n_on :] == 0.0)
    assert np.sum(pulse) == pytest.approx(0.0, abs=1e-15)  # balanced: the drive returns
    bmax = RIG.valve.u_max * min(f.k_qa, f.k_qb)
    assert np.max(np.abs(pulse)) <= f.amp * bmax * (1 + 1e-12)
    assert np.sum(on) / bmax == pytest.approx(fc[0])  # the first area is Q0
    assert fc[FC_TRIALS] == 1.0


def test_the_pulse_grows_while_the_piston_does_not_move_and_holds_inside_the_band() -> None:
    f, fc = _fc()
    w = np.array([0.0, 0.0, 0.0, -5 * LSB])
    c = np.zeros(2)
    areas = []
    for _ in range(round(f.T_enter / RIG.timing.Ts) + 400):
        before = fc[FC_TRIALS]
        friction_override(fc, 0.0, w, 0.0, 0.0, c)
        if fc[FC_TRIALS] > before:
            areas.append(fc[25])  # _QT: the area of the trial just started
    assert len(areas) >= 4
    np.testing.assert_allclose(np.array(areas[1:]) / np.array(areas[:-1]), f.growth)
    w[3] = -0.4 * LSB  # now inside the band: hold, the drive part is zero
    for _ in range(200):
        friction_override(fc, 0.0, w, 0.2, 0.1, c)
    assert fc[FC_MODE] == 2.0 and _drive(f, c) == 0.0
    friction_override(fc, 1e-3, w, 0.2, 0.1, c)  # a new position reference: off at once
    assert fc[FC_MODE] == 0.0 and tuple(c) == (0.2, 0.1)


def test_a_piston_stuck_on_its_target_is_left_to_the_controller() -> None:
    f, fc = _fc()
    w = np.array([0.0, 0.0, 0.0, 0.5 * LSB])  # within the band of a still target
    c = np.zeros(2)
    for _ in range(2000):
        friction_override(fc, 0.0, w, 0.2, -0.1, c)
        assert fc[FC_MODE] == 0.0 and tuple(c) == (0.2, -0.1)


def test_the_mode_waits_for_a_saturated_or_moving_loop() -> None:
    f, fc = _fc()
    w = np.array([0.0, 0.0, 0.0, 0.0])
    c = np.zeros(2)
    for k in range(2000):
        x = (k % 50) * LSB  # the piston keeps moving: never stuck
        w[3] = x
        friction_override(fc, 0.0, w, 9.0 if k % 200 == 0 else 0.0, 0.0, c)
        assert fc[FC_MODE] == 0.0


def _metrics(rig: RigParams, sc_name: str, ctrl_rig: RigParams, seed: int) -> RunMetrics:
    sc = load_scenario(sc_name)
    ctrl = build_controller(
        ctrl_rig, "proposed", anti_windup=True, shaping=True, friction_comp=True
    )
    res = simulate(make_plant(rig, "rig"), ctrl, sc.references(rig), seed=seed)
    assert res.meta["friction_comp"]["final_mode"] == "holding"
    return run_metrics(
        res, steps=sc.steps, steady=sc.steady, scenario=sc.name, controller="proposed",
        plant="rig", u_max=rig.valve.u_max,
    )  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("estimate", [1.0, 0.7, 1.3])
@pytest.mark.parametrize("sc_name", ["fig8a", "fig8b"])
def test_fig8_reaches_the_papers_figures_with_an_estimate_30_percent_off(
    sc_name: str, estimate: float, seed: int
) -> None:
    """The issue's figures on the default virtual rig: steady std e_x <= 0.2 mm, |mean| <=
    0.1 mm, std e_f <= 2.3 N, |mean e_f| <= 1 N, overshoot <= 10 %, with the breakaway
    force of the controller's rig file off by -30 %, 0 and +30 %."""
    ctrl_rig = RIG.with_overrides(friction={"F_s": RIG.friction.F_s * estimate})
    m = _metrics(RIG, sc_name, ctrl_rig, seed)
    ex, ef = m.steady.of("e_x"), m.steady.of("e_f")
    assert ex.std is not None and ex.mean is not None and ef.std is not None
    assert ef.mean is not None
    assert ex.std <= 0.2e-3 and abs(ex.mean) <= 0.1e-3
    assert ef.std <= 2.3 and abs(ef.mean) <= 1.0
    assert max(s.overshoot_pct for s in m.steps) <= 10.0


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("sc_name", ["fig8a", "fig8b"])
def test_twice_the_friction_stays_within_0_4_mm(sc_name: str, seed: int) -> None:
    m = _metrics(RIG2, sc_name, RIG2, seed)
    assert m.steady.of("e_x").std is not None
    assert m.steady.of("e_x").std <= 0.4e-3  # type: ignore[operator]


def test_off_until_the_piston_sticks_off_a_still_target_bit_identical_before() -> None:
    """With the mode off the command is the controller's own, to the bit: with friction
    compensation, fig8a equals the run without it until T_enter (0.3 s) after the steps at
    0.5 s, and the sines of fig10a/b (a target that never stands still) are unchanged."""
    plant = make_plant(RIG, "rig")
    for name, identical in (("fig8a", False), ("fig10a", True), ("fig10b", True)):
        refs = load_scenario(name, RIG).references(RIG)
        ctrl = build_controller(RIG, "proposed", anti_windup=True, shaping=True)
        base = simulate(plant, ctrl, refs)
        ctrl = build_controller(RIG, "proposed", anti_windup=True, shaping=True, friction_comp=True)
        fc = simulate(plant, ctrl, refs)
        differ = np.flatnonzero(np.any(base.data != fc.data, axis=1))
        if identical:
            assert differ.size == 0, name
            assert fc.meta["friction_comp"]["trials"] == 0
        else:
            assert differ.size > 0 and base.data[differ[0], 0] >= 0.5 + 0.3 - 1e-9


def test_the_loop_and_the_simulator_compensate_alike() -> None:
    no_limit = {"ref_rate_x": 1e3, "ref_rate_F": 1e8}
    rig = RIG.with_overrides(safety=no_limit)
    plant = make_plant(rig, "rig")
    refs = load_scenario("fig8a", rig).with_duration(2.5).references(rig)
    ctrl = build_controller(rig, "proposed", anti_windup=True, shaping=True, friction_comp=True)
    ref = simulate(plant, ctrl, refs, seed=3)
    assert ref.meta["friction_comp"]["trials"] > 0
    res = run_loop(
        SimBackend(plant, seed=3, n_samples=2600), ctrl, refs, rig=rig, clock=FakeClock()
    )
    assert res.status == "completed"
    np.testing.assert_allclose(res.data[:, 1:13], ref.data[:, 1:13], rtol=1e-9, atol=1e-9)


def test_refused_for_the_other_controllers_and_for_bad_settings() -> None:
    for name in ("p", "noninteracting"):
        with pytest.raises(DesignError, match="friction compensation is for the proposed"):
            build_controller(RIG, name, friction_comp=True)
    f = FrictionCompensation.derive(RIG)
    for bad in ({"F_s": -1.0}, {"amp": 1.5}, {"growth": 1.0}, {"band_exit": 0.5}):
        with pytest.raises(DesignError, match=next(iter(bad))):
            dataclasses.replace(f, **bad)  # type: ignore[arg-type]
    with pytest.raises(DesignError, match="n_avg"):
        dataclasses.replace(f, n_avg=0)
    assert len(f.state(RIG.timing.Ts, RIG.valve.u_max)) == FC_LEN
    ctrl = build_controller(RIG, "proposed", friction_comp=True)
    assert np.any(ctrl.L) and ctrl.to_dict()["friction_comp"] == f.to_dict()


def test_design_refuses_it_for_another_controller_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from pneutrack.cli import main

    assert main(["design", "--controller", "noninteracting", "--friction-comp"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "friction compensation is for the proposed controller" in err[0]
    assert main(["design", "--controller", "proposed", "--friction-comp", "--json"]) == 0
    out = capsys.readouterr().out
    assert '"friction_comp": {' in out
