"""Tests of pneutrack.design: the paper's Section 4 design, realizations and closed loops.

Reference values come from hand derivation (NOTES.md closed forms), from an independent
evaluation of Eq. (18) through pneutrack.linear.H_eval, and from python-control
(interconnect, minreal, step_response) as an independent tool.
"""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pneutrack._types import CONTROLLERS
from pneutrack.commands.design import describe_design
from pneutrack.design import Design, continuous_controller, design, realization_report, realize
from pneutrack.discrete import build_controller
from pneutrack.errors import DesignError, ParameterError
from pneutrack.export import export_design
from pneutrack.linear import H_eval, H_tf, linearize, plant_ss
from pneutrack.loops import closed_loop, closed_loop_check, sampled_closed_loop
from pneutrack.lti import eval_diag, eval_matrix
from pneutrack.params import RigParams
from pneutrack.plant import make_plant

OMEGA = np.logspace(-1, 3, 300)  # 0.1 ... 1000 rad/s, the band of the acceptance criteria
S = (1j * OMEGA).astype(np.complex128)  # already complex128; astype tells the type checker
TABLE1 = RigParams()


# ----------------------------------------------------------------------------------------
# Randomized valid rigs
# ----------------------------------------------------------------------------------------

_FACTOR = st.floats(0.5, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def rigs(draw: Any) -> RigParams:
    """Every Table 1 value and design gain times a factor in [0.5, 2], kept physical."""
    base = RigParams()
    p, dp = base.paper, base.design
    A1 = p.A1 * draw(_FACTOR)
    A2 = A1 * draw(st.floats(0.5, 0.95))  # single-rod cylinder: A2 < A1
    P10 = p.P10 * draw(_FACTOR)
    P20 = p.P20 * draw(_FACTOR)
    stroke = max(p.x0, p.L - p.x0)
    V0 = max(p.V0 * draw(_FACTOR), 1.2 * A1 * stroke)  # chamber volumes stay positive
    paper = {
        "A1": A1,
        "A2": A2,
        "B": p.B * draw(_FACTOR),
        "M": p.M * draw(_FACTOR),
        "k_p0": p.k_p0 * draw(_FACTOR),
        "k_qa": p.k_qa * draw(_FACTOR),
        "k_qb": p.k_qb * draw(_FACTOR),
        "P10": P10,
        "P20": P20,
        "T_atm": p.T_atm * draw(st.floats(0.9, 1.1)),
        "V0": V0,
    }
    des = {
        "K_PF": dp.K_PF * draw(_FACTOR),
        "K_PX": dp.K_PX * draw(_FACTOR),
        "omega_f": dp.omega_f * draw(_FACTOR),
    }
    supply = {"P_s": max(base.supply.P_s, 1.2 * max(P10, P20))}
    return base.with_overrides(paper=paper, design=des, supply=supply)


PROPERTY = settings(derandomize=True, max_examples=20, deadline=None)


# ----------------------------------------------------------------------------------------
# Helpers (independent of the realizations under test)
# ----------------------------------------------------------------------------------------


def cn_from_H(rig: RigParams, d: Design, s: np.ndarray) -> np.ndarray:
    """Eq. (18) evaluated directly: H^-1 Hm (I - Hm)^-1 with H from pneutrack.linear."""
    H = H_eval(rig.paper, s)
    Hm = eval_diag(d.Hm, s)
    eye = np.eye(2)[None]
    return np.linalg.solve(H, Hm) @ np.linalg.inv(eye - Hm)


def cn_closed_form(rig: RigParams, s: np.ndarray) -> np.ndarray:
    """The closed forms of NOTES.md, written out by hand from the rig parameters."""
    p, dp = rig.paper, rig.design
    e = p.eta * p.k_p0
    alpha = dp.K_PX * p.eta * p.k_qb * (p.A1 + p.A2)
    c = alpha ** (1 / 3)
    N = p.M * s**2 + (e * p.M + p.B) * s + (e * p.B + 2 * p.K_E)
    q = s**2 + 3 * c * s + 3 * c**2
    out = np.empty((len(s), 2, 2), complex)
    out[:, 0, 0] = dp.K_PF / 2 * (s + e) / s
    out[:, 1, 0] = dp.K_PF / 2 * (p.k_qa / p.k_qb) * (s + e) / s
    out[:, 0, 1] = -dp.K_PX / 2 * (p.k_qb / p.k_qa) * N / q
    out[:, 1, 1] = dp.K_PX / 2 * N / q
    return out


def rel_err(actual: np.ndarray, desired: np.ndarray) -> float:
    return float(np.max(np.abs(actual - desired) / np.abs(desired)))


def loop_errors(rig: RigParams, name: str) -> tuple[float, float, float]:
    """(max rel error of the diagonal, max off-diagonal / diagonal, max pole real part)."""
    d = design(rig)
    cl = closed_loop(d, name)
    T = cl.eval(S)[:, :2, :2]
    ref = eval_diag(d.Hm if name == "noninteracting" else d.H_YR, S)
    diag = np.stack([T[:, 0, 0], T[:, 1, 1]], axis=1)
    dref = np.stack([ref[:, 0, 0], ref[:, 1, 1]], axis=1)
    off = np.stack([T[:, 0, 1] / ref[:, 0, 0], T[:, 1, 0] / ref[:, 1, 1]], axis=1)
    return rel_err(diag, dref), float(np.max(np.abs(off))), float(np.max(cl.poles.real))


def controller_reference(d: Design, name: str, s: np.ndarray) -> np.ndarray:
    """The controller's 2x4 transfer matrix composed from the Design's transfer functions.

    'noninteracting': [Cn, -Cn]; 'proposed': [Cn C1, -Cn (C2 + I)] (Fig. 5, Eq. 27).
    """
    Cn = eval_matrix(d.Cn, s)
    if name == "noninteracting":
        return np.concatenate([Cn, -Cn], axis=2)
    C1 = eval_diag(d.C1, s)
    C2 = eval_diag(d.C2, s)
    return np.concatenate([Cn @ C1, -Cn @ (C2 + np.eye(2)[None])], axis=2)


# ----------------------------------------------------------------------------------------
# Derived quantities
# ----------------------------------------------------------------------------------------


def test_derived_quantities_table1_by_hand() -> None:
    # Hand computation from Table 1: eta = 1.4*287*293/2.8e-4, A1 + A2 = 2.4e-3 m^2.
    d = design(TABLE1)
    eta = 1.4 * 287.0 * 293.0 / 2.8e-4
    K_E = 1.4 * (1.26e-3**2 * 3.5e5 + 1.14e-3**2 * 3.8e5) / 2.8e-4
    np.testing.assert_allclose(d.eta, eta, rtol=1e-14, atol=0)
    np.testing.assert_allclose(d.K_E, K_E, rtol=1e-14, atol=0)
    np.testing.assert_allclose(d.beta, 0.0125 * eta * 1.95e-3 * 2.4e-3, rtol=1e-14, atol=0)
    np.testing.assert_allclose(d.alpha, 200.0 * eta * 1.44e-3 * 2.4e-3, rtol=1e-14, atol=0)
    # Rounded figures quoted in the docs: beta ~ 24.6 rad/s, alpha^(1/3) ~ 66.2 rad/s.
    np.testing.assert_allclose([d.beta, d.c], [24.5966, 66.2381], rtol=1e-5, atol=0)
    np.testing.assert_allclose(d.leak, eta * 3.09e-9, rtol=1e-14, atol=0)


def test_h_and_g_are_the_characteristic_polynomials() -> None:
    # Independent: np.poly of the roots (Eq. 31).
    d = design(TABLE1)
    w = d.omega_f
    h = np.poly([-d.beta, -w, -w])
    g = np.poly([-d.c] * 3 + [-w, -w])
    np.testing.assert_allclose(d.h, h[1:], rtol=1e-13, atol=0)
    np.testing.assert_allclose(d.g, g[1:], rtol=1e-13, atol=0)
    np.testing.assert_allclose(d.C_f(0.0), 1.0, rtol=1e-15, atol=0)


@given(rigs())
@PROPERTY
def test_H_YR_type_three(rig: RigParams) -> None:
    """Eq. (30): H(0) = 1, H'(0) = H''(0) = 0, checked on the polynomial coefficients."""
    d = design(rig)
    for H in d.H_YR:
        num, den = H.num, H.den
        # 1 - H = (den - num)/den; its numerator must start at s^3.
        diff = np.polysub(den, num)
        np.testing.assert_allclose(diff[-3:], 0.0, rtol=0, atol=1e-15 * np.abs(den).max())
        # Quotient rule on the polynomials, evaluated at s = 0.
        n0, n1, n2 = (np.polyval(np.polyder(num, k), 0.0) if k else num[-1] for k in range(3))
        d0, d1, d2 = (np.polyval(np.polyder(den, k), 0.0) if k else den[-1] for k in range(3))
        np.testing.assert_allclose(n0 / d0, 1.0, rtol=1e-14, atol=0)
        np.testing.assert_allclose((n1 * d0 - n0 * d1) / d0**2, 0.0, rtol=0, atol=1e-14)
        # d2/ds2 (n/d) at 0 = (n2 - 2 H' d1 - H d2) / d0 with H' = 0, H = 1.
        np.testing.assert_allclose((n2 - d2 * n0 / d0) / d0, 0.0, rtol=0, atol=1e-14)
        # BIBO stable: all poles in the open LHP.
        assert np.all(H.poles.real < 0)


@pytest.mark.parametrize("factors", [(2.0, 5.0), (1.5, 10.0)])
def test_other_J_factors_keep_the_identities_of_Eq27(factors: tuple[float, float]) -> None:
    """[design] J_factor_F, J_factor_x (the paper's 3, 3): J's bandwidths change, and C1, C2
    stay K (I - J)^-1 and (I - J)^-1 J Hm^-1; the loop still tracks (closed-loop check)."""
    kF, kx = factors
    rig = TABLE1.with_overrides(design={"J_factor_F": kF, "J_factor_x": kx})
    d = design(rig)
    np.testing.assert_allclose(d.J[0](S), kF * d.beta / (S + kF * d.beta), rtol=1e-12, atol=0)
    c3 = (kx * d.alpha) ** (1.0 / 3.0)
    np.testing.assert_allclose(d.J[1](S), kx * d.alpha / (S + c3) ** 3, rtol=1e-11, atol=0)
    for i in range(2):
        one_minus_J = 1.0 - d.J[i](S)
        np.testing.assert_allclose(d.C1[i](S), d.K[i](S) / one_minus_J, rtol=1e-9, atol=0)
        np.testing.assert_allclose(
            d.C2[i](S), d.J[i](S) / (d.Hm[i](S) * one_minus_J), rtol=1e-9, atol=0
        )
    build_controller(rig, "proposed")  # verified by its closed-loop check


def test_J_factors_outside_their_range_are_refused() -> None:
    for v in (1.0, 0.5, 101.0):
        with pytest.raises(ParameterError, match=r"J_factor_x = .* in \(1, 100\]"):
            TABLE1.with_overrides(design={"J_factor_x": v})


def test_K_is_Hm_inverse_H_YR_and_C1_C2_are_Eq27() -> None:
    d = design(TABLE1)
    for i in range(2):
        np.testing.assert_allclose(d.K[i](S), d.H_YR[i](S) / d.Hm[i](S), rtol=1e-11, atol=0)
        one_minus_J = 1.0 - d.J[i](S)
        np.testing.assert_allclose(d.C1[i](S), d.K[i](S) / one_minus_J, rtol=1e-9, atol=0)
        np.testing.assert_allclose(
            d.C2[i](S), d.J[i](S) / (d.Hm[i](S) * one_minus_J), rtol=1e-9, atol=0
        )
    # K_a simplifies to (h2 s^2 + h1 s + h0) / (beta (s + omega_f)^2) (Eq. 25).
    w = d.omega_f
    ka = np.polyval(d.h, S) / (d.beta * (S + w) ** 2)
    np.testing.assert_allclose(d.K[0](S), ka, rtol=1e-13, atol=0)
    # J has unit gain at DC and the design's bandwidth ordering: J faster than Hm.
    np.testing.assert_allclose([d.J[0](0.0), d.J[1](0.0)], [1.0, 1.0], rtol=1e-14, atol=0)


# ----------------------------------------------------------------------------------------
# Cn: closed forms against Eq. (18)
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("rig", [TABLE1], ids=["table1"])
def test_Cn_closed_forms_table1(rig: RigParams) -> None:
    d = design(rig)
    np.testing.assert_allclose(eval_matrix(d.Cn, S), cn_closed_form(rig, S), rtol=1e-12, atol=0)
    # Eq. (18) from H(s) itself; the inversion of H loses a few digits (H_bb ~ 1e-3/s^3).
    np.testing.assert_allclose(eval_matrix(d.Cn, S), cn_from_H(rig, d, S), rtol=1e-9, atol=0)
    for row in d.Cn:
        for entry in row:
            assert entry.is_proper
    # The only pole at the origin is Cn's integrator, in the force column.
    assert np.count_nonzero(np.abs(d.Cn[0][0].poles) < 1e-12) == 1
    assert np.all(np.abs(d.Cn[1][1].poles) > 1.0)


@given(rigs())
@PROPERTY
def test_Cn_closed_forms_random(rig: RigParams) -> None:
    d = design(rig)
    np.testing.assert_allclose(eval_matrix(d.Cn, S), cn_closed_form(rig, S), rtol=1e-12, atol=0)
    np.testing.assert_allclose(eval_matrix(d.Cn, S), cn_from_H(rig, d, S), rtol=1e-8, atol=0)


# ----------------------------------------------------------------------------------------
# Plant realization
# ----------------------------------------------------------------------------------------


def test_plant_ss_is_Eq11() -> None:
    A, B, C = plant_ss(TABLE1.paper)
    n = A.shape[0]
    resp = np.array([C @ np.linalg.solve(sk * np.eye(n) - A, B) for sk in S])
    np.testing.assert_allclose(resp, H_eval(TABLE1.paper, S), rtol=1e-12, atol=0)
    poles = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(poles[-1], 0.0, rtol=0, atol=1e-12)  # trap 1: x integrates


# ----------------------------------------------------------------------------------------
# Realizations
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "order"), [("p", 0), ("noninteracting", 3), ("proposed", 11)])
def test_realization_orders_are_minimal(name: str, order: int) -> None:
    rep = realization_report(design(TABLE1), name)
    assert rep.order == order
    assert rep.minimal
    if order:
        # python-control's minimal realization (slycot) finds nothing to remove.
        sysc = continuous_controller(design(TABLE1), name)
        assert control.minreal(sysc, verbose=False).nstates == order


