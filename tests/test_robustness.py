"""Tests of pneutrack.robustness: disk margins, sensitivity peaks, poles, decoupling.

Reference values: closed forms derived by hand for a SISO loop (docstrings below);
python-control's ``disk_margins`` (mu upper bound by slycot's AB13MD) and ``feedback`` on
control objects built here from the plant and controller matrices; a dense numpy sweep of
the singular values; H(s) rebuilt with a changed k_qa (``RigParams.with_overrides``).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from slycot import ab13md

from pneutrack._types import CONTROLLERS, Array, CArray
from pneutrack.cli import main
from pneutrack.commands.design import describe_design
from pneutrack.design import continuous_controller, design
from pneutrack.errors import ParameterError
from pneutrack.linear import linearize, plant_ss
from pneutrack.loops import linear_summary
from pneutrack.lti import SS, static
from pneutrack.params import RigParams
from pneutrack.plant import Plant
from pneutrack.robustness import (
    ERRORS,
    DiskMargin,
    Interaction,
    Robustness,
    closed_loop_poles,
    interaction,
    loop_margins,
    mu_diagonal,
    robustness,
)

TABLE1 = RigParams()


def _disk(alpha: float) -> tuple[float, float]:
    """Gain [dB] and phase [deg] margins of the balanced disk of size alpha < 2."""
    return 20 * math.log10((2 + alpha) / (2 - alpha)), math.degrees(2 * math.atan(alpha / 2))


# ----------------------------------------------------------------------------------------
# (a) hand cases
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", [1.0, 4.0])
def test_siso_loop_k_over_s_s_plus_1(k: float) -> None:
    """L(s) = k / (s (s + 1)): S = s (s + 1) / (s^2 + s + k), with u = w^2 (s = jw).

    Disk margin (skew 0): |S - 1/2|^2 = ((u + k)^2 + u) / (4 ((k - u)^2 + u))
    = (1 + 4 k u / ((k - u)^2 + u)) / 4. The derivative of u / ((k - u)^2 + u) vanishes at
    (k - u)(k + u) = 0, so the peak is at w = sqrt(k) with value sqrt(1 + 4k) / 2 and
    alpha = 2 / sqrt(1 + 4k) (k = 1: 2/sqrt 5, +-8.36 dB = 40 log10 of the golden ratio,
    +-48.19 deg).

    |S|^2 = (u^2 + u) / (u^2 - (2k - 1) u + k^2) peaks where 2 u^2 - 2 k u - k = 0,
    u = (k + sqrt(k^2 + 2k)) / 2; |T|^2 = k^2 / ((k - u)^2 + u) peaks at u = k - 1/2 with
    |T| = k / sqrt(k - 1/4).
    """
    P = SS(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]),
           np.array([[1.0, 0.0]]), np.zeros((1, 1)))  # fmt: skip
    K = static(np.array([[k]]))
    side_in, side_out = loop_margins(P, K, input_names=("u",), output_names=("y",))
    alpha = 2 / math.sqrt(1 + 4 * k)
    gain, phase = _disk(alpha)
    u_S = (k + math.sqrt(k * k + 2 * k)) / 2
    peak_S = math.sqrt((u_S**2 + u_S) / (u_S**2 - (2 * k - 1) * u_S + k * k))
    for side in (side_in, side_out):
        for m in (side.simultaneous, side.loop_at_a_time[0]):
            np.testing.assert_allclose(m.alpha, alpha, rtol=1e-9)
            assert m.gain_db is not None
            np.testing.assert_allclose([m.gain_db, m.phase_deg], [gain, phase], rtol=1e-9)
            np.testing.assert_allclose(m.omega, math.sqrt(k), rtol=1e-4)  # zoomed to ~2e-5 dec
        np.testing.assert_allclose(side.sigma_S.value, peak_S, rtol=1e-9)
        np.testing.assert_allclose(side.sigma_S.omega, math.sqrt(u_S), rtol=1e-4)
        np.testing.assert_allclose(side.sigma_T.value, k / math.sqrt(k - 0.25), rtol=1e-9)
        np.testing.assert_allclose(side.sigma_T.omega, math.sqrt(k - 0.5), rtol=1e-4)
    if k == 1.0:
        assert m.gain_db == pytest.approx(40 * math.log10((1 + math.sqrt(5)) / 2), rel=1e-9)


def test_first_order_loop_has_the_whole_disk() -> None:
    """L(s) = k/s: S = s/(s + k), |S - 1/2| = |s - k| / (2 |s + k|) = 1/2 for every s = jw,
    so alpha = 2: unbounded gain margin, 90 deg of phase."""
    P = SS(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    side_in, _ = loop_margins(P, static(np.array([[3.0]])))
    np.testing.assert_allclose(side_in.simultaneous.alpha, 2.0, rtol=1e-12)
    assert side_in.simultaneous.gain_db is None
    np.testing.assert_allclose(side_in.simultaneous.phase_deg, 90.0, rtol=1e-12)


def test_diagonal_loop_simultaneous_is_the_worse_channel() -> None:
    """diag(1/(s(s+1)), 4/(s(s+1))): both channels at once are as weak as the weaker."""
    A = np.array([[0.0, 1.0], [0.0, -1.0]])
    Ab = np.kron(np.eye(2), A)
    B = np.kron(np.eye(2), np.array([[0.0], [1.0]]))
    C = np.kron(np.eye(2), np.array([[1.0, 0.0]]))
    side_in, _ = loop_margins(SS(Ab, B, C, np.zeros((2, 2))), static(np.diag([1.0, 4.0])))
    np.testing.assert_allclose(
        [m.alpha for m in side_in.loop_at_a_time], [2 / math.sqrt(5), 2 / math.sqrt(17)], rtol=1e-9
    )
    np.testing.assert_allclose(side_in.simultaneous.alpha, 2 / math.sqrt(17), rtol=1e-9)


def test_unstable_loop_has_no_margin() -> None:
    P = SS(np.array([[1.0]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))
    side_in, _ = loop_margins(P, static(np.array([[0.5]])))  # pole at s = +0.5
    assert side_in.simultaneous == DiskMargin.from_alpha(0.0, side_in.simultaneous.omega)
    assert side_in.simultaneous.gain_db == 0.0


def test_mu_closed_form_equals_ab13md() -> None:
    """The 2x2 closed form against slycot's AB13MD bound (tolerance ~1e-5 relative)."""
    rng = np.random.default_rng(1)
    M = rng.normal(size=(200, 2, 2)) + 1j * rng.normal(size=(200, 2, 2))
    M[::5, 0, 1] = 0.0  # triangular: mu = the larger diagonal entry
    M[1::7] *= np.array([[1.0, 1e-4], [1e4, 1.0]])  # badly scaled
    ref = np.array([ab13md(m, np.array([1, 1]), np.array([2, 2]))[0] for m in M])
    np.testing.assert_allclose(mu_diagonal(M), ref, rtol=1e-4)  # AB13MD's own accuracy


