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

Reference shaping (optional, ``shaping``) is :mod:`pneutrack.shaping`: the references are
shaped by :func:`~pneutrack.shaping.shape_references` before the same kernel runs.

References
----------
K. J. Astrom and L. Rundqwist, "Integrator windup and how to avoid it", ACC 1989.
K. J. Astrom and B. Wittenmark, *Computer-Controlled Systems*, 3rd ed., Sec. 9.4.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from pneutrack._types import METHODS, Array
from pneutrack.antiwindup import anti_windup_gain, feedback_subspace
from pneutrack.controller_file import ControllerFile, read_controller_file
from pneutrack.design import check_name, design, discrete_realization
from pneutrack.errors import DesignError
from pneutrack.friction import FrictionCompensation, friction_override
from pneutrack.loops import closed_loop_check
from pneutrack.params import RigParams
from pneutrack.shaping import ReferenceShaping, shape_references

__all__ = [
    "StateSpaceController",
    "controller_step",
    "anti_windup_gain",
    "feedback_subspace",
    "build_controller",
    "check_friction_comp",
    "load_controller",
]


@njit(cache=True, fastmath=False)
def controller_step(
    S: Array, n: int, u_max: float, xc: Array, w: Array, u: Array, scratch: Array
) -> None:  # pragma: no cover - compiled
    """One controller sample, in place: :func:`controller_outputs`, then saturation and
    :func:`controller_update` of the command the controller asked for.

    ``S`` is the stacked matrix ``[[A, B, L], [C, D, 0]]`` of shape ``(n + 2, n + 4 + 2)``;
    ``xc`` (n,) is updated, ``u`` (2,) receives the saturated command, ``scratch``
    (n + 2,) is workspace (on return ``scratch[:2]`` holds the unsaturated command).

    Every row is accumulated in the same order (state, then w, then the saturation
    excess), so the result is bit-identical to the row-by-row reference
    :func:`_controller_step_generic`; rows (the two outputs first, then the states) are
    computed four at a time to break the floating-point dependency chain of each dot
    product (about twice as fast inside a compiled loop, benchmarks/bench_controller.py).
    """
    controller_outputs(S, n, xc, w, scratch)
    controller_update(S, n, w.shape[0], u_max, xc, scratch[0], scratch[1], u, scratch)


@njit(cache=True, fastmath=False)
def controller_outputs(
    S: Array, n: int, xc: Array, w: Array, scratch: Array
) -> None:  # pragma: no cover - compiled
    """Pass 1 of :func:`controller_step`: ``scratch[:2] = C xc + D w`` (the unsaturated
    command) and ``scratch[2:] = A xc + B w``."""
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


@njit(cache=True, fastmath=False)
def controller_update(
    S: Array,
    n: int,
    p: int,
    u_max: float,
    xc: Array,
    c0: float,
    c1: float,
    u: Array,
    scratch: Array,
) -> None:  # pragma: no cover - compiled
    """Pass 2 of :func:`controller_step`: ``u = sat(c)``, then the state rows plus the
    anti-windup term ``L (u - v)``, v = scratch[:2] the command the controller asked for
    (c = v except under friction compensation, :mod:`pneutrack.friction`)."""
    a0 = scratch[0]
    a1 = scratch[1]
    u[0] = u_max if c0 > u_max else (-u_max if c0 < -u_max else c0)
    u[1] = u_max if c1 > u_max else (-u_max if c1 < -u_max else c1)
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


@njit(cache=True, fastmath=False)
def controller_step_fc(
    S: Array,
    n: int,
    u_max: float,
    xc: Array,
    w: Array,
    raw_x: float,
    u: Array,
    scratch: Array,
    fc: Array,
    c: Array,
) -> None:  # pragma: no cover - compiled
    """:func:`controller_step` with friction compensation between the controller's command
    and the saturation (:func:`pneutrack.friction.friction_override`); ``raw_x`` is the
    unshaped position reference deviation, ``c`` (2,) workspace."""
    controller_outputs(S, n, xc, w, scratch)
    friction_override(fc, raw_x, w, scratch[0], scratch[1], c)
    controller_update(S, n, w.shape[0], u_max, xc, c[0], c[1], u, scratch)


@njit(cache=True, fastmath=False)
def _step_packed_fc(
    S: Array, mem: Array, sh: Array, fc: Array, c: Array, w: Array
) -> None:  # pragma: no cover - compiled
    """:func:`_step_packed` with optional shaping (``sh`` non-empty), then
    :func:`controller_step_fc`."""
    raw_x = w[1]
    if sh.shape[0] > 0:
        shape_references(sh, w)
    n = S.shape[0] - 2
    controller_step_fc(S, n, mem[0], mem[3 : 3 + n], w, raw_x, mem[1:3], mem[3 + n :], fc, c)


