"""Tests of pneutrack.metrics on signals whose metrics are known in closed form.

Reference values are hand derivations: a first-order step response
``y = h (1 - exp(-t/tau))`` settles into a 2 % band at ``tau ln 50`` and rises from 10 % to
90 % in ``tau ln 9``; a second-order one with damping zeta overshoots by
``exp(-zeta pi / sqrt(1 - zeta^2))``. Times are compared to one sample period.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pneutrack._types import CHANNELS, CONTROLLERS
from pneutrack.design import design
from pneutrack.errors import ParameterError
from pneutrack.loops import closed_loop, frequency_response
from pneutrack.metrics import (
    ErrorStats,
    RunMetrics,
    Saturation,
    error_stats,
    interaction_from_runs,
    interaction_metrics,
    run_metrics,
    saturation_metrics,
    step_metrics,
    transient_spread,
    vibration_metrics,
    window_mask,
)
from pneutrack.params import RigParams
from pneutrack.results import SimResult
from pneutrack.scenarios import Step

TS = 1e-3
DATA = Path(__file__).parent / "data"


def make_result(t: np.ndarray, **cols: np.ndarray) -> SimResult:
    """A SimResult with the given channels (others zero; x_ref/x default to 0.143 m)."""
    data = np.zeros((t.size, len(CHANNELS)))
    data[:, 0] = t
    defaults = {"x_ref": 0.143, "x": 0.143}
    for name in CHANNELS[1:]:
        j = CHANNELS.index(name)
        data[:, j] = cols.get(name, defaults.get(name, 0.0))
    return SimResult(data, {"status": "ok"})


def first_order(h: float, tau: float, t_s: float, T: float = 2.0, channel: str = "F") -> SimResult:
    t = np.arange(int(round(T / TS))) * TS
    r = np.where(t >= t_s - 1e-12, h, 0.0)
    y = np.where(t >= t_s - 1e-12, h * (1.0 - np.exp(-(t - t_s) / tau)), 0.0)
    if channel == "F":
        return make_result(t, F_ref=r, F=y)
    return make_result(t, x_ref=0.143 + r, x=0.143 + y)


def test_error_stats_reference_values() -> None:
    s = error_stats(np.array([1.0, -1.0, 3.0]))
    np.testing.assert_allclose(
        np.array([s.mean, s.std, s.rms, s.max_abs], dtype=float),
        np.array([1.0, math.sqrt(8.0 / 3.0), math.sqrt(11.0 / 3.0), 3.0]),
        rtol=1e-15,
        atol=0,
    )
    assert s.n == 3
    assert error_stats(np.zeros(0)) == ErrorStats(None, None, None, None, 0)
    assert error_stats(np.zeros(0)).to_dict() == {
        "mean": None,
        "std": None,
        "rms": None,
        "max_abs": None,
        "n": 0,
    }


def test_window_mask_is_half_open() -> None:
    t = np.arange(10, dtype=np.float64) * np.float64(0.1)
    m = window_mask(np.asarray(t, dtype=np.float64), [(0.2, 0.5)])
    np.testing.assert_array_equal(np.flatnonzero(m), [2, 3, 4])


@pytest.mark.parametrize("h", [500.0, -500.0])
def test_first_order_step_settling_and_rise(h: float) -> None:
    tau = 0.05
    res = first_order(h, tau, 0.2)
    (s,) = step_metrics(res, [Step(0.2, "F", h)])
    assert s.overshoot == 0.0
    assert s.settled
    assert s.settling_time == pytest.approx(tau * math.log(50.0), abs=TS)
    assert s.rise_time == pytest.approx(tau * math.log(9.0), abs=TS)
    assert s.band == pytest.approx(0.02 * abs(h), rel=1e-15)
    assert s.simultaneous is False
    assert s.cross_max_abs == 0.0  # x_ref constant and x at rest


def test_second_order_overshoot() -> None:
    zeta, wn, h, t_s = 0.3, 40.0, 0.05, 0.1
    t = np.arange(2000) * TS
    tau = np.maximum(t - t_s, 0.0)
    wd = wn * math.sqrt(1 - zeta**2)
    y = h * (
        1
        - np.exp(-zeta * wn * tau)
        * (np.cos(wd * tau) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tau))
    )
    res = make_result(t, x_ref=0.143 + np.where(t >= t_s, h, 0.0), x=0.143 + y)
    (s,) = step_metrics(res, [Step(t_s, "x", h)])
    expected = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    # The sampled peak misses the continuous one by at most (wd Ts)^2 / 8 relative.
    assert s.overshoot_pct == pytest.approx(expected, rel=2e-3)


def test_unsettled_step_reports_none() -> None:
    res = first_order(1.0, 1.0, 0.1, T=0.5)
    (s,) = step_metrics(res, [Step(0.1, "F", 1.0)])
    assert s.settled is False and s.settling_time is None


def test_step_window_ends_at_next_step_on_the_channel() -> None:
    res = first_order(1.0, 0.01, 0.1, T=1.0)
    steps = [Step(0.1, "F", 1.0), Step(0.6, "F", 0.0), Step(0.1, "x", 0.01)]
    st = step_metrics(res, steps)
    f = [s for s in st if s.channel == "F"]
    assert f[0].window == (0.1, 0.6)
    assert f[0].simultaneous is True and f[0].cross_max_abs is None


def test_vibration_frequency_and_peak_to_peak() -> None:
    t = np.arange(4000) * TS
    A, f = 1e-3, 3.0
    res = make_result(t, x=0.143 + A * np.sin(2 * np.pi * f * t + 0.3))
    v = vibration_metrics(res, [(1.0, 4.0)]).e_x
    assert v.p2p == pytest.approx(2 * A, rel=1e-3)
    assert v.freq_hz == pytest.approx(f, abs=1.0 / 3.0)  # one crossing in 3 s
    assert v.reference_constant is True


def test_saturation_fraction() -> None:
    t = np.arange(10) * TS
    res = make_result(t, u_a=np.r_[np.full(3, 5.0), np.zeros(7)], u_b=np.full(10, -5.0))
    assert saturation_metrics(res, 5.0) == Saturation(u_a=0.3, u_b=1.0)


def test_interaction_metrics_relative_to_own_step() -> None:
    t = np.arange(100) * TS
    F_only = make_result(
        t, F_ref=np.full(100, 500.0), F=np.full(100, 500.0), x=np.full(100, 0.143 - 1e-3)
    )
    x_only = make_result(t, x_ref=np.full(100, 0.193), x=np.full(100, 0.193), F=np.full(100, -20.0))
    i = interaction_metrics(F_only, x_only, F_height=500.0, x_height=0.05)
    np.testing.assert_allclose(
        [i.x_from_F.max_abs, i.x_from_F.relative, i.F_from_x.max_abs, i.F_from_x.relative],
        [1e-3, 0.02, 20.0, 0.04],
        rtol=1e-9,  # 0.143 - 1e-3 is not exact in binary
        atol=0,
    )


def test_interaction_from_run_metrics_equals_interaction_from_logs() -> None:
    """Identity: the held channel's largest |e| is its whole-run max_abs, so the interaction
    computed from the two runs' metrics is the one computed from their logs, bit for bit."""
    t = np.arange(2000) * TS
    step = np.where(t >= 0.2, 1.0, 0.0)
    F_only = make_result(t, F_ref=500.0 * step, F=480.0 * step, x=0.143 + 2e-3 * np.sin(9 * t))
    x_only = make_result(
        t, x_ref=0.143 + 0.05 * step, x=0.143 + 0.049 * step, F=-30.0 * np.sin(7 * t)
    )
    mf = run_metrics(
        F_only, steps=[Step(0.2, "F", 500.0)], steady=[(1.0, 2.0)], scenario="a-F-only",
        controller="p", plant="paper", u_max=5.0,
    )  # fmt: skip
    mx = run_metrics(
        x_only, steps=[Step(0.2, "x", 0.05)], steady=[(1.0, 2.0)], scenario="a-x-only",
        controller="p", plant="paper", u_max=5.0,
    )  # fmt: skip
    got = interaction_from_runs(mf, mx)
    assert got == interaction_metrics(F_only, x_only, F_height=500.0, x_height=0.05)
    with pytest.raises(ValueError, match="need a force and a position step"):
        interaction_from_runs(mx, mf)