@pytest.mark.parametrize("name", ["noninteracting", "proposed"])
def test_realization_matches_transfer_functions(name: str) -> None:
    d = design(TABLE1)
    r = realize(d, name)
    ref = controller_reference(d, name, S)
    got = r.eval(S)
    # Entry-wise relative error; every entry is nonzero in this band.
    err = np.abs(got - ref) / np.abs(ref)
    assert err.max() <= 1e-9, f"max rel error {err.max():.3g}"


def test_p_controller_is_static_gains() -> None:
    r = realize(design(TABLE1), "p")
    dp = TABLE1.design
    D = np.array([[dp.K_PF, 0, -dp.K_PF, 0], [0, dp.K_PX, 0, -dp.K_PX]])
    np.testing.assert_allclose(r.D, D, rtol=1e-15, atol=0)
    assert r.order == 0


@given(rigs())
@PROPERTY
def test_realization_orders_random(rig: RigParams) -> None:
    assert realization_report(design(rig), "proposed").minimal
    assert realize(design(rig), "proposed").order == 11
    assert realize(design(rig), "noninteracting").order == 3


# ----------------------------------------------------------------------------------------
# Closed loops with H(s)
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["noninteracting", "proposed"])
def test_closed_loop_table1(name: str) -> None:
    diag, off, worst = loop_errors(TABLE1, name)
    assert diag <= 1e-6, f"max rel error {diag:.3g}"
    assert off <= 1e-6, f"off-diagonal {off:.3g}"
    assert worst < 0.0


