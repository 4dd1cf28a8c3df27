"""Reference waveforms (pneutrack.waveforms): each generator's values, by hand derivation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pneutrack.errors import ScenarioError
from pneutrack.waveforms import (
    LFSR_TAPS,
    SWEEPS,
    chirp,
    chirp_frequency,
    chirp_phase,
    csv_columns,
    lfsr_order,
    prbs,
    prbs_bits,
    prbs_length,
    ramp,
    replay,
    sine,
    step,
)

TS = 1e-3
T = np.arange(0, 20_000, dtype=np.float64) * TS  # 20 s at 1 kHz: the sample instants k Ts


def test_steps_and_sines_are_the_formulas_they_always_were() -> None:
    """Bit for bit the expressions Scenario.deviations had before the waveforms module:
    tests/test_golden.py depends on it."""
    old_step = np.where(T >= 0.5 - 1e-12, 500.0, 0.0)
    arg = 2.0 * math.pi * 0.5 * (T - 0.5) + 0.3
    old_sine = np.where(T >= 0.5 - 1e-12, 300.0 * np.sin(arg), 0.0)
    np.testing.assert_array_equal(step(T, 0.5, 500.0), old_step)
    np.testing.assert_array_equal(sine(T, 0.5, 300.0, 0.5, 0.3), old_sine)
    k = round(0.5 / TS)  # the step's own sample counts as after it
    assert step(T, 0.5, 1.0)[k] == 1.0 and step(T, 0.5, 1.0)[k - 1] == 0.0


def test_ramp_moves_at_its_rate_then_holds_what_it_reached() -> None:
    r = ramp(T, 1.0, 0.02, 1.5)
    k = np.searchsorted(T, [0.5, 1.0, 1.7, 2.5, 10.0])
    # 0 before the start; rate (t - t0) on the segment; rate * duration from its end on.
    np.testing.assert_allclose(r[k], [0.0, 0.0, 0.02 * 0.7, 0.03, 0.03], rtol=1e-12, atol=1e-15)
    assert r[-1] == 0.02 * 1.5  # exactly the product: min(t - t0, duration) = duration
    # Constant velocity: the sampled rate is `rate` on the segment and 0 outside it.
    v = np.diff(r) / TS
    seg = (T[1:] > 1.0 + TS / 2) & (T[1:] < 2.5 - TS / 2)
    np.testing.assert_allclose(v[seg], 0.02, rtol=1e-9, atol=0)  # rounding of k Ts
    assert not v[(T[1:] < 1.0) | (T[1:] > 2.5 + TS / 2)].any()
    # The sum of ramps of a triangle comes back where it started.
    tri = ramp(T, 0.5, 0.01, 2.0) + ramp(T, 2.5, -0.01, 2.0)
    assert abs(tri[-1]) < 1e-17 and tri.max() == pytest.approx(0.02, rel=1e-12)


@pytest.mark.parametrize("sweep", SWEEPS)
def test_chirp_sweeps_from_f0_to_f1_starting_at_zero(sweep: str) -> None:
    f0, f1, dur = 0.3, 5.0, 19.0
    # Instantaneous frequency = phase' / 2 pi: a central difference of the phase, and its
    # closed form, at the start and at the end of the sweep.
    h = 1e-6
    for tau, f in ((h, f0), (dur - h, f1)):
        dphi = chirp_phase(np.array([tau - h, tau + h]), f0, f1, dur, sweep)
        # Central difference of a smooth phase: error O(h^2 phi''') plus rounding ~1e-10.
        assert (dphi[1] - dphi[0]) / (2 * h) / (2 * math.pi) == pytest.approx(f, rel=1e-6)
    fr = chirp_frequency(np.array([0.0, dur]), f0, f1, dur, sweep)
    np.testing.assert_allclose(fr, [f0, f1], rtol=1e-12, atol=0)
    c = chirp(T, 0.5, 150.0, f0, f1, dur, sweep)
    k0 = round(0.5 / TS)
    assert c[k0] == 0.0 and c[k0 + 1] > 0.0  # phase 0 at t0, rising for amplitude > 0
    assert not c[T < 0.5 - TS / 2].any() and not c[T > 19.5 + TS / 2].any()
    assert np.abs(c).max() <= 150.0
    assert np.abs(c).max() == pytest.approx(150.0, rel=1e-3)  # peaks land between samples


def test_chirp_values_by_hand() -> None:
    """Linear 1 -> 3 Hz over 2 s: phi(tau) = 2 pi (tau + 0.5 tau^2), phi(1) = 3 pi. Log 1 -> 4 Hz
    over 2 s: k = ln 2, phi(tau) = 2 pi (2^tau - 1) / ln 2."""
    tau = np.array([1.0, 1.5])
    np.testing.assert_allclose(
        chirp_phase(tau, 1.0, 3.0, 2.0, "linear"),
        [3 * math.pi, 2 * math.pi * (1.5 + 0.5 * 2.25)], rtol=1e-15, atol=0,
    )  # fmt: skip
    np.testing.assert_allclose(
        chirp_phase(tau, 1.0, 4.0, 2.0, "log"),
        2 * math.pi * (2.0**tau - 1) / math.log(2), rtol=1e-14, atol=0,
    )  # fmt: skip
    # f1 = f0: the log sweep is a sine of f0 (no 0 / 0).
    np.testing.assert_allclose(chirp_phase(tau, 2.0, 2.0, 2.0, "log"), 4 * math.pi * tau,
                               rtol=1e-15, atol=0)  # fmt: skip
    # A downward sweep (f0 > f1) is allowed and is the mirror in frequency.
    np.testing.assert_allclose(chirp_frequency(np.array([2.0]), 4.0, 1.0, 2.0, "log"), [1.0],
                               rtol=1e-15, atol=0)  # fmt: skip
    with pytest.raises(ScenarioError, match="sweep = 'cubic': allowed log, linear"):
        chirp_phase(tau, 1.0, 2.0, 1.0, "cubic")


def test_lfsr_by_hand() -> None:
    """Order 3, taps (3, 2), register 001: the bits are 1, 0, 0, 1, 0, 1, 1 (worked by
    hand: feedback = b0 xor b1 into b2), a whole period, four ones and three zeros."""
    assert list(prbs_bits(7, seed=0)) == [1, 0, 0, 1, 0, 1, 1]
    assert lfsr_order(7) == 3 and lfsr_order(8) == 4 and lfsr_order(1) == 3
    # Another seed starts the register elsewhere: the same sequence, shifted.
    b = list(prbs_bits(7, seed=2))  # register 3 = 011: the 7th state above
    assert b == [1, 1, 0, 0, 1, 0, 1]


@pytest.mark.parametrize("order", [n for n in LFSR_TAPS if n <= 16])
def test_every_register_up_to_16_is_maximal_length(order: int) -> None:
    """Period 2^n - 1 (the taps are primitive) and a balanced period: 2^(n-1) ones.
    Orders 17-24 were checked the same way once (42 s); the test keeps to the fast ones."""
    n_bits = 2**order - 1
    assert lfsr_order(n_bits) == order
    bits = prbs_bits(n_bits, seed=0, count=None)
    assert int(bits.sum()) == 2 ** (order - 1)
    again = prbs_bits(n_bits, seed=n_bits)  # seed mod (2^n - 1) = 0: the same start
    np.testing.assert_array_equal(bits, again)
    # The register returns to its start after one period and not before: the bit pattern
    # of any n consecutive bits occurs once per period (each non-zero register state once).
    words = {tuple(np.roll(bits, -i)[:order]) for i in range(n_bits)} if order <= 10 else None
    assert words is None or len(words) == n_bits


def test_prbs_levels_edges_and_seeds() -> None:
    amp, clock, dur = 150.0, 0.2, 19.0
    p = prbs(T, 0.5, amp, clock, dur, seed=1)
    on = (T >= 0.5 - 1e-9) & (T < 19.5 - 1e-9)
    assert set(np.unique(p[on])) == {-amp, amp}  # only +-amplitude while on
    assert not p[~on].any()  # 0 outside [t, t + duration)
    # Changes only at clock edges t0 + k clock (to the sample).
    edges = T[1:][np.diff(p[:]) != 0.0]
    inner = edges[(edges > 0.5 + TS / 2) & (edges < 19.5 - TS / 2)]
    k = (inner - 0.5) / clock
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-6)
    # The bits are those of prbs_bits, one per clock period.
    bits = prbs_bits(prbs_length(dur, clock), seed=1)
    mid = 0.5 + (np.arange(len(bits)) + 0.5) * clock
    np.testing.assert_array_equal(p[np.round(mid / TS).astype(int)], np.where(bits, amp, -amp))
    # Deterministic per seed; another seed gives another sequence.
    np.testing.assert_array_equal(p, prbs(T, 0.5, amp, clock, dur, seed=1))
    assert (p != prbs(T, 0.5, amp, clock, dur, seed=2)).any()
    assert prbs_length(dur, clock) == 95 and prbs_length(19.0, 0.3) == 64


def test_prbs_longer_than_the_longest_register_is_refused() -> None:
    with pytest.raises(ScenarioError, match="allowed up to 16777215"):
        prbs_length(1e9, 1e-3)


def test_replay_interpolates_holds_its_end_and_is_zero_before() -> None:
    times, values = np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0, -2.0])
    t = np.array([0.2, 0.5, 1.0, 2.5, 3.5, 10.0])
    # t0 = 0.5, scale 2: 2 * value(t - 0.5), value interpolated between the rows.
    np.testing.assert_allclose(
        replay(t, 0.5, times, values, 2.0), [0.0, 0.0, 2.0, 0.0, -4.0, -4.0],
        rtol=1e-15, atol=1e-15,
    )  # fmt: skip
    # A replay whose first row is after its start is 0 until that row.
    late = replay(t, 0.0, np.array([1.0, 2.0]), np.array([5.0, 5.0]), 1.0)
    np.testing.assert_array_equal(late, [0.0, 0.0, 5.0, 5.0, 5.0, 5.0])


def test_csv_columns_reads_the_named_columns() -> None:
    text = "# logged\n\nt, F_ref ,x\n0,1,9\n0.5,2,9\n# a note\n1.5,-1,9\n"
    times, values = csv_columns(text, "t", "F_ref", "f.csv")
    np.testing.assert_array_equal(times, [0.0, 0.5, 1.5])
    np.testing.assert_array_equal(values, [1.0, 2.0, -1.0])


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "the file is empty"),
        ("t,F\n", "no rows after the header"),
        ("t,G\n0,1\n", "no column 'F' in the header, allowed 't', 'G'"),
        ("s,F\n0,1\n", "no column 't' in the header"),
        ("t,F\n0,1\n1,nan\n", "line 3: F = 'nan' must be a finite number"),
        ("t,F\n0,1\n1,inf\n", "line 3: F = 'inf' must be a finite number"),
        ("t,F\n0,1\n1\n", "line 3: F = '' must be a finite number"),
        ("t,F\n0,1\nx,2\n", "line 3: t = 'x' must be a finite number"),
        ("t,F\n0,1\n1,2\n1,3\n", "t must strictly increase: line 4 has 1.0 after 1.0"),
        ("t,F\n0,1\n2,2\n1,3\n", "line 4 has 1.0 after 2.0"),
    ],
)
def test_bad_csv_text_is_refused_in_one_line(text: str, needle: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        csv_columns(text, "t", "F", "f.csv")
    msg = str(exc.value)
    assert needle in msg and msg.startswith("f.csv: ") and "\n" not in msg