def test_transient_spread_is_zero_for_scaled_linear_responses() -> None:
    a = first_order(500.0, 0.05, 0.2)
    b = first_order(-250.0, 0.05, 0.2)
    spread = transient_spread([(a, [Step(0.2, "F", 500.0)]), (b, [Step(0.2, "F", -250.0)])], "F")
    assert spread == pytest.approx(0.0, abs=1e-15)
    c = first_order(500.0, 0.1, 0.2)
    spread = transient_spread([(a, [Step(0.2, "F", 500.0)]), (c, [Step(0.2, "F", 500.0)])], "F")
    assert spread is not None and spread > 0.2


def test_run_metrics_shape_and_si_units() -> None:
    res = first_order(500.0, 0.05, 0.2)
    m = run_metrics(
        res, steps=[Step(0.2, "F", 500.0)], steady=[(1.0, 2.0)], scenario="s", controller="p",
        plant="paper", u_max=5.0,
    )  # fmt: skip
    d = m.to_dict()
    assert list(d) == [
        "scenario", "controller", "plant", "status", "samples", "duration", "whole", "steady",
        "steady_windows", "steps", "vibration", "saturation", "interaction",
    ]  # fmt: skip
    whole = d["whole"]
    assert isinstance(whole, dict) and set(whole) == {"e_f", "e_x"}
    assert m.steady.e_f.max_abs == pytest.approx(500.0 * math.exp(-0.8 / 0.05), rel=1e-3)
    assert m.whole.e_x.max_abs == 0.0
    assert d["steady_windows"] == [[1.0, 2.0]] and d["status"] == "ok"


