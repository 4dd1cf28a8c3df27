"""Tests of pneutrack.lti: sampling and the matrix exponential against scipy, step responses
against the sample-by-sample recursion, the exact balancing."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from pneutrack._types import CONTROLLERS
from pneutrack.design import assemble, design
from pneutrack.loops import closed_loop
from pneutrack.lti import SS, balance, discretize, expm, step_response
from pneutrack.params import RigParams

TABLE1 = RigParams()


def test_expm_equals_scipy_on_random_matrices() -> None:
    """Reference: scipy.linalg.expm. Well-scaled random matrices (||A||_1 up to ~50)."""
    rng = np.random.default_rng(1)
    for _ in range(100):
        n = int(rng.integers(1, 16))
        A = rng.standard_normal((n, n)) * 10 ** rng.uniform(-3, 1)
        ref = scipy.linalg.expm(A)
        np.testing.assert_allclose(expm(A), ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


@pytest.mark.parametrize("name", CONTROLLERS)
def test_zoh_of_the_closed_loop_equals_scipy(name: str) -> None:
    """The loop matrices mix N and m (||A Ts||_1 ~ 1e3): round-off grows with the norm and
    the conditioning of the exponential, hence 1e-10 of the largest entry."""
    cl = closed_loop(design(TABLE1), name)
    G = SS(cl.A, cl.B, cl.C, cl.D)
    mine = discretize(G, 1e-3, "zoh")
    Ad, Bd, *_ = scipy.signal.cont2discrete((cl.A, cl.B, cl.C, cl.D), 1e-3, method="zoh")
    np.testing.assert_allclose(mine.A, Ad, rtol=0, atol=1e-10 * np.max(np.abs(Ad)))
    np.testing.assert_allclose(mine.B, Bd, rtol=0, atol=1e-10 * np.max(np.abs(Bd)))


@pytest.mark.parametrize("name", ["noninteracting", "proposed"])
def test_tustin_equals_scipy_bilinear(name: str) -> None:
    """The same formulas as scipy.signal.cont2discrete(method='bilinear'), to round-off."""
    G = assemble(design(TABLE1), name)
    mine = discretize(G, TABLE1.timing.Ts, "tustin")
    ref = scipy.signal.cont2discrete((G.A, G.B, G.C, G.D), TABLE1.timing.Ts, method="bilinear")
    for a, b in zip((mine.A, mine.B, mine.C, mine.D), ref[:4], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * np.max(np.abs(b)))


def test_step_response_equals_the_recursion() -> None:
    rng = np.random.default_rng(2)
    n, m, p = 7, 2, 3
    Ad = rng.standard_normal((n, n))
    Ad *= 0.98 / max(abs(np.linalg.eigvals(Ad)))
    Bd, C, D = rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))
    for n_samples in (1, 31, 32, 33, 1001):
        ref = np.empty((n_samples, p, m))
        X = np.zeros((n, m))
        for k in range(n_samples):
            ref[k] = C @ X + D
            X = Ad @ X + Bd
        np.testing.assert_allclose(
            step_response(Ad, Bd, C, D, n_samples), ref, rtol=1e-12, atol=1e-12
        )


def test_balance_is_an_exact_power_of_two_similarity() -> None:
    """balance() returns T^-1 A T, T^-1 B, C T with T = diag(2^k): every entry equals the
    unbalanced one times a power of 2, exactly, so the transfer function is unchanged."""
    d = design(TABLE1)
    G = assemble(d, "proposed")  # balanced
    rng = np.random.default_rng(3)
    t = 2.0 ** rng.integers(-6, 7, G.n)  # unbalance it on purpose
    raw = SS(G.A * t[None, :] / t[:, None], G.B / t[:, None], G.C * t[None, :], G.D)
    out = balance(raw, np.ones(4))
    for a, b in ((out.A, raw.A), (out.B, raw.B), (out.C, raw.C)):
        assert np.array_equal(a == 0.0, b == 0.0)
        ratio = a[b != 0.0] / b[b != 0.0]
        np.testing.assert_array_equal(np.log2(np.abs(ratio)), np.round(np.log2(np.abs(ratio))))
        assert np.all(ratio > 0)
    np.testing.assert_array_equal(out.D, raw.D)
    s = (1j * np.logspace(-1, 3, 40)).astype(np.complex128)
    np.testing.assert_allclose(out.eval(s), raw.eval(s), rtol=1e-10, atol=0)
