"""Converters: A/D and D/A counts <-> SI units, in one place for the simulator and the rig.

Every reading and command that crosses a rig boundary is a raw converter count; this module
is the one place that turns counts into SI units and back, from the rig file's
``[sensors]`` table::

    F    = F_min  + F_lsb  * c_F          F_lsb  = (F_max  - F_min)  / (2^F_bits  - 1)
    x    = x_min  + x_lsb  * c_x          x_lsb  = (x_max  - x_min)  / (2^x_bits  - 1)
    c    = clip(floor((value - vmin) / lsb + 0.5), 0, top)          (A/D: nearest count)
    c_u  = the same for u + centre on the D/A scale, centre = (da_min + da_max) / 2
    u    = da_min + da_lsb * c_u - centre

``u`` is the valve command as a deviation from the valve centre [V]. The safe command is
the count nearest the centre (:attr:`Calibration.centre_counts`).

Two views of the same numbers:

* :class:`Calibration`, for Python code (the real-time loop, the back-ends, interlocks);
* :meth:`Calibration.vector`, the packed form the compiled kernels read
  (:func:`adc_counts`, :func:`measure`, :func:`dac`), with the indices ``S_*``.

Both use the one compiled :func:`adc_counts`, so a loop that runs on counts reproduces the
simulator to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from pneutrack._types import Array
from pneutrack.params import RigParams

__all__ = [
    "Calibration",
    "SensorModel",
    "sensor_model",
    "sensor_noise",
    "adc_counts",
    "measure",
    "dac",
    "counts_to_volts",
]

# Indices of the packed converter vector.
S_IDEAL, S_XMIN, S_XLSB, S_XTOP, S_FMIN, S_FLSB, S_FTOP, S_DMIN, S_DLSB, S_DTOP, S_DCEN = range(11)
N_SENSOR = 11


@njit(cache=True)
def adc_counts(value: float, vmin: float, lsb: float, top: float) -> float:  # pragma: no cover
    """A/D conversion: the nearest count ``floor((value - vmin) / lsb + 0.5)`` in [0, top].

    NaN stays NaN (a caller converting it to ``int`` gets a ValueError).
    """
    c = np.floor((value - vmin) / lsb + 0.5)
    if c < 0.0:
        c = 0.0
    elif c > top:
        c = top
    return float(c)


@njit(cache=True)
def measure(
    F: float, x: float, nF: float, nx: float, sc: Array, y: Array
) -> None:  # pragma: no cover - compiled
    """Measured (F, x) into ``y`` (2,): ideal, or noise (nF, nx) then A/D quantization."""
    if sc[S_IDEAL] != 0.0:
        y[0] = F
        y[1] = x
        return
    y[0] = sc[S_FMIN] + sc[S_FLSB] * adc_counts(F + nF, sc[S_FMIN], sc[S_FLSB], sc[S_FTOP])
    y[1] = sc[S_XMIN] + sc[S_XLSB] * adc_counts(x + nx, sc[S_XMIN], sc[S_XLSB], sc[S_XTOP])


@njit(cache=True)
def read_counts(
    F: float, x: float, nF: float, nx: float, sc: Array
) -> tuple[float, float]:  # pragma: no cover - compiled
    """A/D counts (F, x) of true outputs with noise (nF, nx): the counts of :func:`measure`."""
    cF = adc_counts(F + nF, sc[S_FMIN], sc[S_FLSB], sc[S_FTOP])
    cx = adc_counts(x + nx, sc[S_XMIN], sc[S_XLSB], sc[S_XTOP])
    return cF, cx


@njit(cache=True)
def counts_to_volts(c: float, sc: Array) -> float:  # pragma: no cover - compiled
    """D/A count -> valve command u [V about centre]."""
    return float(sc[S_DMIN] + sc[S_DLSB] * c - sc[S_DCEN])


@njit(cache=True)
def dac(u: float, sc: Array) -> float:  # pragma: no cover - compiled
    """D/A conversion of a command u [V about centre]: ideal, or the nearest 12-bit level."""
    if sc[S_IDEAL] != 0.0:
        return u
    return counts_to_volts(adc_counts(u + sc[S_DCEN], sc[S_DMIN], sc[S_DLSB], sc[S_DTOP]), sc)


@dataclass(frozen=True)
class Calibration:
    """Counts <-> SI conversions of one rig (build with :meth:`from_rig`).

    Attributes
    ----------
    F_min, F_lsb : float
        Load-cell reading at count 0 [N] and size of one count [N].
    x_min, x_lsb : float
        Potentiometer reading at count 0 [m] and size of one count [m].
    F_top, x_top, da_top : int
        Full-scale counts, 2^bits - 1.
    da_min, da_lsb : float
        D/A output at count 0 [V] and size of one count [V].
    centre : float
        Valve centre voltage (da_min + da_max) / 2 [V]; u = 0 there.
    """

    F_min: float
    F_lsb: float
    F_top: int
    x_min: float
    x_lsb: float
    x_top: int
    da_min: float
    da_lsb: float
    da_top: int
    centre: float

    @classmethod
    def from_rig(cls, rig: RigParams) -> Calibration:
        """The calibration of ``rig.sensors``."""
        s = rig.sensors
        return cls(
            F_min=s.F_min,
            F_lsb=s.lsb("F"),
            F_top=2**s.F_bits - 1,
            x_min=s.x_min,
            x_lsb=s.lsb("x"),
            x_top=2**s.x_bits - 1,
            da_min=s.da_min,
            da_lsb=s.lsb("da"),
            da_top=2**s.da_bits - 1,
            centre=0.5 * (s.da_min + s.da_max),
        )

    def vector(self, ideal: bool = False) -> Array:
        """The packed form (indices ``S_*``) read by the compiled kernels."""
        sc = np.zeros(N_SENSOR)
        sc[S_IDEAL] = 1.0 if ideal else 0.0
        sc[S_XMIN], sc[S_XLSB], sc[S_XTOP] = self.x_min, self.x_lsb, self.x_top
        sc[S_FMIN], sc[S_FLSB], sc[S_FTOP] = self.F_min, self.F_lsb, self.F_top
        sc[S_DMIN], sc[S_DLSB], sc[S_DTOP] = self.da_min, self.da_lsb, self.da_top
        sc[S_DCEN] = self.centre
        return sc

    # --- sensors -------------------------------------------------------------------------
    def force(self, counts: float) -> float:
        """Load-cell counts -> F [N] (NaN stays NaN)."""
        return self.F_min + self.F_lsb * counts

    def position(self, counts: float) -> float:
        """Potentiometer counts -> x [m] (NaN stays NaN)."""
        return self.x_min + self.x_lsb * counts

    def force_counts(self, F: float) -> int:
        """F [N] -> nearest load-cell count in [0, F_top] (an ideal A/D); NaN: ValueError."""
        return int(adc_counts(F, self.F_min, self.F_lsb, self.F_top))

    def position_counts(self, x: float) -> int:
        """x [m] -> nearest potentiometer count in [0, x_top] (an ideal A/D); NaN: ValueError."""
        return int(adc_counts(x, self.x_min, self.x_lsb, self.x_top))

    # --- valves --------------------------------------------------------------------------
    def da_counts(self, u: float) -> int:
        """Valve command u [V about centre] -> nearest D/A count in [0, da_top]."""
        return int(adc_counts(u + self.centre, self.da_min, self.da_lsb, self.da_top))

    def da_volts(self, counts: int) -> float:
        """D/A count -> output voltage [V] (absolute, 0-10 V on the paper's rig)."""
        return self.da_min + self.da_lsb * counts

    def command(self, counts: int) -> float:
        """D/A count -> valve command u [V about centre]."""
        return self.da_min + self.da_lsb * counts - self.centre

    @property
    def centre_counts(self) -> int:
        """The safe command: the D/A count nearest the valve centre (2048 for 12 bit, 0-10 V)."""
        return self.da_counts(0.0)


@dataclass(frozen=True)
class SensorModel:
    """Sensors and D/A of a plant: ``ideal`` (paper plant) or the rig's converters.

    ``vector`` is the packed form the compiled kernels read; ``noise_std`` is (F, x).
    """

    ideal: bool
    vector: Array
    noise_std: tuple[float, float]


def sensor_model(rig: RigParams, ideal: bool) -> SensorModel:
    """Sensor and D/A model of ``rig`` (``ideal`` bypasses noise and quantization)."""
    s = rig.sensors
    sc = Calibration.from_rig(rig).vector(ideal)
    return SensorModel(ideal, sc, (0.0, 0.0) if ideal else (s.F_noise, s.x_noise))


def sensor_noise(model: SensorModel, n: int, seed: int) -> Array:
    """Seeded sensor noise (n, 2) [N, m]: the same sequence for the simulator and the rig."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n, 2))
    return np.ascontiguousarray(z * np.asarray(model.noise_std))