def test_run_metrics_round_trip_through_json_of_the_pre_typed_shape() -> None:
    """A run's metrics.json as written before the records existed (tests/data, from the
    reproduce of commit a8de49d) reads into RunMetrics and writes back key for key."""
    data = json.loads((DATA / "summary-a8de49d.json").read_text(encoding="utf-8"))
    for run in data["runs"]:
        m = RunMetrics.from_dict(run)
        out = m.to_dict()
        assert out == {k: run[k] for k in out}
        assert set(run) - set(out) == {"group", "variant", "paper_figure", "paper_controllers"}


@pytest.mark.parametrize(
    ("path", "value", "needle"),
    [
        (("whole", "e_f", "mean"), "1.0", "whole.e_f.mean = '1.0': expected a number"),
        (("steps", 0, "settled"), 1, "steps[0].settled = 1: expected bool"),
        (("steps", 0, "channel"), "y", "steps[0].channel = 'y': allowed 'F', 'x'"),
        (("saturation",), [], "saturation: expected a JSON object"),
        (("steady_windows",), [[1.0]], "steady_windows[0] = [1.0]: expected a list of 2"),
    ],
)
def test_run_metrics_from_bad_json_names_the_key(
    path: tuple[str | int, ...], value: object, needle: str
) -> None:
    data = json.loads((DATA / "summary-a8de49d.json").read_text(encoding="utf-8"))["runs"][0]
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    with pytest.raises(ParameterError) as exc:
        RunMetrics.from_dict(data, "metrics.json")
    assert f"metrics.json.{needle}" in str(exc.value)


def test_run_metrics_from_json_missing_key() -> None:
    data = json.loads((DATA / "summary-a8de49d.json").read_text(encoding="utf-8"))["runs"][0]
    del data["vibration"]
    with pytest.raises(ParameterError, match="metrics.json: missing key 'vibration'"):
        RunMetrics.from_dict(data, "metrics.json")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_frequency_response_equals_the_state_space_closed_loop(name: str) -> None:
    """T = (I - H C_y)^-1 H C_r with H(s) of Eq. (11) equals design.closed_loop."""
    rig = RigParams()
    w = np.logspace(-1, 3, 40)
    fr = frequency_response(design(rig), name, w)
    ref = closed_loop(design(rig), name).eval(np.asarray(1j * w, dtype=np.complex128))[:, :2, :]
    for i in range(2):
        np.testing.assert_allclose(fr.T[:, i, i], ref[:, i, i], rtol=1e-8, atol=0)
    # Off-diagonal: P has real interaction; the others are zero to round-off in both.
    scale = np.array([[1.0, 1e4], [1e-4, 1.0]])  # N/m and m/N entries at comparable size
    off = np.abs(fr.T - ref) * scale[None]
    if name == "p":
        np.testing.assert_allclose(fr.T[:, 1, 0], ref[:, 1, 0], rtol=1e-8, atol=0)
        np.testing.assert_allclose(fr.T[:, 0, 1], ref[:, 0, 1], rtol=1e-8, atol=0)
    else:
        assert np.max(off[:, 0, 1]) < 1e-6 and np.max(off[:, 1, 0]) < 1e-6
