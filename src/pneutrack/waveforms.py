"""Reference components and their waveforms: what each kind of scenario reference is and
what it contributes at the sample times.

Each kind of component of :mod:`pneutrack.scenarios` (``steps``, ``sines``, ``ramps``,
``chirps``, ``prbs``, ``csv``) is a frozen dataclass here (:data:`KINDS`, in the order
they are summed) whose ``at(t)`` is a pure numpy function of the sample times ``t``
(n,) [s]: the component's contribution (n,), a deviation from the operating point (F0 [N]
or x0 [m]). :meth:`pneutrack.scenarios.Scenario.deviations` sums them per channel. Each
component starts at its own ``t`` [s]; a sample counts as at or after it when it is within
1e-12 s (sample instants ``k Ts`` are not exact in binary floating point), the rule the
steps and sines have always used, so the paper's scenarios are bit-identical.

Each class's ``KEYS`` lists its TOML keys in file order, the kind of value each takes and
its default (:data:`REQUIRED` when it has none); :mod:`pneutrack.scenarios` parses and
writes every kind from it. Also here: the maximal-length LFSR behind :func:`prbs` and the
reader of the CSV text a ``csv`` component replays (:func:`csv_columns`; the file itself is
read by :mod:`pneutrack.scenarios`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from pneutrack.errors import ScenarioError

__all__ = [
    "KINDS",
    "REQUIRED",
    "Chirp",
    "Component",
    "CsvReplay",
    "Prbs",
    "Ramp",
    "Sine",
    "Step",
    "SWEEPS",
    "LFSR_TAPS",
    "step",
    "sine",
    "ramp",
    "chirp",
    "chirp_phase",
    "chirp_frequency",
    "prbs",
    "prbs_bits",
    "prbs_length",
    "lfsr_order",
    "replay",
    "csv_columns",
]

Array = NDArray[np.float64]

#: Frequency sweeps of a chirp: 'log' (exponential, equal time per octave) or 'linear'.
SWEEPS = ("log", "linear")

# A sample within this of a start time counts as at it (k Ts is not exact in binary).
_EPS_T = 1e-12

#: Feedback taps of a Fibonacci LFSR with a primitive polynomial of each order n:
#: x^n + the other taps' powers + 1, as listed for maximum-length counters in Xilinx
#: XAPP052, Table 3. Each gives the full period 2^n - 1 (verified: orders up to 16 by
#: the waveform tests, 17-24 once by the same loop).
LFSR_TAPS: dict[int, tuple[int, ...]] = {
    3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5),
    10: (10, 7), 11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1),
    15: (15, 14), 16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11), 19: (19, 6, 2, 1),
    20: (20, 17), 21: (21, 19), 22: (22, 21), 23: (23, 18), 24: (24, 23, 22, 17),
}  # fmt: skip


def _local(t: Array, t0: float) -> Array:
    """Time since ``t0`` [s], 0 for samples before it."""
    return np.maximum(t - t0, 0.0)


def step(t: Array, t0: float, height: float) -> Array:
    """``height 1(t >= t0)``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    t0 : float
        Step time [s].
    height : float
        [N or m].
    """
    return np.where(t >= t0 - _EPS_T, height, 0.0)


def sine(t: Array, t0: float, amplitude: float, frequency: float, phase: float) -> Array:
    """``amplitude sin(2 pi frequency (t - t0) + phase) 1(t >= t0)`` (frequency [Hz], phase
    [rad])."""
    arg = 2.0 * math.pi * frequency * (t - t0) + phase
    return np.where(t >= t0 - _EPS_T, amplitude * np.sin(arg), 0.0)


def ramp(t: Array, t0: float, rate: float, duration: float) -> Array:
    """A constant-velocity segment: ``rate min(t - t0, duration)`` from ``t0`` on, 0 before.

    Parameters
    ----------
    rate : float
        [N/s or m/s].
    duration : float
        [s], > 0. From ``t0 + duration`` on the contribution holds ``rate duration``.
    """
    return rate * np.minimum(_local(t, t0), duration)


def chirp_phase(tau: Array, f0: float, f1: float, duration: float, sweep: str) -> Array:
    """Phase [rad] of a sweep from ``f0`` to ``f1`` [Hz] over ``duration`` [s], 0 at tau = 0.

    Notes
    -----
    With T = duration, linear: f(tau) = f0 + (f1 - f0) tau / T and
    phi = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 T)). Log (exponential):
    f(tau) = f0 (f1 / f0)^(tau / T) and phi = 2 pi f0 T ((f1 / f0)^(tau / T) - 1) / ln(f1 / f0),
    which is 2 pi f0 tau when f1 = f0. In both, phi' / (2 pi) = f(tau) (:func:`chirp_frequency`).
    """
    if sweep == "linear":
        return 2.0 * math.pi * (f0 * tau + 0.5 * (f1 - f0) / duration * tau * tau)
    if sweep != "log":
        raise ScenarioError(f"sweep = {sweep!r}: allowed {', '.join(SWEEPS)}")
    k = math.log(f1 / f0) / duration
    if k == 0.0:
        return 2.0 * math.pi * f0 * tau
    return 2.0 * math.pi * f0 * np.expm1(k * tau) / k


def chirp_frequency(tau: Array, f0: float, f1: float, duration: float, sweep: str) -> Array:
    """Instantaneous frequency [Hz] of :func:`chirp_phase` at ``tau`` [s] into the sweep."""
    if sweep == "linear":
        return f0 + (f1 - f0) * tau / duration
    if sweep != "log":
        raise ScenarioError(f"sweep = {sweep!r}: allowed {', '.join(SWEEPS)}")
    return f0 * (f1 / f0) ** (tau / duration)


def chirp(
    t: Array, t0: float, amplitude: float, f0: float, f1: float, duration: float, sweep: str
) -> Array:
    """``amplitude sin(phi(t - t0))`` for t in [t0, t0 + duration], 0 outside.

    ``phi`` is :func:`chirp_phase`: 0 at the start (the chirp starts at 0, rising for a
    positive amplitude) and sweeping from ``f0`` to ``f1`` [Hz].
    """
    tau = t - t0
    on = (tau >= -_EPS_T) & (tau <= duration + _EPS_T)
    tau = np.clip(tau, 0.0, duration)
    return np.where(on, amplitude * np.sin(chirp_phase(tau, f0, f1, duration, sweep)), 0.0)


def lfsr_order(n_bits: int) -> int:
    """The smallest LFSR order of :data:`LFSR_TAPS` whose period 2^n - 1 holds ``n_bits``."""
    for n in LFSR_TAPS:
        if 2**n - 1 >= n_bits:
            return n
    raise ScenarioError(
        f"a PRBS of {n_bits} clock periods: allowed up to {2 ** max(LFSR_TAPS) - 1}"
    )


def prbs_length(duration: float, clock: float) -> int:
    """Bits of a PRBS of ``duration`` [s] at ``clock`` [s]: ceil(duration / clock), >= 1.

    Raises
    ------
    ScenarioError
        More bits than the longest register of :data:`LFSR_TAPS` gives in one period.
    """
    ratio = duration / clock
    most = 2 ** max(LFSR_TAPS) - 1
    if not ratio <= most:
        raise ScenarioError(
            f"a PRBS of duration / clock = {ratio:.4g} clock periods: allowed up to {most}"
        )
    return max(1, math.ceil(ratio - 1e-9))


def prbs_bits(n_bits: int, seed: int, count: int | None = None) -> NDArray[np.int8]:
    """Output bits (0 or 1) of the maximal-length Fibonacci LFSR of a ``n_bits`` sequence.

    The order is :func:`lfsr_order` (n_bits), so the sequence covers between half a
    period and one; with n_bits = 2^n - 1 it is one whole m-sequence: balanced within one
    bit, its periodic autocorrelation -1/(2^n - 1) off the peak. The register starts at
    ``1 + seed mod (2^n - 1)``, never 0; different seeds of one order give shifts of the
    same m-sequence. Returns the first ``count`` bits (default ``n_bits``; fewer when a
    run ends before the sequence).
    """
    n = lfsr_order(n_bits)
    shifts = tuple(n - tap for tap in LFSR_TAPS[n])
    state = 1 + seed % (2**n - 1)
    out = np.empty(n_bits if count is None else min(count, n_bits), dtype=np.int8)
    for i in range(len(out)):
        out[i] = state & 1
        fb = 0
        for s in shifts:
            fb ^= state >> s
        state = (state >> 1) | ((fb & 1) << (n - 1))
    return out


def prbs(t: Array, t0: float, amplitude: float, clock: float, duration: float, seed: int) -> Array:
    """A pseudo-random binary sequence: ``+amplitude`` for bit 1, ``-amplitude`` for bit 0.

    Bit k of :func:`prbs_bits` holds on [t0 + k clock, t0 + (k + 1) clock); the sequence
    covers [t0, t0 + duration) (ceil(duration / clock) bits, the last one cut at the end)
    and is 0 outside.
    """
    tau = t - t0
    n_bits = prbs_length(duration, clock)
    # A sample a hair before a clock edge (k Ts in binary) belongs to the next bit.
    k = np.minimum(np.floor(np.maximum(tau, 0.0) / clock + 1e-9), n_bits - 1).astype(np.int64)
    bits = prbs_bits(n_bits, seed, count=int(k.max()) + 1 if len(k) else 1)
    on = (tau >= -_EPS_T) & (tau < duration - _EPS_T)
    return np.where(on, np.where(bits[k] == 1, amplitude, -amplitude), 0.0)


def replay(t: Array, t0: float, times: Array, values: Array, scale: float) -> Array:
    """``scale value(t - t0)``, linearly interpolated; 0 before the first sample time, the
    last value held after the last.

    Parameters
    ----------
    times : ndarray, shape (m,)
        Strictly increasing sample times of the replayed signal [s], relative to ``t0``.
    values : ndarray, shape (m,)
        Its values [N or m], finite.
    """
    tau = t - t0
    on = tau >= times[0] - _EPS_T
    return np.where(on, scale * np.interp(tau, times, values), 0.0)


def csv_columns(text: str, time_column: str, column: str, where: str) -> tuple[Array, Array]:
    """The time and value columns of CSV text (a header of names, then rows of numbers).

    Blank lines and lines starting with '#' are skipped; columns are separated by commas.

    Raises
    ------
    ScenarioError
        No header or no rows, a missing column, a row without a finite number in either
        column, or times that do not strictly increase. One line naming ``where``.
    """
    lines = [(i, ln) for i, ln in enumerate(text.splitlines(), 1) if ln.strip() and ln[0] != "#"]
    if not lines:
        raise ScenarioError(f"{where}: the file is empty (no header line)")
    header = [c.strip() for c in lines[0][1].split(",")]
    idx: list[int] = []
    for name in (time_column, column):
        if name not in header:
            cols = ", ".join(repr(c) for c in header)
            raise ScenarioError(f"{where}: no column {name!r} in the header, allowed {cols}")
        idx.append(header.index(name))
    if len(lines) < 2:
        raise ScenarioError(f"{where}: no rows after the header")
    data = np.empty((len(lines) - 1, 2))
    for row, (number, line) in enumerate(lines[1:]):
        parts = line.split(",")
        for j, (name, i) in enumerate(zip((time_column, column), idx, strict=True)):
            cell = parts[i].strip() if i < len(parts) else ""
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ScenarioError(
                    f"{where}: line {number}: {name} = {cell!r} must be a finite number"
                )
            data[row, j] = v
    times, values = data[:, 0], data[:, 1]
    bad = np.flatnonzero(np.diff(times) <= 0.0)
    if bad.size:
        r = int(bad[0]) + 1
        raise ScenarioError(
            f"{where}: {time_column} must strictly increase: line {lines[r + 1][0]} has "
            f"{float(times[r])!r} after {float(times[r - 1])!r}"
        )
    return times, values


# ------------------------------------------------------------------ components as data
#: The default of a key that must be given.
REQUIRED = object()
#: A key's (name, kind of value, default). Kinds: 'time' (finite, >= 0 s), 'number'
#: (finite), 'positive' (finite, > 0), 'seed' (an integer >= 0), 'sweep' (one of
#: :data:`SWEEPS`), 'text' (a non-empty string).
Key = tuple[str, str, object]


@dataclass(frozen=True)
class Step:
    """A reference step of ``height`` [N or m] on ``channel`` ('F' or 'x') at ``t`` [s]."""

    KEYS: ClassVar[tuple[Key, ...]] = (("t", "time", REQUIRED), ("height", "number", REQUIRED))
    t: float
    channel: str
    height: float

    def at(self, t: Array) -> Array:
        """:func:`step` at the sample times ``t`` (n,) [s]."""
        return step(t, self.t, self.height)


@dataclass(frozen=True)
class Sine:
    """``amplitude sin(2 pi frequency (t - t0) + phase)`` from ``t`` on, on ``channel``."""

    KEYS: ClassVar[tuple[Key, ...]] = (
        ("t", "time", 0.0), ("amplitude", "number", REQUIRED),
        ("frequency", "positive", REQUIRED), ("phase", "number", 0.0),
    )  # fmt: skip
    t: float
    channel: str
    amplitude: float
    frequency: float
    phase: float = 0.0

    def at(self, t: Array) -> Array:
        """:func:`sine` at the sample times ``t`` (n,) [s]."""
        return sine(t, self.t, self.amplitude, self.frequency, self.phase)


@dataclass(frozen=True)
class Ramp:
    """From ``t`` [s] the reference moves at ``rate`` [N/s or m/s] for ``duration`` [s],
    then stays where it got (:func:`ramp`)."""

    KEYS: ClassVar[tuple[Key, ...]] = (
        ("t", "time", REQUIRED), ("rate", "number", REQUIRED),
        ("duration", "positive", REQUIRED),
    )  # fmt: skip
    t: float
    channel: str
    rate: float
    duration: float

    def at(self, t: Array) -> Array:
        """:func:`ramp` at the sample times ``t`` (n,) [s]."""
        return ramp(t, self.t, self.rate, self.duration)


@dataclass(frozen=True)
class Chirp:
    """A sine of ``amplitude`` [N or m] swept from ``f0`` to ``f1`` [Hz] over ``duration``
    [s] from ``t`` [s], ``sweep`` 'log' or 'linear', phase 0 at the start (:func:`chirp`)."""

    KEYS: ClassVar[tuple[Key, ...]] = (
        ("t", "time", REQUIRED), ("amplitude", "number", REQUIRED),
        ("f0", "positive", REQUIRED), ("f1", "positive", REQUIRED),
        ("duration", "positive", REQUIRED), ("sweep", "sweep", "log"),
    )  # fmt: skip
    t: float
    channel: str
    amplitude: float
    f0: float
    f1: float
    duration: float
    sweep: str = "log"

    def at(self, t: Array) -> Array:
        """:func:`chirp` at the sample times ``t`` (n,) [s]."""
        return chirp(t, self.t, self.amplitude, self.f0, self.f1, self.duration, self.sweep)


@dataclass(frozen=True)
class Prbs:
    """+-``amplitude`` [N or m], one LFSR bit per ``clock`` [s] on [t, t + duration)
    (:func:`prbs`), the bits fixed by ``seed``."""

    KEYS: ClassVar[tuple[Key, ...]] = (
        ("t", "time", REQUIRED), ("amplitude", "number", REQUIRED),
        ("clock", "positive", REQUIRED), ("duration", "positive", REQUIRED),
        ("seed", "seed", REQUIRED),
    )  # fmt: skip
    t: float
    channel: str
    amplitude: float
    clock: float
    duration: float
    seed: int

    def at(self, t: Array) -> Array:
        """:func:`prbs` at the sample times ``t`` (n,) [s]."""
        return prbs(t, self.t, self.amplitude, self.clock, self.duration, self.seed)


@dataclass(frozen=True)
class CsvReplay:
    """``scale`` times column ``column`` of a CSV file against its ``time_column``, from
    ``t`` [s] on (:func:`replay`).

    Attributes
    ----------
    file : str
        The file's absolute path (resolved when the scenario was read).
    times, values : tuple of float
        Its time column [s] (strictly increasing) and value column [N or m], as read.
    """

    KEYS: ClassVar[tuple[Key, ...]] = (
        ("file", "text", REQUIRED), ("column", "text", REQUIRED), ("t", "time", 0.0),
        ("time_column", "text", "t"), ("scale", "number", 1.0),
    )  # fmt: skip
    channel: str
    file: str
    column: str
    t: float = 0.0
    time_column: str = "t"
    scale: float = 1.0
    times: tuple[float, ...] = (0.0,)
    values: tuple[float, ...] = (0.0,)

    def at(self, t: Array) -> Array:
        """:func:`replay` at the sample times ``t`` (n,) [s]."""
        return replay(t, self.t, np.array(self.times), np.array(self.values), self.scale)


Component = Step | Sine | Ramp | Chirp | Prbs | CsvReplay

#: Each kind of component by its key in a scenario's ``[F_ref]`` / ``[x_ref]`` table, in
#: the order :meth:`pneutrack.scenarios.Scenario.deviations` sums them.
KINDS: dict[str, type[Component]] = {
    "steps": Step, "sines": Sine, "ramps": Ramp, "chirps": Chirp, "prbs": Prbs, "csv": CsvReplay,
}  # fmt: skip
