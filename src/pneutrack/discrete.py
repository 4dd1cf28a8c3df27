"""Discrete-time state-space controllers: the one object the simulator and the rig loop step.

A :class:`StateSpaceController` holds ``(A, B, C, D)`` of a sampled controller from the
input vector ``w = (F_ref - F0, x_ref - x0, F - F0, x - x0)`` to ``u = (u_a, u_b)``::

    u_k      = sat(C xc_k + D w_k)
    xc_{k+1} = A xc_k + B w_k + L (sat(u_k) - (C xc_k + D w_k))     (L = 0 without anti-windup)

The update is one compiled kernel, :func:`controller_step`, called by
:meth:`StateSpaceController.step` from Python (through a three-argument wrapper that
keeps numba's dispatch cost low) and by the simulator's compiled loop, so what
the simulator verifies is exactly what the real-time loop runs.

Anti-windup (optional) is the observer form of Astrom and Rundqwist: the saturated
command is fed back into the controller state through a gain L, so no feedback mode (the
integrators included) can wind up while the valves are saturated; without saturation the
controller is unchanged (the kernel adds ``L (sat(u) - u) = L 0``, bit-identical).

L acts on the **feedback states only**: the states reachable from the measurement inputs
``(F, x)`` (the disturbance observer's (I - J)^-1 and the Cn stage), never the prefilter
K's, which only the references reach. With ``V`` an orthonormal basis of the
controllable subspace of ``(A, B_y)`` (A-invariant, ``A V = V A_f``) and ``W`` of its
orthogonal complement, ``L = V L_f`` gives, in the basis ``[V W]``::

    A - L C  ~  [[A_f - L_f C V,   *    ],
                 [      0,       W' A W ]]

so the eigenvalues of ``A - L C`` are those of ``A_f - L_f C_f`` (``C_f = C V``), made
stable by ``L_f`` = the steady-state Kalman gain of ``(A_f, C_f)`` with unit weights, and
those of the prefilter, which stay exactly as designed: saturation never changes the
reference path K r, only how the feedback states follow the command that was applied.
For a controller without a prefilter ('noninteracting') V spans every state and L is the
Kalman gain of ``(A, C)``.

Reference shaping (optional, ``shaping``) conditions the two references before the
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
``z = S0 + a S1 + a^2 S2 / 2``. :class:`ReferenceShaping` derives rate and tau from the
linear loop (its docstring); this is an addition to the paper, off in the reproduction.

References
----------
K. J. Astrom and L. Rundqwist, "Integrator windup and how to avoid it", ACC 1989.
K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Sec. 9.4.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from pneutrack._types import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, METHODS, Array
from pneutrack.design import Design, check_name, design, discrete_realization, realize
from pneutrack.errors import DesignError
from pneutrack.loops import closed_loop, closed_loop_check
from pneutrack.params import RigParams

__all__ = [
    "StateSpaceController",
    "controller_step",
    "anti_windup_gain",
    "feedback_subspace",
    "ReferenceShaping",
    "ramp_demand",
    "shape_references",
    "SHAPER_LEN",
    "build_controller",
    "export_design",
]


@njit(cache=True, fastmath=False)
def controller_step(
    S: Array, n: int, u_max: float, xc: Array, w: Array, u: Array, scratch: Array
) -> None:  # pragma: no cover - compiled
    """One controller sample, in place.

    ``S`` is the stacked matrix ``[[A, B, L], [C, D, 0]]`` of shape ``(n + 2, n + 4 + 2)``;
    ``xc`` (n,) is updated, ``u`` (2,) receives the saturated command, ``scratch``
    (n + 2,) is workspace (on return ``scratch[:2]`` holds the unsaturated command).

    Every row is accumulated in the same order (state, then w, then the saturation
    excess), so the result is bit-identical to the row-by-row reference
    :func:`_controller_step_generic`; rows (the two outputs first, then the states) are
    computed four at a time to break the floating-point dependency chain of each dot
    product (about twice as fast inside a compiled loop, benchmarks/bench_controller.py).
    """
    p = w.shape[0]
    # Two outputs only (u has shape (2,)): a fallback branch for other sizes costs ~30 %
    # inside compiled loops; _controller_step_generic is the general reference.
    # Pass 1: partial sums S[row, :n+p] . (xc, w) of the virtual rows
    # r = 0, 1 (outputs, S rows n, n+1) and r = 2 + i (state i, S row i), into scratch[r].
    # A short last block repeats its last row; the duplicates are discarded.
    nr = n + 2
    last = nr - 1
    r = 0
    while r < nr:
        q1 = min(r + 1, last)
        q2 = min(r + 2, last)
        q3 = min(r + 3, last)
        i0 = n + r if r < 2 else r - 2
        i1 = n + q1 if q1 < 2 else q1 - 2
        i2 = n + q2 if q2 < 2 else q2 - 2
        i3 = n + q3 if q3 < 2 else q3 - 2
        b0 = 0.0
        b1 = 0.0
        b2 = 0.0
        b3 = 0.0
        for j in range(n):
            x = xc[j]
            b0 += S[i0, j] * x
            b1 += S[i1, j] * x
            b2 += S[i2, j] * x
            b3 += S[i3, j] * x
        for j in range(p):
            x = w[j]
            c = n + j
            b0 += S[i0, c] * x
            b1 += S[i1, c] * x
            b2 += S[i2, c] * x
            b3 += S[i3, c] * x
        scratch[r] = b0
        scratch[q1] = b1
        scratch[q2] = b2
        scratch[q3] = b3
        r += 4
    # Pass 2: saturate, then add the anti-windup term L (sat(v) - v) to the state rows.
    a0 = scratch[0]
    a1 = scratch[1]
    u[0] = u_max if a0 > u_max else (-u_max if a0 < -u_max else a0)
    u[1] = u_max if a1 > u_max else (-u_max if a1 < -u_max else a1)
    d0 = u[0] - a0
    d1 = u[1] - a1
    cl = n + p
    for i in range(n):
        xc[i] = (scratch[2 + i] + S[i, cl] * d0) + S[i, cl + 1] * d1


@njit(cache=True, fastmath=False)
def _controller_step_generic(
    S: Array, n: int, u_max: float, xc: Array, w: Array, u: Array, scratch: Array
) -> None:  # pragma: no cover - compiled
    """Row-by-row reference implementation of :func:`controller_step`, any number of outputs.

    The original kernel, kept as the reference the blocked one is tested against
    (bit-identical for two outputs) and for benchmarks.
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