@njit(cache=True, fastmath=False)
def _step_packed_shaped(
    S: Array, mem: Array, sh: Array, w: Array
) -> None:  # pragma: no cover - compiled
    """:func:`_step_packed` after :func:`shape_references` on ``w``."""
    shape_references(sh, w)
    n = S.shape[0] - 2
    controller_step(S, n, mem[0], mem[3 : 3 + n], w, mem[1:3], mem[3 + n :])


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
    friction : FrictionCompensation, optional
        Friction compensation (:mod:`pneutrack.friction`); None: off. Its override of the
        drive command reaches the feedback states through the anti-windup gain, which it
        therefore switches on.
    gain : ndarray (n, 2), optional
        The anti-windup gain L as given (a controller file's, :func:`load_controller`);
        None: computed from (A, B, C) as above (zeros when neither option is on).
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
    friction: FrictionCompensation | None = None
    gain: Array | None = field(default=None, repr=False)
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
        aw = self.anti_windup or self.friction is not None
        if self.gain is not None:
            self.L = np.asarray(self.gain, dtype=np.float64).reshape(n, 2)
        else:
            self.L = anti_windup_gain(A, C, B[:, 2:4]) if (aw and n) else np.zeros((n, 2))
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
        self._fc = self._fc_fresh()
        self._c = np.zeros(2)

    def _fc_fresh(self) -> Array:
        f = self.friction
        return f.state(self.Ts, self.u_max) if f is not None else np.zeros(0)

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
        if self.friction is not None:
            self._fc[:] = self._fc_fresh()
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
        if self.friction is not None:
            _step_packed_fc(self.S, self._mem, self._sh, self._fc, self._c, w)
        elif self.shaping is None:
            _step_packed(self.S, self._mem, w)
        else:
            _step_packed_shaped(self.S, self._mem, self._sh, w)
        return self._u

    @property
    def shaper_state(self) -> Array:
        """The shaper's state vector for the compiled simulator (empty when off); shared."""
        return self._sh

    @property
    def friction_state(self) -> Array:
        """Friction compensation's state vector for the compiled simulator (empty when off);
        shared. ``friction_state[pneutrack.friction.FC_MODE]`` is its mode."""
        return self._fc

    def to_dict(self) -> dict[str, object]:
        """Matrices and settings as plain lists (JSON ready)."""
        return {
            "controller": self.name,
            "Ts": self.Ts,
            "method": self.method,
            "u_max": self.u_max,
            "anti_windup": self.anti_windup,
            "shaping": self.shaping.to_dict() if self.shaping is not None else None,
            "friction_comp": self.friction.to_dict() if self.friction is not None else None,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
        }


# ----------------------------------------------------------------------------------------
# From the design to the sampled controller
# ----------------------------------------------------------------------------------------


def check_friction_comp(name: str) -> None:
    """Refuse friction compensation for a controller other than 'proposed'."""
    if name != "proposed":
        raise DesignError(
            f"friction compensation is for the proposed controller, not {name!r} "
            "(the others have no integrator that hunts)"
        )


def build_controller(
    rig: RigParams,
    name: str,
    *,
    method: str = "tustin",
    anti_windup: bool = False,
    shaping: bool | ReferenceShaping = False,
    friction_comp: bool | FrictionCompensation = False,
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
    friction_comp : bool or FrictionCompensation
        Friction compensation (:mod:`pneutrack.friction`): True derives it from the rig
        file (:meth:`FrictionCompensation.derive`); it needs a controller with states and
        switches the anti-windup gain on. An addition to the paper, off in the faithful
        reproduction.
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
    if friction_comp is not False:
        check_friction_comp(name)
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
        friction=(
            FrictionCompensation.derive(rig)
            if friction_comp is True
            else (friction_comp if isinstance(friction_comp, FrictionCompensation) else None)
        ),
    )


def load_controller(path: str | Path | ControllerFile) -> StateSpaceController:
    """The controller of a controller file (:mod:`pneutrack.controller_file`; a path, or
    the file as read), with the file's own gain L: it steps bit for bit as the controller
    the file was written from.

    Raises
    ------
    ParameterError
        The file is refused (:func:`~pneutrack.controller_file.parse_controller_file`).
    """
    f = path if isinstance(path, ControllerFile) else read_controller_file(path)
    return StateSpaceController(
        f.name, f.A, f.B, f.C, f.D, f.Ts, f.u_max, f.anti_windup, f.method, f.shaping,
        f.friction, gain=f.L,
    )  # fmt: skip
