"""Identification: the fit recovers the parameters of its own model class from noisy
closed-loop logs, starting far from them, and its valve filter is exact."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim

from pneutrack.discrete import build_controller
from pneutrack.identify.fit import FitData, base_theta, fit
from pneutrack.identify.model import PARAMS, model_pp, valve_filter
from pneutrack.params import RigParams
from pneutrack.plant import make_plant
from pneutrack.sim import simulate

RIG = RigParams()
TS = RIG.timing.Ts


def _prbs(n: int, clock: float, amp: float, seed: int) -> np.ndarray:
    g = np.random.default_rng(seed)
    k = round(clock / TS)
    return np.repeat(g.choice([-1.0, 1.0], size=n // k + 1) * amp, k)[:n]


def _ramps(n: int) -> np.ndarray:
    x = np.zeros(n)
    k, pos = 500, 0.0
    for v in (0.005, 0.02, 0.05):
        for sgn in (1, -1, -1, 1):
            for _ in range(round(0.02 / v / TS)):
                if k < n:
                    pos += sgn * v * TS
                    x[k] = pos
                    k += 1
            k += 300
            x[k - 300 : k] = pos
    x[k:] = pos
    return x


def _log(plant: object, dev: np.ndarray, name: str) -> FitData:
    refs = np.column_stack([RIG.paper.F0 + dev[:, 0], RIG.paper.x0 + dev[:, 1]])
    res = simulate(plant, build_controller(RIG, "p"), refs, seed=0, ideal_sensors=False)  # type: ignore[arg-type]
    d = res.data
    # Measured columns only: u_a, u_b, x_meas, F_meas.
    return FitData(name, TS, np.ascontiguousarray(d[:, 7:9]), d[:, 6].copy(), d[:, 5].copy())


@pytest.fixture(scope="module")
def model_class_logs() -> list[FitData]:
    """Logs of the fit's own model (the paper plant with Stribeck friction) under P control,
    with the rig's sensor noise and quantization."""
    plant = make_plant(RIG, "paper")
    plant = dataclasses.replace(plant, pp=model_pp(RIG, base_theta(RIG)))
    n = 8000
    prbs = np.column_stack([_prbs(n, 0.2, 150.0, 1), _prbs(n, 0.3, 0.01, 2)])
    prbs[:500] = 0.0
    hold = np.zeros((n, 2))
    hold[1000:3500, 0] = 300.0
    hold[5000:7500, 0] = -300.0
    ramps = np.column_stack([np.zeros(10000), _ramps(10000)])
    return [_log(plant, prbs, "prbs"), _log(plant, ramps, "ramps"), _log(plant, hold, "hold")]


def test_the_fit_recovers_its_own_model_class_from_far_away(
    model_class_logs: list[FitData],
) -> None:
    true = base_theta(RIG)
    base = RIG.with_overrides(
        paper={"k_qa": RIG.paper.k_qa * 1.3, "k_qb": RIG.paper.k_qb * 0.75,
               "k_p0": RIG.paper.k_p0 * 2.0, "B": 150.0, "F_c": 15.0},
        friction={"F_s": 25.0, "v_s": 0.02},
    )  # fmt: skip
    r = fit(base, model_class_logs, model="paper", valves=False, max_nfev=60)
    assert r.names == PARAMS[:10]  # no pressures logged: V0 and kappa are not fitted
    for i, name in enumerate(PARAMS[:7]):
        assert r.estimate[i] == pytest.approx(true[i], rel=0.03), name
        assert r.identified[i], name
    assert np.all(np.abs(r.estimate[7:]) < 0.01)  # no valve offset in the model class
    for rms in r.rms.values():
        assert rms["x"] < 1e-4 and rms["F"] < 4.0  # the sensors' noise, not a misfit
    assert np.allclose(np.diag(r.correlation), 1.0)