@njit(cache=True, fastmath=False)
def _step_packed(S: Array, mem: Array, w: Array) -> None:  # pragma: no cover - compiled
    """:func:`controller_step` on one packed buffer ``mem = [u_max, u (2), xc (n), scratch (n+2)]``.

    Three arguments instead of seven: the Python-side dispatch cost of numba grows with
    the number of arguments, and this is the path :meth:`StateSpaceController.step` takes.
    """
    n = S.shape[0] - 2
    controller_step(S, n, mem[0], mem[3 : 3 + n], w, mem[1:3], mem[3 + n :])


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


@njit(cache=True, fastmath=False)
def _step_packed_shaped(
    S: Array, mem: Array, sh: Array, w: Array
) -> None:  # pragma: no cover - compiled
    """:func:`_step_packed` after :func:`shape_references` on ``w``."""
    shape_references(sh, w)
    n = S.shape[0] - 2
    controller_step(S, n, mem[0], mem[3 : 3 + n], w, mem[1:3], mem[3 + n :])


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


def feedback_subspace(A: Array, B_y: Array, rtol: float = 1e-10) -> Array:
    """Orthonormal basis (n, r) of the controllable subspace of ``(A, B_y)``.

    Block Krylov iteration with re-orthogonalization: each new block ``A V_k`` is
    orthogonalized against the basis so far (twice, for round-off) and its directions
    with a norm below ``rtol`` of the largest kept; the iteration stops when no new
    direction appears. The subspace is A-invariant by construction.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0))
    scale = max(float(np.max(np.abs(B_y))), 1e-300)
    basis = np.zeros((n, 0))
    block = B_y / scale
    for _ in range(n):
        for _ in range(2):
            block = block - basis @ (basis.T @ block)
        if block.size == 0:
            break
        U, sv, _ = np.linalg.svd(block, full_matrices=False)
        keep = sv > rtol * max(1.0, float(sv[0]) if sv.size else 0.0)
        if not np.any(keep):
            break
        new = U[:, keep]
        basis = np.hstack([basis, new])
        if basis.shape[1] >= n:
            break
        block = A @ new
    return basis[:, :n]


def _kalman_gain(A: Array, C: Array) -> Array:
    from scipy.linalg import solve_discrete_are

    n = A.shape[0]
    try:
        P = solve_discrete_are(A.T, C.T, np.eye(n), np.eye(C.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(
            f"anti-windup gain: (A, C) of the controller is not detectable ({exc})"
        ) from None
    return np.asarray(A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + np.eye(C.shape[0])))


def anti_windup_gain(A: Array, C: Array, B_y: Array | None = None) -> Array:
    """Observer gain L (n, 2) with ``A - L C`` Schur stable, on the feedback states only.

    ``B_y`` (n, k) are the columns of B for the measured inputs; L then lies in the
    controllable subspace of ``(A, B_y)`` (module docstring). ``None``: every state (the
    steady-state Kalman gain of ``(A, C)``).

    Raises
    ------
    DesignError
        The feedback part is not detectable, or the states outside it (the prefilter)
        are not stable, so no such gain exists.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, C.shape[0]))
    if B_y is None:
        L = _kalman_gain(A, C)
    else:
        V = feedback_subspace(A, B_y)
        if V.shape[1] == 0:
            raise DesignError("anti-windup gain: no controller state is reached from (F, x)")
        L = V @ _kalman_gain(V.T @ A @ V, C @ V)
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
        Feed the saturation back into the feedback states (module docstring).
    method : str
        How the continuous design was sampled ('tustin', 'zoh', or 'static').
    shaping : ReferenceShaping, optional
        Shape the references inside the controller (module docstring); None: off.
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
    shaping: ReferenceShaping | None = None
    L: Array = field(init=False, repr=False)
    S: Array = field(init=False, repr=False)
    _xc: Array = field(init=False, repr=False)
    _u: Array = field(init=False, repr=False)
    _scratch: Array = field(init=False, repr=False)
    _mem: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        A = np.atleast_2d(np.asarray(self.A, dtype=np.float64))
        n = int(np.asarray(self.A).shape[0]) if np.asarray(self.A).size else 0
        A = A.reshape(n, n)
        B = np.asarray(self.B, dtype=np.float64).reshape(n, 4)
        C = np.asarray(self.C, dtype=np.float64).reshape(2, n)
        D = np.asarray(self.D, dtype=np.float64).reshape(2, 4)
        for label, mat in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(mat)):
                raise DesignError(
                    f"controller {self.name!r}: matrix {label} has non-finite entries"
                )
        if not self.Ts > 0:
            raise DesignError(f"controller {self.name!r}: Ts = {self.Ts!r} must be > 0 s")
        if not self.u_max > 0:
            raise DesignError(f"controller {self.name!r}: u_max = {self.u_max!r} must be > 0 V")
        self.A, self.B, self.C, self.D = A, B, C, D
        self.L = anti_windup_gain(A, C, B[:, 2:4]) if (self.anti_windup and n) else np.zeros((n, 2))
        S = np.zeros((n + 2, n + 4 + 2))
        S[:n, :n] = A
        S[:n, n : n + 4] = B
        S[:n, n + 4 :] = self.L
        S[n:, :n] = C
        S[n:, n : n + 4] = D
        self.S = np.ascontiguousarray(S)
        # One buffer [u_max, u (2), xc (n), scratch (n + 2)] for the 3-argument fast path;
        # _u, _xc, _scratch are views into it.
        self._mem = np.zeros(3 + 2 * n + 2)
        self._mem[0] = self.u_max
        self._u = self._mem[1:3]
        self._xc = self._mem[3 : 3 + n]
        self._scratch = self._mem[3 + n :]
        self._sh = self.shaping.state(self.Ts) if self.shaping is not None else np.zeros(0)

    def __setattr__(self, name: str, value: object) -> None:
        super().__setattr__(name, value)
        if name == "u_max" and "_mem" in self.__dict__:
            self._mem[0] = float(value)  # type: ignore[arg-type]  # packed copy in sync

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
        if self.shaping is not None:
            self._sh[:] = self.shaping.state(self.Ts)
        if u0 is None:
            return
        target = np.asarray(u0, dtype=np.float64).reshape(2)
        if not np.any(target):
            return
        if n == 0:
            raise DesignError(
                f"controller {self.name!r} has no state and cannot hold u0 = {target.tolist()}"
            )
        M = np.vstack([np.eye(n) - self.A, self.C])
        rhs = np.concatenate([np.zeros(n), target])
        xs, *_ = np.linalg.lstsq(M, rhs, rcond=None)
        atol = 1e-9 * (1.0 + float(np.max(np.abs(target))))
        if not np.allclose(M @ xs, rhs, rtol=1e-9, atol=atol):
            raise DesignError(
                f"controller {self.name!r} has no steady state with output u0 = {target.tolist()}"
            )
        self._xc[:] = xs

    def step(self, w: Array) -> Array:
        """Advance one sample: ``w`` (4,) deviations [N, m, N, m] -> saturated ``u`` (2,) [V].

        ``w`` must be a float64 array of shape (4,) (other types trigger a numba
        recompilation or a typing error). The returned array is reused by the next call;
        copy it to keep it.
        """
        if self.shaping is None:
            _step_packed(self.S, self._mem, w)
        else:
            _step_packed_shaped(self.S, self._mem, self._sh, w)
        return self._u

    @property
    def shaper_state(self) -> Array:
        """The shaper's state vector for the compiled simulator (empty when off); shared."""
        return self._sh

    def to_dict(self) -> dict[str, object]:
        """Matrices and settings as plain lists (JSON ready)."""
        return {
            "controller": self.name,
            "Ts": self.Ts,
            "method": self.method,
            "u_max": self.u_max,
            "anti_windup": self.anti_windup,
            "shaping": self.shaping.to_dict() if self.shaping is not None else None,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
        }


