"""The measured log of a rig: what a lab records, in SI units, read-only."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from pneutrack._types import Array
from pneutrack.errors import ParameterError

__all__ = ["MeasuredLog"]


def _frozen(name: str, value: object, shape: tuple[int, ...]) -> Array:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ParameterError(f"MeasuredLog.{name} has shape {a.shape}: must be {shape}")
    if a.flags.writeable:
        a = a.copy()
        a.flags.writeable = False
    return a


@dataclass(frozen=True, kw_only=True, eq=False)
class MeasuredLog:
    """Samples of what a rig's lab measures, uniformly sampled, SI units.

    Only measured quantities: never a simulator's true states (a pneutrack log's ``F``
    and ``x`` columns), so that what is fitted to a simulated run could be fitted to a
    real one.

    Attributes
    ----------
    source : str
        Where the samples came from (the file read).
    t : ndarray, shape (n,)
        Sample times [s], increasing, uniformly spaced by ``Ts``.
    u_a, u_b : ndarray, shape (n,)
        Valve commands about the valve centre [V].
    x : ndarray, shape (n,)
        Measured position [m] (a pneutrack log's ``x_meas``).
    F : ndarray, shape (n,)
        Measured force [N] (a pneutrack log's ``F_meas``).
    P : ndarray, shape (n, 4), or None
        Absolute chamber pressures (P_a1, P_a2, P_b1, P_b2) [Pa]; None when not read.
    F_ref, x_ref : ndarray, shape (n,), or None
        References [N], [m], for overlays; None when the file has none.
    Ts : float
        Sampling period [s]: ``(t[-1] - t[0]) / (n - 1)`` for a log read from a file.
    warnings : tuple of str
        What the reader left out or doubts, one line each (pressures treated as absent,
        a cut-short last line dropped, the pressures of a simulated run).

    Every array is float64 and read-only (an array passed in that is writeable is copied).

    Raises
    ------
    ParameterError
        Arrays of different lengths, ``P`` not (n, 4), no sample, or ``Ts`` not finite
        and positive.
    """

    source: str
    t: Array
    u_a: Array
    u_b: Array
    x: Array
    F: Array
    P: Array | None = None
    F_ref: Array | None = None
    x_ref: Array | None = None
    Ts: float
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = int(np.shape(self.t)[0]) if np.ndim(self.t) == 1 else -1
        if n < 1:
            raise ParameterError(
                f"MeasuredLog.t has shape {np.shape(self.t)}: must be (n,), n >= 1"
            )
        for name in ("t", "u_a", "u_b", "x", "F", "F_ref", "x_ref"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _frozen(name, v, (n,)))
        if self.P is not None:
            object.__setattr__(self, "P", _frozen("P", self.P, (n, 4)))
        if not (math.isfinite(self.Ts) and self.Ts > 0.0):
            raise ParameterError(f"MeasuredLog.Ts = {self.Ts!r}: must be finite and > 0 s")
        object.__setattr__(self, "Ts", float(self.Ts))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first sample to the last [s] (``(n - 1) Ts`` for a uniform log)."""
        return float(self.t[-1] - self.t[0])

    def segment(self, t0: float, t1: float) -> MeasuredLog:
        """The samples with ``t0 <= t < t1`` [s], as a log of its own (views, no copy).

        A sample time within ``1e-6 Ts`` of a bound counts as on it, so that ``t0`` and
        ``t1`` written as multiples of ``Ts`` select the samples they name despite the
        round-off of the logged times; adjacent segments share no sample.

        Raises
        ------
        ParameterError
            ``t0 >= t1``, or no sample in ``[t0, t1)``.
        """
        if not t0 < t1:
            raise ParameterError(f"segment [{t0:g}, {t1:g}) s: t0 must be < t1")
        eps = 1e-6 * self.Ts
        i0 = int(np.searchsorted(self.t, t0 - eps, side="left"))
        i1 = int(np.searchsorted(self.t, t1 - eps, side="left"))
        if i1 <= i0:
            raise ParameterError(
                f"segment [{t0:g}, {t1:g}) s holds no sample: {self.source} spans "
                f"[{self.t[0]:g}, {self.t[-1]:g}] s"
            )
        s = slice(i0, i1)

        def cut(a: Array | None) -> Array | None:
            return None if a is None else a[s]

        return replace(
            self,
            t=self.t[s],
            u_a=self.u_a[s],
            u_b=self.u_b[s],
            x=self.x[s],
            F=self.F[s],
            P=cut(self.P),
            F_ref=cut(self.F_ref),
            x_ref=cut(self.x_ref),
        )