def test_the_valve_filter_is_the_exact_sample_average_of_the_rig_files_valve() -> None:
    u = np.zeros((200, 2))
    u[10:, 0] = 1.0
    u[50:, 1] = -2.0
    f = valve_filter(u, RIG)
    wn, z = 2 * np.pi * RIG.valve.bandwidth_hz, RIG.valve.damping
    A = np.array([[0.0, 1.0], [-wn * wn, -2 * z * wn]])
    B = np.array([[0.0], [wn * wn]])
    sys = cont2discrete((A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))), TS / 2000, "zoh")
    for j in range(2):
        _, y, _ = dlsim(sys[:4] + (TS / 2000,), np.repeat(u[:, j], 2000)[:, None])
        avg = y[:, 0].reshape(200, 2000).mean(axis=1)
        np.testing.assert_allclose(f[:, j], avg, atol=2e-3 * abs(u[-1, j]))
    assert f[0, 0] == 0.0 and f[-1, 0] == pytest.approx(1.0) and f[-1, 1] == pytest.approx(-2.0)


def _result(identified: list[bool]) -> object:
    from pneutrack.identify.fit import FitResult

    n = len(identified)
    est = base_theta(RIG)[:n] * 1.1
    est[7:9] = (0.03, -0.02)
    est[9] = 1.5
    se = np.abs(est) * 0.01
    se[2] = abs(est[2]) * 0.8  # k_p0 not determined
    return FitResult(
        PARAMS[:n], est, se, base_theta(RIG)[:n], np.array(identified), np.eye(n),
        {"ident-hold": {"x": 1e-4, "F": 2.0}}, 1.0, 10,
    )  # fmt: skip


def test_the_identified_rig_file_keeps_what_the_data_do_not_determine(tmp_path: Path) -> None:
    import tomllib

    from pneutrack.identify.output import fit_json, identified_rig, rig_toml_text
    from pneutrack.params import load_rig

    ident = [True, True, False, True, True, True, True, True, True, True]
    r = _result(ident)
    rig = identified_rig(RIG, r)  # type: ignore[arg-type]
    assert rig.paper.k_qa == pytest.approx(RIG.paper.k_qa * 1.1)
    assert rig.paper.k_p0 == RIG.paper.k_p0  # not determined: the base value
    assert rig.friction.F_s == pytest.approx(RIG.friction.F_s * 1.1)
    text = rig_toml_text(RIG, r, ["a", "b"])  # type: ignore[arg-type]
    data = tomllib.loads(text)
    assert data["paper"]["k_qb"] == pytest.approx(RIG.paper.k_qb * 1.1)
    line = next(x for x in text.splitlines() if x.startswith("k_p0"))
    assert "NOT identified" in line and "ident-hold" in line
    line = next(x for x in text.splitlines() if x.startswith("k_qa"))
    assert "identified: +-" in line
    assert fit_json(r, ["a"])["parameters"]["k_p0"]["identified"] is False  # type: ignore[index, arg-type]
    (tmp_path / "rig.toml").write_text(text)
    back = load_rig(tmp_path / "rig.toml")  # the design reads it as it is
    assert back.paper.k_qa == pytest.approx(rig.paper.k_qa, rel=1e-12)
    assert back.friction.v_s == pytest.approx(rig.friction.v_s, rel=1e-12)


def test_the_pressure_noise_is_estimated_from_the_logged_pressures() -> None:
    """White noise of 300 Pa on fast pressure swings (a 5 Hz, 0.5 bar sine at 1 kHz) reads
    as 300 Pa; noise-free pressures get the floor."""
    from pneutrack.identify.fit import _P_FLOOR, _pressure_noise

    t = np.arange(20_000) * TS
    clean = 3.5e5 + 0.5e5 * np.sin(2 * np.pi * 5.0 * t)[:, None] * np.ones((1, 4))
    noisy = clean + np.random.default_rng(0).normal(0.0, 300.0, clean.shape)
    assert _pressure_noise(noisy) == pytest.approx(300.0, rel=0.05)
    assert _pressure_noise(clean) == _P_FLOOR
    assert _pressure_noise(None) == 0.0