# ----------------------------------------------------------------------------------------
# (b), (c): the paper's controllers against python-control and a dense sweep
# ----------------------------------------------------------------------------------------


def _control_loop(name: str) -> tuple[control.StateSpace, control.StateSpace]:
    """P = H(s) and K = -du/dy as python-control objects, built from the matrices."""
    A, B, C = plant_ss(TABLE1.paper)
    P = control.ss(A, B, C, np.zeros((2, 2)))
    Cc = continuous_controller(design(TABLE1), name)
    K = (
        control.ss(Cc.A, -Cc.B[:, 2:4], Cc.C, -Cc.D[:, 2:4])
        if Cc.nstates
        else control.ss([], [], [], -Cc.D[:, 2:4])
    )
    return P, K


def _grid_around(w: float) -> Array:
    """A coarse global grid and a dense one within 1.5x of ``w``."""
    return np.unique(np.concatenate([np.logspace(-2, 4, 121), np.geomspace(w / 1.5, w * 1.5, 241)]))


def _check(m: DiskMargin, L: control.StateSpace) -> None:
    dm, dgm, dpm = control.disk_margins(L, _grid_around(m.omega), skew=0.0)
    # the grid's spacing near the peak (0.17 %) limits the agreement (measured ~1e-14)
    np.testing.assert_allclose(m.alpha, dm, rtol=1e-6)
    assert m.gain_db is not None
    np.testing.assert_allclose([m.gain_db, m.phase_deg], [dgm, dpm], rtol=1e-6)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_disk_margins_agree_with_python_control(name: str) -> None:
    r = robustness(design(TABLE1), name, "H")
    P, K = _control_loop(name)
    for side, L in ((r.input, K * P), (r.output, P * K)):
        _check(side.simultaneous, L)
        for i, m in enumerate(side.loop_at_a_time):
            if m.gain_db is None:  # noninteracting, output F: S_FF = s/(s + beta), alpha = 2
                np.testing.assert_allclose(m.alpha, 2.0, rtol=1e-9)
                continue
            E = np.zeros((2, 2))
            E[1 - i, 1 - i] = 1.0  # close the other channel: l_i = [(I + E L)^-1 L]_ii
            _check(m, control.feedback(L, E)[i, i])