@given(rigs())
@PROPERTY
def test_closed_loop_random(rig: RigParams) -> None:
    for name in ("noninteracting", "proposed"):
        diag, off, worst = loop_errors(rig, name)
        assert diag <= 1e-6, f"{name}: max rel error {diag:.3g}"
        assert off <= 1e-6, f"{name}: off-diagonal {off:.3g}"
        assert worst < 0.0, f"{name}: pole with real part {worst}"


@given(rigs())
@PROPERTY
def test_p_controller_refused_exactly_when_unstable(rig: RigParams) -> None:
    """The P baseline is not stable for every valid rig (lower P10, P20 lower K_E and the
    damping of the x loop): closed_loop_check must refuse exactly those as not internally
    stable. A stable one may still be refused, for its sampling (Ts too slow for it), but
    never for internal stability. Both branches run: 2 of the 20 derandomized rigs are
    unstable."""
    stable = bool(np.max(closed_loop(design(rig), "p").poles.real) < 0.0)
    if stable:
        try:
            assert closed_loop_check(design(rig), "p").max_real_pole < 0.0
        except DesignError as exc:
            assert "not internally stable" not in str(exc) and "sampled" in str(exc), exc
    else:
        with pytest.raises(DesignError, match="not internally stable"):
            closed_loop_check(design(rig), "p")