# ----------------------------------------------------------------------------------------
# From the design to the sampled controller
# ----------------------------------------------------------------------------------------


def build_controller(
    rig: RigParams,
    name: str,
    *,
    method: str = "tustin",
    anti_windup: bool = False,
    shaping: bool | ReferenceShaping = False,
    check: bool = True,
) -> StateSpaceController:
    """The sampled controller ``name`` ready to step, at ``rig.timing.Ts``.

    Parameters
    ----------
    rig : RigParams
    name : {'p', 'noninteracting', 'proposed'}
    method : {'tustin', 'zoh'}
        Tustin (bilinear, default) or zero-order hold on the controller's input.
    anti_windup : bool
        Observer-form anti-windup on the feedback states (module docstring); an addition
        to the paper, off in the faithful reproduction.
    shaping : bool or ReferenceShaping
        Reference shaping inside the controller (module docstring): True derives the
        rates and time constants from the rig (:meth:`ReferenceShaping.derive`); an
        addition to the paper, off in the faithful reproduction.
    check : bool
        Run :func:`pneutrack.loops.closed_loop_check` (default) and refuse a design that
        fails it. The check is cached per design, so it runs once per distinct rig,
        controller and method in a process.

    Returns
    -------
    StateSpaceController
        A new object with zero state and ``u_max = rig.valve.u_max``. The design, the
        realization and the sampled matrices are cached per rig; every call returns a
        fresh controller that shares no mutable state with another.

    Raises
    ------
    DesignError
        Unknown name or method; the continuous or sampled closed loop is not stable.
    """
    check_name(name)
    if method not in METHODS:
        raise DesignError(f"unknown discretization method {method!r}: allowed {', '.join(METHODS)}")
    d = design(rig)
    if check:
        closed_loop_check(d, name, method=method)
    Gd = discrete_realization(d, name, method)
    return StateSpaceController(
        name=name,
        A=Gd.A,
        B=Gd.B,
        C=Gd.C,
        D=Gd.D,
        Ts=rig.timing.Ts,
        u_max=rig.valve.u_max,
        anti_windup=anti_windup,
        method=method if Gd.n else "static",
        shaping=(
            ReferenceShaping.derive(rig, name)
            if shaping is True
            else (shaping if isinstance(shaping, ReferenceShaping) else None)
        ),
    )


