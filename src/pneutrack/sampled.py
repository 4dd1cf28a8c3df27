"""One control sample of the plant as a controller sees it: zero-order hold, delay, RK4.

The simulator's compiled loop (:mod:`pneutrack.sim`) and the counts-level virtual rig
(:mod:`pneutrack.rig.virtual`) advance the plant through these functions, so both produce
the same numbers to round-off::

    ua           = u_da(k)             no delay
    ua, u_prev   = u_prev, u_da(k)     one sample of computation delay
    X(t_k+1)     = RK4^nsub(X(t_k), ua held)   (zero-order hold on [t_k, t_k+1))

:func:`advance` also reports whether the state left the physical range (a NaN, or a
chamber pressure outside (0, 100 bar)), so neither caller can run on silently past a
divergence. The plant bounds no pressure itself (:mod:`pneutrack.plant.kernels`): the
exact solution keeps every chamber pressure positive, so a pressure <= 0 can only come
from a diverged integration, and :func:`advance` checks the pressures after every RK4
step, so that a diverged substep cannot recover unnoticed before the end of the sample.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pneutrack._types import Array
from pneutrack.plant import plant_step

__all__ = ["STATUS_OK", "STATUS_NAN", "STATUS_PRESSURE", "STATUS_TEXT", "hold", "advance"]

STATUS_OK, STATUS_NAN, STATUS_PRESSURE = 0, 1, 2
STATUS_TEXT = {
    STATUS_NAN: "a state became NaN or infinite",
    STATUS_PRESSURE: "a chamber pressure left (0, 100 bar)",
}
P_CEILING = 1e7  # [Pa]: 100 bar, far above any supply of the apparatus


@njit(cache=True)
def hold(va: float, vb: float, delay: int, u_prev: Array, ua: Array) -> None:  # pragma: no cover
    """The command the valves see over the next sample, into ``ua`` (2,).

    ``(va, vb)`` is the D/A output of this sample [V about centre]; with ``delay == 1`` the
    valves see the previous sample's output, kept in ``u_prev`` (2,), which is updated.
    """
    if delay == 1:
        ua[0] = u_prev[0]
        ua[1] = u_prev[1]
        u_prev[0] = va
        u_prev[1] = vb
    else:
        ua[0] = va
        ua[1] = vb


@njit(cache=True)
def _status(X: Array) -> int:  # pragma: no cover - compiled
    """``STATUS_NAN`` if a state is NaN or infinite, else ``STATUS_PRESSURE`` if a chamber
    pressure is outside (0, P_CEILING], else ``STATUS_OK``."""
    for i in range(X.shape[0]):
        if not np.isfinite(X[i]):
            return STATUS_NAN
    for i in range(2, 6):
        if X[i] <= 0.0 or X[i] > P_CEILING:
            return STATUS_PRESSURE
    return STATUS_OK


@njit(cache=True)
def advance(
    kind: int, pp: Array, X: Array, mode: int, ua: Array, h: float, nsub: int, work: Array
) -> tuple[int, int]:  # pragma: no cover - compiled
    """Integrate ``nsub`` RK4 steps of ``h`` with ``ua`` held; return (friction mode, status).

    ``X`` is updated in place; ``work`` is (6, NX) workspace of :func:`pneutrack.plant.plant_step`.
    The chamber pressures are checked after every step, everything at the end of the
    sample (:func:`_status`); on a failure ``X`` is left as the failing step ended.
    """
    for _ in range(nsub):
        mode = plant_step(kind, pp, X, ua, h, mode, work)
        for i in range(2, 6):
            if X[i] <= 0.0 or X[i] > P_CEILING:
                return mode, _status(X)
    return mode, _status(X)