def test_closed_loop_poles_table1() -> None:
    """Internal stability: the whole interconnection (4 + n states), NOTES traps 1 and 3."""
    d = design(TABLE1)
    for name, n_ctrl in (("p", 0), ("noninteracting", 3), ("proposed", 11)):
        cl = closed_loop(d, name)
        assert cl.poles.size == 4 + n_ctrl
        assert np.all(cl.poles.real < 0)
    # The leak pole -eta k_p0 (cancelled by Cn's zero) is the slowest closed-loop pole.
    for name in ("noninteracting", "proposed"):
        poles = closed_loop(d, name).poles
        slowest = poles[np.argmax(poles.real)]
        np.testing.assert_allclose(slowest, -d.leak, rtol=1e-9, atol=0)


def test_closed_loop_with_python_control_interconnect() -> None:
    """Independent tool: python-control's own realization of H and interconnect."""
    d = design(TABLE1)
    plant = control.ss(H_tf(TABLE1.paper), inputs=["u_a", "u_b"], outputs=["F", "x"], name="H")
    for name, ref in (("noninteracting", d.Hm), ("proposed", d.H_YR)):
        ctrl = continuous_controller(design(TABLE1), name)
        cl = control.interconnect(
            [plant, ctrl], inplist=["F_ref", "x_ref"], outlist=["F", "x"], name="cl"
        )
        T = np.moveaxis(np.asarray(cl(S)), -1, 0)
        R = eval_diag(ref, S)
        for i in range(2):
            err = np.max(np.abs(T[:, i, i] - R[:, i, i]) / np.abs(R[:, i, i]))
            assert err <= 1e-6, f"{name}: {err:.3g}"
            assert np.max(np.abs(T[:, i, 1 - i]) / np.abs(R[:, i, i])) <= 1e-6
        assert np.all(cl.poles().real < 0)


