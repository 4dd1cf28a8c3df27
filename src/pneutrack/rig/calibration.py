"""Converter calibration: A/D and D/A counts <-> SI units, from the rig file's ``[sensors]``.

Every reading and command crosses the rig boundary as raw converter counts; this module
is the one place that turns them into SI units and back, with the arithmetic of
:mod:`pneutrack.sim` (``measure``, ``adc_counts``, ``dac``) operation for operation, so
that a loop running on counts reproduces :func:`pneutrack.sim.simulate` to round-off::

    F    = F_min  + F_lsb  * c_F          F_lsb  = (F_max  - F_min)  / (2^F_bits  - 1)
    x    = x_min  + x_lsb  * c_x          x_lsb  = (x_max  - x_min)  / (2^x_bits  - 1)
    c_u  = clip(floor((u + centre - da_min) / da_lsb + 0.5), 0, 2^da_bits - 1)
    u    = da_min + da_lsb * c_u - centre, centre = (da_min + da_max) / 2

``u`` is the valve command as a deviation from the 5 V centre [V]. The safe command is
the count nearest the centre (:attr:`Calibration.centre_counts`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pneutrack.params import Rig

__all__ = ["Calibration"]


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
    def from_rig(cls, rig: Rig) -> Calibration:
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

    # --- sensors -------------------------------------------------------------------------
    def force(self, counts: float) -> float:
        """Load-cell counts -> F [N] (NaN stays NaN)."""
        return self.F_min + self.F_lsb * counts

    def position(self, counts: float) -> float:
        """Potentiometer counts -> x [m] (NaN stays NaN)."""
        return self.x_min + self.x_lsb * counts

    def force_counts(self, F: float) -> int:
        """F [N] -> nearest load-cell count in [0, F_top] (an ideal A/D)."""
        return _quantize(F, self.F_min, self.F_lsb, self.F_top)

    def position_counts(self, x: float) -> int:
        """x [m] -> nearest potentiometer count in [0, x_top] (an ideal A/D)."""
        return _quantize(x, self.x_min, self.x_lsb, self.x_top)

    # --- valves --------------------------------------------------------------------------
    def da_counts(self, u: float) -> int:
        """Valve command u [V about centre] -> nearest D/A count in [0, da_top].

        Same operations as :func:`pneutrack.sim.adc_counts` applied to ``u + centre``.
        """
        return _quantize(u + self.centre, self.da_min, self.da_lsb, self.da_top)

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


def _quantize(value: float, vmin: float, lsb: float, top: int) -> int:
    """floor((value - vmin) / lsb + 0.5) clipped to [0, top]; NaN raises ValueError."""
    c = math.floor((value - vmin) / lsb + 0.5)
    if c < 0:
        return 0
    if c > top:
        return top
    return int(c)
