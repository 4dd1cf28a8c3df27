"""Discrete-time state-space controllers: the one object the simulator and the rig loop step.

A :class:`StateSpaceController` holds ``(A, B, C, D)`` of a sampled controller from the
input vector ``w = (F_ref - F0, x_ref - x0, F - F0, x - x0)`` to ``u = (u_a, u_b)``::

    u_k      = sat(C xc_k + D w_k)
    xc_{k+1} = A xc_k + B w_k + L (sat(u_k) - (C xc_k + D w_k))     (L = 0 without anti-windup)

The update is one compiled kernel, :func:`controller_step`, called by
:meth:`StateSpaceController.step` from Python and by the simulator's compiled loop, so what
the simulator verifies is exactly what the real-time loop runs.

Anti-windup (optional) is the observer form of Astrom and Rundqwist: the saturated
command is fed back into the controller state through a gain L that makes ``A - L C``
stable, so no controller mode (the integrators included) can wind up while the valves are
saturated; without saturation the controller is unchanged. L is the steady-state Kalman
gain of ``(A, C)`` with unit weights, which exists for any detectable realization.

References
----------
K. J. Astrom and L. Rundqwist, "Integrator windup and how to avoid it", ACC 1989.
K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Sec. 9.4.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pneutrack.errors import DesignError

__all__ = ["INPUTS", "OUTPUTS", "StateSpaceController", "controller_step", "anti_windup_gain"]

INPUTS = ("F_ref", "x_ref", "F", "x")
OUTPUTS = ("u_a", "u_b")

Array = NDArray[np.float64]


@njit(cache=True, fastmath=False)
def controller_step(
    S: Array, n: int, u_max: float, xc: Array, w: Array, u: Array, scratch: Array
) -> None:  # pragma: no cover - compiled
    """One controller sample, in place.

    ``S`` is the stacked matrix ``[[A, B, L], [C, D, 0]]`` of shape ``(n + 2, n + 4 + 2)``;
    ``xc`` (n,) is updated, ``u`` (2,) receives the saturated command.
    """
    m = u.shape[0]
    p = w.shape[0]
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += S[n + i, j] * xc[j]
        for j in range(p):
            acc += S[n + i, n + j] * w[j]
        scratch[i] = acc
        if acc > u_max:
            u[i] = u_max
        elif acc < -u_max:
            u[i] = -u_max
        else:
            u[i] = acc
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += S[i, j] * xc[j]
        for j in range(p):
            acc += S[i, n + j] * w[j]
        for j in range(m):
            acc += S[i, n + p + j] * (u[j] - scratch[j])
        scratch[m + i] = acc
    for i in range(n):
        xc[i] = scratch[m + i]


def anti_windup_gain(A: Array, C: Array) -> Array:
    """Observer gain L (n, 2) with ``A - L C`` Schur stable (steady-state Kalman gain).

    Raises
    ------
    DesignError
        ``(A, C)`` is not detectable, so no such gain exists.
    """
    from scipy.linalg import solve_discrete_are

    n = A.shape[0]
    if n == 0:
        return np.zeros((0, C.shape[0]))
    try:
        P = solve_discrete_are(A.T, C.T, np.eye(n), np.eye(C.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"anti-windup gain: (A, C) of the controller is not detectable ({exc})") from None
    L = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + np.eye(C.shape[0]))
    rho = max(abs(np.linalg.eigvals(A - L @ C)))
    if not rho < 1.0:
        raise DesignError(f"anti-windup gain leaves A - L C with spectral radius {rho:.6g} >= 1")
    return np.asarray(L, dtype=np.float64)


@dataclass
class StateSpaceController:
    """A sampled controller ``w -> u`` with saturation and optional anti-windup.

    Parameters
    ----------
    name : str
        'p', 'noninteracting' or 'proposed' (or any label).
    A, B, C, D : ndarray, shapes (n, n), (n, 4), (2, n), (2, 4)
        Discrete-time matrices on ``w = (F_ref - F0, x_ref - x0, F - F0, x - x0)`` [N, m, N, m]
        giving ``u = (u_a, u_b)`` [V].
    Ts : float
        Sampling period [s].
    u_max : float
        Command limit [V]; ``u`` is clipped to ``[-u_max, u_max]``.
    anti_windup : bool
        Feed the saturation back into the state (module docstring).
    method : str
        How the continuous design was sampled ('tustin', 'zoh', or 'static').
    """

    name: str
    A: Array
    B: Array
    C: Array
    D: Array
    Ts: float
    u_max: float
    anti_windup: bool = False
    method: str = "tustin"
    L: Array = field(init=False, repr=False)
    S: Array = field(init=False, repr=False)
    _xc: Array = field(init=False, repr=False)
    _u: Array = field(init=False, repr=False)
    _scratch: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=np.float64))
        n = int(np.asarray(self.A).shape[0]) if np.asarray(self.A).size else 0
        A = A.reshape(n, n)
        B = np.asarray(self.B, dtype=np.float64).reshape(n, 4)
        C = np.asarray(self.C, dtype=np.float64).reshape(2, n)
        D = np.asarray(self.D, dtype=np.float64).reshape(2, 4)
        for label, mat in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(mat)):
                raise DesignError(f"controller {self.name!r}: matrix {label} has non-finite entries")
        if not self.Ts > 0:
            raise DesignError(f"controller {self.name!r}: Ts = {self.Ts!r} must be > 0 s")
        if not self.u_max > 0:
            raise DesignError(f"controller {self.name!r}: u_max = {self.u_max!r} must be > 0 V")
        self.A, self.B, self.C, self.D = A, B, C, D
        self.L = anti_windup_gain(A, C) if (self.anti_windup and n) else np.zeros((n, 2))
        S = np.zeros((n + 2, n + 4 + 2))
        S[:n, :n] = A
        S[:n, n : n + 4] = B
        S[:n, n + 4 :] = self.L
        S[n:, :n] = C
        S[n:, n : n + 4] = D
        self.S = np.ascontiguousarray(S)
        self._xc = np.zeros(n)
        self._u = np.zeros(2)
        self._scratch = np.zeros(n + 2)

    @property
    def order(self) -> int:
        """Number of controller states."""
        return int(self.A.shape[0])

    @property
    def state(self) -> Array:
        """Read-only copy of the controller state."""
        s = self._xc.copy()
        s.flags.writeable = False
        return s

    def reset(self, u0: Array | None = None) -> None:
        """Zero the state, or (bumpless) set a steady state whose output is ``u0`` at w = 0.

        Raises
        ------
        DesignError
            ``u0`` is nonzero and the controller has no steady state that produces it
            (a static controller such as 'p' cannot hold an offset).
        """
        n = self.order
        self._xc[:] = 0.0
        if u0 is None:
            return
        target = np.asarray(u0, dtype=np.float64).reshape(2)
        if not np.any(target):
            return
        if n == 0:
            raise DesignError(f"controller {self.name!r} has no state and cannot hold u0 = {target.tolist()}")
        M = np.vstack([np.eye(n) - self.A, self.C])
        rhs = np.concatenate([np.zeros(n), target])
        xs, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        if not np.allclose(M @ xs, rhs, rtol=1e-9, atol=1e-9 * (1.0 + float(np.max(np.abs(target))))):
            raise DesignError(f"controller {self.name!r} has no steady state with output u0 = {target.tolist()}")
        self._xc[:] = xs

    def step(self, w: Array) -> Array:
        """Advance one sample: ``w`` (4,) deviations [N, m, N, m] -> saturated ``u`` (2,) [V].

        The returned array is reused by the next call; copy it to keep it.
        """
        controller_step(self.S, self.order, self.u_max, self._xc, w, self._u, self._scratch)
        return self._u

    def to_dict(self) -> dict[str, object]:
        """Matrices and settings as plain lists (JSON ready)."""
        return {
            "controller": self.name,
            "Ts": self.Ts,
            "method": self.method,
            "u_max": self.u_max,
            "anti_windup": self.anti_windup,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
        }