def _dense(A: Array, B: Array, C: Array, D: Array, s: CArray) -> CArray:
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (len(s), *D.shape))
    return np.asarray(D + C @ np.linalg.solve(s[:, None, None] * np.eye(n) - A, B))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_sigma_peaks_agree_with_a_dense_sweep(name: str) -> None:
    d = design(TABLE1)
    r = robustness(d, name, "H")
    s: CArray = (1j * np.logspace(-3, 5, 16001)).astype(np.complex128)  # 2000 per decade
    A, B, C = plant_ss(TABLE1.paper)
    Pj = _dense(A, B, C, np.zeros((2, 2)), s)
    Cc = continuous_controller(d, name)
    Kj = -_dense(Cc.A, Cc.B[:, 2:4], Cc.C, Cc.D[:, 2:4], s)
    eye = np.eye(2)
    S_in = np.linalg.inv(eye + Kj @ Pj)
    W = np.diag([d.K_PF, d.K_PX])
    S_out = W @ np.linalg.inv(eye + Pj @ Kj) @ np.linalg.inv(W)
    for peak, M in (
        (r.input.sigma_S, S_in),
        (r.input.sigma_T, eye - S_in),
        (r.output.sigma_S, S_out),
        (r.output.sigma_T, eye - S_out),
    ):
        sv = np.linalg.svd(M, compute_uv=False)[:, 0]
        np.testing.assert_allclose(peak.value, sv.max(), rtol=1e-3)
        assert peak.value >= sv.max() * (1 - 1e-9)  # the refined peak is not below the sweep


@pytest.mark.parametrize("name", CONTROLLERS)
def test_poles_match_control_feedback(name: str, rig_plant: Plant) -> None:
    P, K = _control_loop(name)
    lin = linearize(rig_plant)
    Pr = control.ss(lin.A, lin.B, lin.C, np.zeros((2, 2)))
    d = design(TABLE1)
    for plant, Pc in (("H", P), ("rig", Pr)):
        r = robustness(d, name, plant)
        ref = control.feedback(Pc, K).poles()  # u = -K y: the whole interconnection
        got = np.array([complex(re, im) for re, im in r.poles])
        assert len(got) == len(ref)
        # repeated poles (the cancelled leak pole) move by ~sqrt(eps) between solvers
        dist = np.abs(got[:, None] - ref[None, :]).min(axis=1)
        assert np.all(dist <= 1e-6 * np.maximum(1.0, np.abs(got))), (plant, dist.max())
        assert r.stable and r.max_real_pole == max(p[0] for p in r.poles) < 0