@pytest.mark.parametrize("name", ["noninteracting", "proposed"])
def test_disturbance_response_Eq21(name: str) -> None:
    """Y/d = H0 (I - J) with the observer (Eq. 21, H0 = Hm nominally), Hm without."""
    d = design(TABLE1)
    cl = closed_loop(d, name, disturbance=True)
    T = cl.eval(S)[:, :2, 2:4]
    Hm = eval_diag(d.Hm, S)
    ref = Hm @ (np.eye(2)[None] - eval_diag(d.J, S)) if name == "proposed" else Hm
    for i in range(2):
        np.testing.assert_allclose(T[:, i, i], ref[:, i, i], rtol=1e-6, atol=0)
        assert np.max(np.abs(T[:, i, 1 - i]) / np.abs(ref[:, i, i])) <= 1e-6
    assert np.all(cl.poles.real < 0)


def test_closed_loop_with_physical_linearization() -> None:
    """Cross-model: the paper plant's own 6-state linearization (not Eq. 11) stays stable.

    Its equilibrium pressures differ slightly from P10, P20, so Y/R only approximates H_YR
    (a few percent, hence the loose tolerance).
    """
    lin = linearize(make_plant(TABLE1, "paper"))
    for name in CONTROLLERS:
        r = realize(design(TABLE1), name)
        Dy, Cc = r.D[:, 2:], r.C
        A = np.block([[lin.A + lin.B @ Dy @ lin.C, lin.B @ Cc], [r.B[:, 2:] @ lin.C, r.A]])
        assert np.all(np.linalg.eigvals(A).real < 0), name
        if name == "proposed":
            B = np.vstack([lin.B @ r.D[:, :2], r.B[:, :2]])
            C = np.hstack([lin.C, np.zeros((2, r.order))])
            n = A.shape[0]
            w = (1j * np.logspace(-1, 2, 50)).astype(np.complex128)
            T = np.array([C @ np.linalg.solve(sk * np.eye(n) - A, B) for sk in w])
            ref = eval_diag(design(TABLE1).H_YR, w)
            np.testing.assert_allclose(T[:, 0, 0], ref[:, 0, 0], rtol=0.05, atol=0)
            np.testing.assert_allclose(T[:, 1, 1], ref[:, 1, 1], rtol=0.05, atol=0)