def export_design(
    rig: RigParams,
    name: str,
    method: str = "tustin",
    anti_windup: bool = False,
    shaping: bool | ReferenceShaping = False,
) -> dict[str, object]:
    """The controller ``name`` as a JSON-ready dict (SI units, deviations from (F0, x0)).

    Shape::

        {"controller", "inputs": ["F_ref", "x_ref", "F", "x"], "outputs": ["u_a", "u_b"],
         "continuous": {"A", "B", "C", "D"},
         "discrete": {"Ts", "method", "A", "B", "C", "D", "u_max", "anti_windup", "L",
                      "shaping": null or {"rate_F", "rate_x", "tau_F", "tau_x"}},
         "derived": {"eta", "K_E", "beta", "alpha", "h": [h2, h1, h0], "g": [g4, ..., g0]}}

    ``anti_windup`` does not change (A, B, C, D); the saturation ``u_max`` [V] and the
    anti-windup gain ``L`` (n, 2) of ``x+ = A x + B w + L (sat(u) - u)`` (zeros when off)
    complete the discrete controller beyond the required keys.

    Raises
    ------
    DesignError
        Unknown name or method, or the design fails :func:`pneutrack.loops.closed_loop_check`.
    """
    d = design(rig)
    ctrl = build_controller(rig, name, method=method, anti_windup=anti_windup, shaping=shaping)
    r = realize(d, name)
    return {
        "controller": name,
        "inputs": list(CONTROLLER_INPUTS),
        "outputs": list(CONTROLLER_OUTPUTS),
        "continuous": {"A": r.A.tolist(), "B": r.B.tolist(), "C": r.C.tolist(), "D": r.D.tolist()},
        "discrete": {
            "Ts": ctrl.Ts,
            "method": method,
            "A": ctrl.A.tolist(),
            "B": ctrl.B.tolist(),
            "C": ctrl.C.tolist(),
            "D": ctrl.D.tolist(),
            "u_max": ctrl.u_max,
            "anti_windup": ctrl.anti_windup,
            "L": ctrl.L.tolist(),
            "shaping": ctrl.shaping.to_dict() if ctrl.shaping is not None else None,
        },
        "derived": d.derived(),
    }
