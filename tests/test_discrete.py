"""Tests of pneutrack.discrete: the sampled controller the simulator and the rig loop step.

Reference: python-control's discrete-time simulation (control.forced_response) of the
same matrices, an independent implementation of x+ = A x + B w, u = C x + D w.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from numba import njit
from scipy.signal import cont2discrete

from pneutrack._types import CONTROLLERS
from pneutrack.discrete import (
    StateSpaceController,
    _controller_step_generic,
    anti_windup_gain,
    build_controller,
    controller_step,
    feedback_subspace,
)
from pneutrack.errors import DesignError
from pneutrack.linear import plant_ss
from pneutrack.params import RigParams

RIG = RigParams()
N_STEPS = 2000


def small_inputs(n: int, seed: int) -> np.ndarray:
    """Zero-mean random deviations (n, 4), 1 N and 10 um rms: |u| stays below ~0.3 V."""
    rng = np.random.default_rng(seed)
    w: np.ndarray = rng.normal(size=(n, 4)) * np.array([1.0, 1e-5, 1.0, 1e-5])
    return w


def run(ctrl: StateSpaceController, W: np.ndarray) -> np.ndarray:
    out = np.empty((W.shape[0], 2))
    for k in range(W.shape[0]):
        out[k] = ctrl.step(W[k])
    return out


@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_step_equals_python_control_simulation(name: str, method: str) -> None:
    ctrl = build_controller(RIG, name, method=method)
    W = small_inputs(N_STEPS, seed=1)
    U = run(ctrl, W)
    assert np.max(np.abs(U)) < ctrl.u_max  # unsaturated: the comparison is linear
    sysd = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, ctrl.Ts)
    ref = control.forced_response(sysd, U=W.T).outputs.T
    # 2000 steps with integrators: rounding accumulates to ~1e-14 of the signal.
    np.testing.assert_allclose(U, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_output_is_clipped_to_u_max() -> None:
    ctrl = build_controller(RIG, "p")
    u = ctrl.step(np.array([0.0, 0.05, 0.0, 0.0]))  # 200 V/m * 0.05 m = 10 V
    np.testing.assert_array_equal(u, [0.0, RIG.valve.u_max])
    u = ctrl.step(np.array([-1000.0, -0.05, 0.0, 0.0]))
    np.testing.assert_array_equal(u, [-RIG.valve.u_max, -RIG.valve.u_max])


def test_compiled_loop_equals_python_steps() -> None:
    """controller_step is callable from other njit code (the simulator's loop)."""

    @njit(cache=False)
    def loop(S: np.ndarray, n: int, u_max: float, W: np.ndarray) -> np.ndarray:
        xc = np.zeros(n)
        u = np.zeros(2)
        scratch = np.zeros(n + 2)
        out = np.empty((W.shape[0], 2))
        for k in range(W.shape[0]):
            controller_step(S, n, u_max, xc, W[k], u, scratch)
            out[k] = u
        return out

    W = small_inputs(500, seed=2) * 50.0  # large enough to saturate often
    for aw in (False, True):
        ctrl = build_controller(RIG, "proposed", anti_windup=aw)
        compiled = loop(ctrl.S, ctrl.order, ctrl.u_max, W)
        ctrl.reset()
        np.testing.assert_array_equal(compiled, run(ctrl, W))  # same kernel, same arithmetic


@pytest.mark.parametrize("aw", [False, True])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_blocked_kernel_bit_identical_to_reference(name: str, aw: bool) -> None:
    """The register-blocked kernel keeps every row's summation order: bit-identical."""
    ctrl = build_controller(RIG, name, anti_windup=aw)
    n = ctrl.order
    W = small_inputs(1000, seed=5) * 100.0  # saturates often
    xa, xb = np.zeros(n), np.zeros(n)
    ua, ub = np.zeros(2), np.zeros(2)
    sa, sb = np.zeros(n + 2), np.zeros(n + 2)
    for k in range(W.shape[0]):
        controller_step(ctrl.S, n, ctrl.u_max, xa, W[k], ua, sa)
        _controller_step_generic(ctrl.S, n, ctrl.u_max, xb, W[k], ub, sb)
        np.testing.assert_array_equal(ua, ub)
        np.testing.assert_array_equal(xa, xb)


# ----------------------------------------------------------------------------------------
# Anti-windup
# ----------------------------------------------------------------------------------------


def test_anti_windup_gain_is_stabilizing() -> None:
    for name in ("noninteracting", "proposed"):
        for method in ("tustin", "zoh"):
            c = build_controller(RIG, name, method=method, anti_windup=True)
            rho = np.max(np.abs(np.linalg.eigvals(c.A - c.L @ c.C)))
            assert rho < 1.0
            # Without anti-windup the controller has integrators: eigenvalues on |z| = 1.
            np.testing.assert_allclose(
                np.max(np.abs(np.linalg.eigvals(c.A))), 1.0, rtol=0, atol=1e-9
            )


def test_anti_windup_gain_refuses_undetectable() -> None:
    A = np.diag([1.5, 0.5])  # unstable mode invisible in C
    C = np.array([[0.0, 1.0], [0.0, 0.0]])
    with pytest.raises(DesignError, match="anti-windup"):
        anti_windup_gain(A, C)


@pytest.mark.parametrize("name", ["noninteracting", "proposed"])
def test_anti_windup_changes_nothing_without_saturation(name: str) -> None:
    W = small_inputs(N_STEPS, seed=3)
    plain = run(build_controller(RIG, name), W)
    aw = run(build_controller(RIG, name, anti_windup=True), W)
    # Bit-identical: the kernel adds L (sat(u) - u) = L * 0.
    np.testing.assert_array_equal(aw, plain)


def test_anti_windup_keeps_state_bounded_open_loop() -> None:
    """A held error that saturates u_b: integrators wind up without AW, not with it."""
    w = np.array([0.0, 0.01, 0.0, 0.0])  # 1 cm position error, u_b saturated throughout
    norms = {}
    for aw in (False, True):
        c = build_controller(RIG, "proposed", anti_windup=aw)
        half = 0.0
        for k in range(4000):
            u = c.step(w)
            if k == 1999:
                half = float(np.linalg.norm(c.state))
        assert u[1] == RIG.valve.u_max
        norms[aw] = (half, float(np.linalg.norm(c.state)))
    # Without AW the state grows (at least) linearly: doubling time doubles it.
    assert norms[False][1] > 1.9 * norms[False][0]
    # With AW it settles to the steady state of A - L C. Loose: A - L C keeps one slow
    # eigenvalue near exp(-eta k_p0 Ts) = 0.9987, the controller's zero that cancels the
    # plant's leak pole (NOTES.md trap 3), so 2000 samples leave a ~1e-3 transient.
    np.testing.assert_allclose(norms[True][1], norms[True][0], rtol=1e-2, atol=0)
    assert norms[True][1] < 0.1 * norms[False][1]


def closed_loop_steps(ctrl: StateSpaceController, r: np.ndarray, n: int) -> np.ndarray:
    """Saturated loop with the ZOH-sampled plant of Eq. (11); returns y (n, 2)."""
    A, B, C = plant_ss(RIG.paper)
    Ad, Bd, Cd, _, _ = cont2discrete((A, B, C, np.zeros((2, 2))), ctrl.Ts, method="zoh")
    xp = np.zeros(4)
    Y = np.empty((n, 2))
    w = np.zeros(4)
    for k in range(n):
        y = Cd @ xp
        w[:2], w[2:] = r, y
        u = ctrl.step(w)
        xp = Ad @ xp + Bd @ u
        Y[k] = y
    return Y


def settling_index(e: np.ndarray, band: float) -> int:
    idx = np.flatnonzero(np.abs(e) > band)
    return int(idx[-1]) + 1 if idx.size else 0


def test_anti_windup_recovers_faster_after_saturation() -> None:
    """Fig. 8 steps (500 N, 0.05 m) saturate u_b: AW cuts the windup overshoot and settles
    sooner (2 % bands), NOTES.md trap 5."""
    r = np.array([500.0, 0.05])
    res = {}
    for aw in (False, True):
        Y = closed_loop_steps(build_controller(RIG, "proposed", anti_windup=aw), r, 1500)
        res[aw] = (
            float(Y[:, 1].max()),
            settling_index(Y[:, 0] - r[0], 0.02 * r[0]),
            settling_index(Y[:, 1] - r[1], 0.02 * r[1]),
        )
    (xpk0, tF0, tx0), (xpk1, tF1, tx1) = res[False], res[True]
    assert xpk1 - r[1] < 0.5 * (xpk0 - r[1])  # overshoot at least halved
    assert tF1 < tF0 and tx1 < tx0


# ----------------------------------------------------------------------------------------
# Reset and construction
# ----------------------------------------------------------------------------------------


def test_bumpless_reset() -> None:
    for aw in (False, True):
        c = build_controller(RIG, "proposed", anti_windup=aw)
        u0 = np.array([0.3, -0.2])
        c.reset(u0)
        for _ in range(100):
            u = c.step(np.zeros(4))
        np.testing.assert_allclose(u, u0, rtol=1e-9, atol=1e-12)
    with pytest.raises(DesignError, match="cannot hold"):
        build_controller(RIG, "p").reset(np.array([0.1, 0.0]))
    # 'noninteracting' has one integrator: it holds offsets along Cn's force column only.
    c = build_controller(RIG, "noninteracting")
    with pytest.raises(DesignError, match="no steady state"):
        c.reset(np.array([0.1, 0.1]))
    u0 = 0.1 * np.array([1.0, RIG.paper.k_qa / RIG.paper.k_qb])
    c.reset(u0)
    np.testing.assert_allclose(c.step(np.zeros(4)), u0, rtol=1e-9, atol=1e-12)
    c.reset()
    np.testing.assert_array_equal(c.state, np.zeros(c.order))


def test_state_is_read_only_copy() -> None:
    c = build_controller(RIG, "proposed")
    s = c.state
    with pytest.raises(ValueError):
        s[0] = 1.0


def test_construction_validates() -> None:
    nan = np.full((1, 1), np.nan)
    with pytest.raises(DesignError, match="non-finite"):
        StateSpaceController(
            "x", nan, np.zeros((1, 4)), np.zeros((2, 1)), np.zeros((2, 4)), 1e-3, 5.0
        )
    with pytest.raises(DesignError, match="Ts"):
        StateSpaceController(
            "x", np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((2, 0)), np.zeros((2, 4)), 0.0, 5.0
        )
    with pytest.raises(DesignError, match="u_max"):
        StateSpaceController(
            "x", np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((2, 0)), np.zeros((2, 4)), 1e-3, 0.0
        )


def test_to_dict_round_trip() -> None:
    c = build_controller(RIG, "proposed", method="zoh", anti_windup=True)
    d = c.to_dict()
    assert d["controller"] == "proposed" and d["method"] == "zoh" and d["anti_windup"] is True
    Ts, u_max = d["Ts"], d["u_max"]
    assert isinstance(Ts, float) and isinstance(u_max, float)
    c2 = StateSpaceController(
        "proposed",
        np.array(d["A"]),
        np.array(d["B"]),
        np.array(d["C"]),
        np.array(d["D"]),
        Ts,
        u_max,
        anti_windup=True,
        method="zoh",
    )
    W = small_inputs(200, seed=4) * 30.0
    np.testing.assert_array_equal(run(c2, W), run(c, W))


def test_changing_u_max_reaches_the_kernel() -> None:
    """step() reads u_max from its packed buffer: assigning the attribute must update it."""
    c = build_controller(RIG, "p")
    c.u_max = 1.0
    np.testing.assert_array_equal(c.step(np.array([0.0, 0.05, 0.0, 0.0])), [0.0, 1.0])


# ----------------------------------------------------------------------------------------
# Anti-windup acts on the feedback states only
# ----------------------------------------------------------------------------------------


def test_anti_windup_gain_lies_in_the_feedback_subspace_and_keeps_the_prefilter_modes() -> None:
    """L = V L_f: no component outside the states reached from (F, x); the eigenvalues of
    A - L C are those of the prefilter (untouched) and the stabilized feedback part."""
    for method in ("tustin", "zoh"):
        c = build_controller(RIG, "proposed", method=method, anti_windup=True)
        V = feedback_subspace(c.A, c.B[:, 2:4])
        assert V.shape == (11, 7)  # 11 states, of which K's 2 + 2 only the references reach
        np.testing.assert_allclose(V.T @ V, np.eye(7), atol=1e-12)
        # A-invariant: A V stays in span V.
        AV = c.A @ V
        np.testing.assert_allclose(AV - V @ (V.T @ AV), 0.0, atol=1e-12)
        np.testing.assert_allclose(c.L - V @ (V.T @ c.L), 0.0, atol=1e-14)
        W = np.linalg.svd(np.eye(11) - V @ V.T)[0][:, :4]  # the orthogonal complement
        pre = np.sort_complex(np.linalg.eigvals(W.T @ c.A @ W))
        closed = np.linalg.eigvals(c.A - c.L @ c.C)
        # K's poles are double on each channel (a defective eigenvalue of multiplicity 4):
        # round-off moves such eigenvalues by about sqrt(eps), hence 1e-7, not 1e-12.
        for lam in pre:
            assert np.min(np.abs(closed - lam)) < 1e-7
        # The prefilter is K of Eq. (25) on both channels: stable, not moved by L.
        assert np.max(np.abs(pre)) < 1.0
    nonint = build_controller(RIG, "noninteracting", anti_windup=True)
    assert feedback_subspace(nonint.A, nonint.B[:, 2:4]).shape[1] == nonint.order


def test_saturation_does_not_distort_the_reference_path() -> None:
    """Under saturation the prefilter's states (the reference path K r) follow exactly the
    trajectory they follow without anti-windup; only the feedback states differ."""
    plain = build_controller(RIG, "proposed")
    aw = build_controller(RIG, "proposed", anti_windup=True)
    V = feedback_subspace(aw.A, aw.B[:, 2:4])
    P_ref = np.eye(aw.order) - V @ V.T  # projector onto the prefilter directions
    w = np.array([500.0, 0.05, 0.0, 0.0])  # Fig. 8 steps against a rig that does not move
    sat = 0
    for _ in range(400):
        u1 = plain.step(w).copy()
        u2 = aw.step(w)
        sat += int(np.any(np.abs(u2) >= aw.u_max))
        np.testing.assert_allclose(P_ref @ aw.state, P_ref @ plain.state, rtol=1e-12, atol=1e-12)
    assert sat == 400 and not np.allclose(aw.state, plain.state)
    assert np.all(np.abs(u1) == plain.u_max)