# ----------------------------------------------------------------------------------------
# Sampling
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_sampled_closed_loop_stable(name: str, method: str) -> None:
    chk = closed_loop_check(design(TABLE1), name, method=method)
    assert chk.spectral_radius < 1.0
    assert chk.max_real_pole < 0.0
    # 1 kHz against poles below ~300 rad/s: a few percent of the step peak at most.
    assert chk.step_mismatch < 0.05
    sl = sampled_closed_loop(design(TABLE1), name, method=method)
    assert np.all(np.abs(sl.poles) < 1.0)


def test_sampled_closed_loop_with_one_sample_delay() -> None:
    rig = TABLE1.with_overrides(timing={"delay_samples": 1})
    for name in CONTROLLERS:
        chk = closed_loop_check(design(rig), name)
        assert chk.spectral_radius < 1.0


def test_sampled_loop_converges_to_continuous_as_Ts_shrinks() -> None:
    errs = [
        closed_loop_check(
            design(TABLE1.with_overrides(timing={"Ts": Ts})), "proposed"
        ).step_mismatch
        for Ts in (2e-3, 1e-3, 5e-4)
    ]
    assert errs[0] > errs[1] > errs[2]


def test_tustin_is_the_bilinear_map() -> None:
    """Gd(e^{jwT}) = Gc(j (2/T) tan(wT/2)) exactly for Tustin without prewarping."""
    Ts = TABLE1.timing.Ts
    for name in ("noninteracting", "proposed"):
        ctrl = build_controller(TABLE1, name, method="tustin")
        r = realize(design(TABLE1), name)
        w = np.logspace(-1, np.log10(0.9 * np.pi / Ts), 60)
        z = np.exp(1j * w * Ts)
        n = ctrl.order
        Gd = np.array(
            [ctrl.C @ np.linalg.solve(zk * np.eye(n) - ctrl.A, ctrl.B) + ctrl.D for zk in z]
        )
        Gc = r.eval(1j * 2 / Ts * np.tan(w * Ts / 2))
        np.testing.assert_allclose(Gd, Gc, rtol=1e-9, atol=1e-9 * np.abs(Gc).max())


def test_zoh_matches_continuous_step_at_samples() -> None:
    """ZOH invariant: the discrete step response equals the continuous one at t = k Ts."""
    Ts = TABLE1.timing.Ts
    for name in ("noninteracting", "proposed"):
        ctrl = build_controller(TABLE1, name, method="zoh")
        sysc = continuous_controller(design(TABLE1), name)
        T = np.arange(400) * Ts
        for j in range(4):
            yc = control.forced_response(
                sysc, T, np.ones((4, T.size)) * (np.arange(4) == j)[:, None]
            )
            sysd = control.ss(ctrl.A, ctrl.B, ctrl.C, ctrl.D, Ts)
            yd = control.forced_response(
                sysd, T, np.ones((4, T.size)) * (np.arange(4) == j)[:, None]
            )
            scale = np.abs(yc.outputs).max()
            # control's continuous simulation uses its own matrix exponential per step.
            np.testing.assert_allclose(yd.outputs, yc.outputs, rtol=1e-9, atol=1e-9 * scale)


def test_build_controller_settings() -> None:
    for name, order in (("p", 0), ("noninteracting", 3), ("proposed", 11)):
        for method in ("tustin", "zoh"):
            c = build_controller(TABLE1, name, method=method)
            assert c.order == order
            assert c.Ts == TABLE1.timing.Ts
            assert c.u_max == TABLE1.valve.u_max
            assert c.method == (method if order else "static")
    assert build_controller(TABLE1, "proposed", anti_windup=True).anti_windup