def test_closed_loop_poles_with_a_feedthrough_plant() -> None:
    """y = P u with D_P != 0 and u = -K y: the algebraic loop solved, as control.feedback."""
    rng = np.random.default_rng(3)
    P = SS(-np.eye(2) + 0.1 * rng.normal(size=(2, 2)), rng.normal(size=(2, 2)),
           rng.normal(size=(2, 2)), 0.3 * rng.normal(size=(2, 2)))  # fmt: skip
    K = SS(
        -2 * np.eye(1), rng.normal(size=(1, 2)), rng.normal(size=(2, 1)), rng.normal(size=(2, 2))
    )
    ref = control.feedback(control.ss(P.A, P.B, P.C, P.D), control.ss(K.A, K.B, K.C, K.D)).poles()
    np.testing.assert_allclose(closed_loop_poles(P, K), np.sort_complex(ref), rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------------------------------
# (e) decoupling
# ----------------------------------------------------------------------------------------


def _xF(row: Interaction | tuple[float, float] | None) -> tuple[float, float]:
    """(x_peak, F_peak) of a stable loop's row."""
    if isinstance(row, Interaction):
        row = None if row.x_peak is None or row.F_peak is None else (row.x_peak, row.F_peak)
    assert row is not None, "unstable"
    return row


@pytest.mark.parametrize("name", ["noninteracting", "proposed"])
def test_decoupling_zero_at_nominal_and_growing_with_the_error(name: str) -> None:
    r = robustness(design(TABLE1), name, "H")
    nominal = r.decoupling[0]
    assert nominal.gain == "nominal" and nominal.error == 0.0
    x0, F0 = _xF(nominal)
    assert x0 < 1e-12 and F0 < 1e-9  # m, N: round-off
    for gain in ("k_qa", "k_qb", "k_qa/k_qb"):
        rows = {row.error: _xF(row) for row in r.decoupling if row.gain == gain}
        assert sorted(rows) == sorted(ERRORS)
        for sign in (-1, 1):
            errs = sorted((e for e in ERRORS if e * sign > 0), key=abs)
            x = np.array([x0] + [rows[e][0] for e in errs])
            F = np.array([F0] + [rows[e][1] for e in errs])
            assert np.all(np.diff(x) > 0) and np.all(np.diff(F) > 0), (gain, sign, x, F)


def test_decoupling_column_scaling_is_a_flow_gain_change() -> None:
    """Scaling H's input column a equals H(s) rebuilt with k_qa changed (Eq. 11); the
    controller stays the nominal design; a common scaling of both keeps the decoupling."""
    d = design(TABLE1)
    r = robustness(d, "proposed", "H")
    (row,) = [x for x in r.decoupling if x.gain == "k_qa" and x.error == 0.1]
    wrong = TABLE1.with_overrides(paper={"k_qa": 1.1 * TABLE1.paper.k_qa})
    A, B, C = plant_ss(wrong.paper)
    Cc = continuous_controller(d, "proposed")
    G = SS(Cc.A, Cc.B, Cc.C, Cc.D)
    np.testing.assert_allclose(
        _xF(row), _xF(interaction(SS(A, B, C, np.zeros((2, 2))), G)), rtol=1e-9
    )
    A, B, C = plant_ss(TABLE1.paper)
    x0, F0 = _xF(interaction(SS(A, 1.1 * B, C, np.zeros((2, 2))), G))
    assert x0 < 1e-12 and F0 < 1e-9


# ----------------------------------------------------------------------------------------
# (d) the command line
# ----------------------------------------------------------------------------------------


def test_design_json_carries_both_plants(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    assert main(["design", "--controller", "proposed", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= {"controller", "continuous", "discrete", "derived", "robustness"}
    d = design(TABLE1)
    for plant in ("H", "rig"):
        got = Robustness.from_dict(data["robustness"][plant])
        assert got == robustness(d, "proposed", plant)
        assert got.input.simultaneous.gain_db is not None
    f = tmp_path / "d.json"
    assert main(["design", "--controller", "proposed", "--export", str(f)]) == 0
    out = capsys.readouterr().out
    exported = json.loads(f.read_text())
    for d_ in (exported, data):  # written a moment apart
        del d_["provenance"]["created_utc"]
    assert exported == data
    # the text keeps the design's lines and appends the robustness section
    assert out.startswith(describe_design(TABLE1, "proposed") + "\n\nRobustness of 'proposed'")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_nominal_interaction_equals_the_linear_summary(name: str) -> None:
    """The batched step responses against loops.closed_loop's, stepped by lti.step_response."""
    d = design(TABLE1)
    (row,) = [x for x in robustness(d, name, "H").decoupling if x.gain == "nominal"]
    s = linear_summary(d, name)  # unit steps over 3 s at Ts = 1 ms; the peaks come by 0.1 s
    np.testing.assert_allclose(_xF(row), [500 * s.x_per_F, 0.05 * s.F_per_x], rtol=1e-9, atol=1e-12)


def test_an_unstable_rig_loop_is_reported_not_stepped() -> None:
    """A 10 Hz valve destabilizes the proposed loop on the virtual rig (H(s) is unchanged):
    no margin, and no step peaks (they would grow without bound)."""
    slow = TABLE1.with_overrides(valve={"bandwidth_hz": 10.0})
    r = robustness(design(slow), "proposed", "rig")
    assert not r.stable and r.max_real_pole > 0
    assert r.input.simultaneous.alpha == 0.0 and r.output.simultaneous.alpha == 0.0
    assert all(row.x_peak is None and row.F_peak is None for row in r.decoupling)
    json.dumps(r.to_dict(), allow_nan=False)  # still strict JSON


def test_design_without_a_virtual_rig(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A rig that designs but whose virtual rig has no equilibrium: H(s) alone, and why."""
    import pneutrack.robustness

    def refuse(rig: RigParams, name: str) -> Plant:
        raise ParameterError("no equilibrium (test)")

    monkeypatch.setattr(pneutrack.robustness, "make_plant", refuse)
    argv = ["design", "--K-PF", "0.012345"]  # a rig no other test builds (the caches)
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    why = "no linearization of the virtual rig: no equilibrium (test)"
    assert data["robustness"]["rig"] == {"error": why}
    assert data["robustness"]["H"]["plant"] == "H"
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"  virtual rig: {why}\n" in out and "H(s), Eq. 11" in out


# ----------------------------------------------------------------------------------------
# The curves of the figures
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["p", "noninteracting", "proposed"])
def test_loop_curves_agree_with_the_margins_and_an_independent_loop(name: str) -> None:
    """l_i = 1/S_ii - 1 and the singular values, against python-control's feedback of the
    same plant and controller built here, and against the margins of robustness()."""
    from pneutrack.design import assemble
    from pneutrack.robustness import robustness
    from pneutrack.robustness_curves import loop_response

    rig = RigParams()
    d = design(rig)
    w = np.logspace(0, 3, 400)
    lr = loop_response(d, name, "H", w)
    A, B, C = plant_ss(rig.paper)
    P = control.ss(A, B, C, np.zeros((2, 2)))
    G = assemble(d, name)

    def static_ss(D: Array) -> control.StateSpace:
        return control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), D)

    K = control.ss(G.A, -G.B[:, 2:], G.C, -G.D[:, 2:]) if G.n else static_ss(-G.D[:, 2:])
    Lin = control.series(P, K)  # K P: the loop broken at u
    S = np.moveaxis(np.asarray(control.feedback(static_ss(np.eye(2)), Lin)(1j * w)), -1, 0)
    np.testing.assert_allclose(lr.sigma_S, np.linalg.svd(S, compute_uv=False), rtol=1e-8)
    np.testing.assert_allclose(
        lr.loop, 1.0 / np.diagonal(S, axis1=1, axis2=2) - 1.0, rtol=1e-7, atol=1e-12
    )
    # The loop-at-a-time margin at u_i is 1 / max |S_ii - 1/2| = 1 / max |1/(1 + l_i) - 1/2|.
    r = robustness(d, name, "H")
    for i, dm in enumerate(r.input.loop_at_a_time):
        dense = loop_response(
            d, name, "H", np.logspace(np.log10(dm.omega) - 0.05, np.log10(dm.omega) + 0.05, 801)
        )
        alpha = 1.0 / np.max(np.abs(1.0 / (1.0 + dense.loop[:, i]) - 0.5))
        np.testing.assert_allclose(alpha, dm.alpha, rtol=1e-4)


def test_design_writes_the_robustness_figure(tmp_path: Path) -> None:
    out = tmp_path / "fig"
    r = subprocess.run(
        [sys.executable, "-m", "pneutrack", "design", "--figures", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    png = (out / "robustness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    r = subprocess.run(
        [sys.executable, "-m", "pneutrack", "design", "--figures", ""],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and r.stdout == ""


def test_a_loop_too_stiff_to_sample_counts_as_unstable_not_as_a_warning() -> None:
    """Fuzz-found: with K_PX = 1e5 and 1 kHz valves the rig's loop with k_qb 10 % high has
    cond(A) ~ 1e18, eigenvalues that look stable, and sampled powers that overflow. Its
    sampled spectral radius (1.008) says the steps grow: its interaction is None."""
    import warnings

    rig = RigParams().with_overrides(valve={"bandwidth_hz": 1000.0}, design={"K_PX": 1e5})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = robustness(design(rig), "proposed", "rig")
    row = next(i for i in r.decoupling if i.gain == "k_qb" and i.error == 0.1)
    assert row.x_peak is None and row.F_peak is None
