"""Reference shaping inside the controller (an option beyond the paper).

The shaper conditions the two references before the
controller sees them, so that a step no longer asks the valves for tens of volts. Each
reference r (deviation) passes through unchanged while it moves at most ``rate`` per
second; the part of an increment beyond that, the *excess* ``e_k = dr_k - clip(dr_k,
+-rate Ts)``, is absorbed and released smoothly::

    r~_k = r_k - z_k,   z_k = sum_j e_j g(k - j),   g(m) = p^m (1 + m a + (m a)^2 / 2)
    p = exp(-Ts / tau),  a = Ts / tau

g is the complement of the step response of ``1 / (tau s + 1)^3`` sampled at the
instants, so a step of height H becomes ``H (1 - g)``: an S-curve with zero velocity and
acceleration at both ends and peak rate ``(2 / e^2) H / tau``, reaching the step exactly
(z decays to 0, no overshoot of r~). A reference that never moves faster than ``rate``
(the paper's sines, ramps below it) is passed bit for bit. z is realized exactly by the
three sums S0 = sum e p^m, S1 = sum e m p^m, S2 = sum e m^2 p^m, advanced each sample by
``S2 <- p (S2 + 2 S1 + S0)``, ``S1 <- p (S1 + S0)``, ``S0 <- p S0 + e_k``, and
``z = S0 + a S1 + a^2 S2 / 2``. :meth:`ReferenceShaping.derive` takes rate and tau from
the linear loop (its docstring); this is an addition to the paper, off in the reproduction.

The shaper is part of the controller object (:class:`pneutrack.discrete.StateSpaceController`
with ``shaping``): the compiled simulator and the real-time loop call the same
:func:`shape_references` before the same controller kernel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pneutrack._types import Array
from pneutrack.design import Design, design
from pneutrack.errors import DesignError
from pneutrack.loops import closed_loop
from pneutrack.params import RigParams

__all__ = ["ReferenceShaping", "ramp_demand", "shape_references", "SHAPER_LEN"]

#: Layout of the shaper's state vector (length SHAPER_LEN), per channel (F, x) pairs.
_SH_RATE, _SH_P, _SH_A, _SH_PREV, _SH_S0, _SH_S1, _SH_S2 = 0, 2, 4, 6, 8, 10, 12
_SH_STARTED = 14
SHAPER_LEN = 15


@njit(cache=True, fastmath=False)
def shape_references(sh: Array, w: Array) -> None:  # pragma: no cover - compiled
    """Shape ``w[0]``, ``w[1]`` (F_ref, x_ref deviations) in place (module docstring).

    ``sh`` (SHAPER_LEN,) holds ``rate Ts``, p, a per channel, then the state (previous
    raw reference, S0, S1, S2) and a started flag; an unstarted shaper takes the first
    reference as where it stands (no excess).
    """
    if sh[_SH_STARTED] == 0.0:
        sh[_SH_PREV] = w[0]
        sh[_SH_PREV + 1] = w[1]
        sh[_SH_STARTED] = 1.0
    for i in range(2):
        r = w[i]
        dr = r - sh[_SH_PREV + i]
        sh[_SH_PREV + i] = r
        lim = sh[_SH_RATE + i]
        exc = 0.0
        if dr > lim:
            exc = dr - lim
        elif dr < -lim:
            exc = dr + lim
        p = sh[_SH_P + i]
        s0 = sh[_SH_S0 + i]
        s1 = sh[_SH_S1 + i]
        s2 = sh[_SH_S2 + i]
        if s0 == 0.0 and s1 == 0.0 and s2 == 0.0 and exc == 0.0:
            continue  # nothing absorbed: r passes bit for bit
        s2 = p * (s2 + 2.0 * s1 + s0)
        s1 = p * (s1 + s0)
        s0 = p * s0 + exc
        a = sh[_SH_A + i]
        z = s0 + a * s1 + 0.5 * a * a * s2
        tiny = 1e-12 * lim
        if exc == 0.0 and abs(s0) <= tiny and abs(a * s1) <= tiny and abs(0.5 * a * a * s2) <= tiny:
            s0 = s1 = s2 = z = 0.0  # released to 1e-12 of one sample's rate: exact again
        sh[_SH_S0 + i] = s0
        sh[_SH_S1 + i] = s1
        sh[_SH_S2 + i] = s2
        w[i] = r - z


@dataclass(frozen=True)
class ReferenceShaping:
    """Rates and time constants of the reference shaper (module docstring).

    Parameters
    ----------
    rate_F, rate_x : float
        Pass-through rates [N/s, m/s]: a reference moving at most this fast is unchanged.
    tau_F, tau_x : float
        Release time constants [s]: a step of height H becomes an S-curve with peak rate
        ``(2 / e^2) H / tau`` (0.27 H / tau).
    """

    rate_F: float
    rate_x: float
    tau_F: float
    tau_x: float

    def __post_init__(self) -> None:
        for key in ("rate_F", "rate_x", "tau_F", "tau_x"):
            v = getattr(self, key)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not (math.isfinite(v) and v > 0)
            ):
                raise DesignError(f"reference shaping {key} = {v!r}: must be a finite number > 0")
            object.__setattr__(self, key, float(v))

    #: Fraction of the valve range a single-channel ramp at the pass-through rate may ask.
    RAMP_BUDGET = 0.9
    #: Peak rate of the release of a design step, as a fraction of the pass-through rate.
    RELEASE_BUDGET = 0.5

    @classmethod
    def derive(cls, rig: RigParams, name: str = "proposed") -> ReferenceShaping:
        """Defaults from the rig's linear loop (H(s) with the controller ``name``).

        ``rate_i = 0.9 u_max / max(|u_a|, |u_b|)`` over the linear loop's response to a
        unit ramp on reference i (the valve demand per N/s or m/s, peak over 3 s), so a
        ramp at the pass-through rate asks at most 90 % of the valve range. ``tau_i`` makes
        a design step (``F_max / 2``, ``L / 6``: 500 N and 50 mm for Table 1) release at
        half that rate: ``tau_i = (2 / e^2) H_i / (0.5 rate_i)``.
        """
        d = design(rig)
        peaks = ramp_demand(d, name)
        u_max = rig.valve.u_max
        rates = [cls.RAMP_BUDGET * u_max / pk for pk in peaks]
        heights = (0.5 * rig.sensors.F_max, rig.paper.L / 6.0)
        k = 2.0 / math.e**2
        taus = [k * h / (cls.RELEASE_BUDGET * r) for h, r in zip(heights, rates, strict=True)]
        return cls(rate_F=rates[0], rate_x=rates[1], tau_F=taus[0], tau_x=taus[1])

    def state(self, Ts: float) -> Array:
        """A fresh shaper state vector for sampling period ``Ts``."""
        sh = np.zeros(SHAPER_LEN)
        sh[_SH_RATE] = self.rate_F * Ts
        sh[_SH_RATE + 1] = self.rate_x * Ts
        sh[_SH_P] = math.exp(-Ts / self.tau_F)
        sh[_SH_P + 1] = math.exp(-Ts / self.tau_x)
        sh[_SH_A] = Ts / self.tau_F
        sh[_SH_A + 1] = Ts / self.tau_x
        return sh

    def to_dict(self) -> dict[str, float]:
        return {"rate_F": self.rate_F, "rate_x": self.rate_x, "tau_F": self.tau_F,
                "tau_x": self.tau_x}  # fmt: skip


def ramp_demand(d: Design, name: str, horizon: float = 3.0) -> tuple[float, float]:
    """Peak valve demand max(|u_a|, |u_b|) [V] of the linear loop per unit reference ramp.

    The continuous closed loop of :func:`pneutrack.loops.closed_loop`, sampled exactly at
    the rig's Ts, driven by the samples r_k = k Ts of a unit ramp on one reference at a
    time: (per N/s of F_ref, per m/s of x_ref). With s_i the unit-step response, the ramp
    ``r_k = Ts sum_{m=1..k} 1`` gives ``y_k = Ts sum_{i<k} s_i``.
    """
    Ts = d.rig.timing.Ts
    cl = closed_loop(d, name)
    n = int(round(horizon / Ts))
    steps = cl.step(n, Ts)  # (n, outputs, inputs)
    iu = [cl.outputs.index("u_a"), cl.outputs.index("u_b")]
    out = []
    for j in range(2):
        ramp = Ts * np.cumsum(steps[:, iu, j], axis=0)
        peak = float(np.max(np.abs(ramp[:-1]))) if n > 1 else 0.0
        if not peak > 0:
            raise DesignError(f"controller {name!r}: no valve demand for a ramp on reference {j}")
        out.append(peak)
    return out[0], out[1]