# ----------------------------------------------------------------------------------------
# Errors
# ----------------------------------------------------------------------------------------


def test_unknown_names_are_refused() -> None:
    with pytest.raises(DesignError, match="allowed p, noninteracting, proposed"):
        build_controller(TABLE1, "pid")
    with pytest.raises(DesignError, match="allowed tustin, zoh"):
        build_controller(TABLE1, "proposed", method="foh")
    d = design(TABLE1)
    for fn in (realize, continuous_controller, closed_loop, closed_loop_check):
        with pytest.raises(DesignError, match="unknown controller"):
            fn(d, "lqr")
    with pytest.raises(DesignError, match="unknown controller"):
        export_design(TABLE1, "x", "tustin", False)


def test_too_slow_sampling_is_refused() -> None:
    rig = TABLE1.with_overrides(timing={"Ts": 0.05})
    with pytest.raises(DesignError, match="unstable loop|departs from the continuous") as exc:
        build_controller(rig, "proposed")
    assert "\n" not in str(exc.value)  # the error is one line


def test_internal_instability_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """A plant that is not the one designed for makes the loop unstable: refused."""
    import pneutrack.loops as lmod

    def wrong_sign(p: Any) -> Any:
        A, B, C = plant_ss(p)  # pneutrack.linear's, the function loops imports
        return A, -B, C

    monkeypatch.setattr(lmod, "plant_ss", wrong_sign)
    lmod.closed_loop_check.cache_clear()  # the check is cached per design
    try:
        with pytest.raises(DesignError, match="not internally stable"):
            closed_loop_check(design(TABLE1), "proposed")
        with pytest.raises(DesignError, match="not internally stable"):
            build_controller(TABLE1, "noninteracting")
    finally:
        lmod.closed_loop_check.cache_clear()


# ----------------------------------------------------------------------------------------
# Export and description
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CONTROLLERS)
def test_export_design_shape(name: str) -> None:
    out = export_design(TABLE1, name, "tustin", False)
    out = json.loads(json.dumps(out))  # JSON ready
    assert set(out) == {
        "schema", "controller", "inputs", "outputs", "units", "operating_point", "continuous",
        "discrete", "converters", "derived", "provenance",
    }  # fmt: skip
    assert out["controller"] == name
    assert out["inputs"] == ["F_ref", "x_ref", "F", "x"]
    assert out["outputs"] == ["u_a", "u_b"]
    assert set(out["continuous"]) == {"A", "B", "C", "D"}
    assert set(out["discrete"]) == {
        "Ts", "method", "A", "B", "C", "D", "u_max", "anti_windup", "L", "shaping",
        "friction_comp",
    }  # fmt: skip
    assert out["discrete"]["anti_windup"] is False and not np.any(out["discrete"]["L"])
    assert out["discrete"]["shaping"] is None
    assert out["discrete"]["friction_comp"] is None
    assert set(out["derived"]) == {"eta", "K_E", "beta", "alpha", "h", "g"}
    assert len(out["derived"]["h"]) == 3 and len(out["derived"]["g"]) == 5
    ctrl = build_controller(TABLE1, name)
    np.testing.assert_array_equal(np.array(out["discrete"]["D"]), ctrl.D)
    if ctrl.order:
        np.testing.assert_array_equal(np.array(out["discrete"]["A"]), ctrl.A)
    d = design(TABLE1)
    np.testing.assert_allclose(out["derived"]["g"], d.g, rtol=0, atol=0)


def test_describe_design_lists_everything() -> None:
    text = describe_design(TABLE1, "proposed")
    for key in (
        "eta",
        "K_E",
        "beta",
        "alpha",
        "h =",
        "g =",
        "Hm_",
        "J_",
        "C_f",
        "H_YR_",
        "K_",
        "Cn11",
        "Cn12",
        "Cn21",
        "Cn22",
        "C1_",
        "C2_",
        "order 11",
    ):
        assert key in text, key


@pytest.mark.integration
def test_import_design_does_not_load_control() -> None:
    code = "import sys, pneutrack.design; assert 'control' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
