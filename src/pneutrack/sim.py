"""Fixed-step sampled closed-loop simulator (compiled with numba).

One control sample k, at t_k = k Ts::

    y_k    = measure(X(t_k))                 sensors: ideal (paper) or noisy 12-bit A/D (rig)
    w_k    = (F_ref_k - F0, x_ref_k - x0, y_k - (F0, x0))
    u_k    = controller.step(w_k)            the same kernel the real-time loop runs
    u_da   = D/A(u_k)                        ideal (paper) or 12-bit around the 5 V centre (rig)
    X(t_k+1) = RK4^substeps(X(t_k), u held)  zero-order hold on [t_k, t_k+1)
                                             (or u_{k-1} with a one-sample computation delay)

Row k of the result holds t_k, the references, the true F and x at t_k, the measurements,
the command u_k and the chamber pressures at t_k.

The sensor and D/A arithmetic lives in small compiled functions shared with
:class:`VirtualRig`, the counts-level rig used by the real-time loop, so both produce the
same numbers to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from pneutrack._types import CHANNELS, Array
from pneutrack.discrete import StateSpaceController, controller_step
from pneutrack.errors import ParameterError, SimulationDiverged
from pneutrack.params import Rig
from pneutrack.plant import NX, PAPER, Plant, force, plant_step
from pneutrack.results import SimResult

__all__ = [
    "CHANNELS",
    "SimResult",
    "simulate",
    "SensorModel",
    "VirtualRig",
    "sensor_model",
]

_C = {name: i for i, name in enumerate(CHANNELS)}

# Sensor configuration vector indices.
S_IDEAL, S_XMIN, S_XLSB, S_XTOP, S_FMIN, S_FLSB, S_FTOP, S_DMIN, S_DLSB, S_DTOP, S_DCEN = range(11)

STATUS_OK, STATUS_NAN, STATUS_PRESSURE = 0, 1, 2
_STATUS_TEXT = {
    STATUS_NAN: "a state became NaN or infinite",
    STATUS_PRESSURE: "a chamber pressure left (0, 100 bar)",
}


@njit(cache=True)
def adc_counts(value: float, vmin: float, lsb: float, top: float) -> float:  # pragma: no cover
    """A/D conversion: nearest count in [0, top]."""
    c = np.floor((value - vmin) / lsb + 0.5)
    if c < 0.0:
        c = 0.0
    elif c > top:
        c = top
    return float(c)


@njit(cache=True)
def measure(
    X: Array, pp: Array, sc: Array, nF: float, nx: float, y: Array
) -> None:  # pragma: no cover
    """Measured (F, x) into y (2,): ideal, or noise then A/D quantization."""
    F = force(X, pp)
    x = X[0]
    if sc[S_IDEAL] != 0.0:
        y[0] = F
        y[1] = x
        return
    y[0] = sc[S_FMIN] + sc[S_FLSB] * adc_counts(F + nF, sc[S_FMIN], sc[S_FLSB], sc[S_FTOP])
    y[1] = sc[S_XMIN] + sc[S_XLSB] * adc_counts(x + nx, sc[S_XMIN], sc[S_XLSB], sc[S_XTOP])


@njit(cache=True)
def dac(u: float, sc: Array) -> float:  # pragma: no cover - compiled
    """D/A conversion of a command u [V about centre]: ideal, or the nearest 12-bit level."""
    if sc[S_IDEAL] != 0.0:
        return u
    c = adc_counts(u + sc[S_DCEN], sc[S_DMIN], sc[S_DLSB], sc[S_DTOP])
    return float(sc[S_DMIN] + sc[S_DLSB] * c - sc[S_DCEN])


@njit(cache=True)
def _loop(
    kind: int,
    pp: Array,
    X: Array,
    mode: int,
    S: Array,
    n_c: int,
    u_max: float,
    xc: Array,
    refs: Array,
    noise: Array,
    op: Array,
    sc: Array,
    nsub: int,
    h: float,
    delay: int,
    u_prev: Array,
    out: Array,
) -> tuple[int, int]:  # pragma: no cover - compiled
    n = refs.shape[0]
    work = np.zeros((6, X.shape[0]))
    y = np.zeros(2)
    w = np.zeros(4)
    u = np.zeros(2)
    ua = np.zeros(2)
    scratch = np.zeros(n_c + 2)
    Ts = h * nsub
    for k in range(n):
        measure(X, pp, sc, noise[k, 0], noise[k, 1], y)
        w[0] = refs[k, 0] - op[0]
        w[1] = refs[k, 1] - op[1]
        w[2] = y[0] - op[0]
        w[3] = y[1] - op[1]
        controller_step(S, n_c, u_max, xc, w, u, scratch)
        row = out[k]
        row[0] = k * Ts
        row[1] = refs[k, 0]
        row[2] = refs[k, 1]
        row[3] = force(X, pp)
        row[4] = X[0]
        row[5] = y[0]
        row[6] = y[1]
        row[7] = u[0]
        row[8] = u[1]
        row[9] = X[2]
        row[10] = X[3]
        row[11] = X[4]
        row[12] = X[5]
        if delay == 1:
            ua[0] = u_prev[0]
            ua[1] = u_prev[1]
            u_prev[0] = dac(u[0], sc)
            u_prev[1] = dac(u[1], sc)
        else:
            ua[0] = dac(u[0], sc)
            ua[1] = dac(u[1], sc)
        for _ in range(nsub):
            mode = plant_step(kind, pp, X, ua, h, mode, work)
        for i in range(X.shape[0]):
            if not np.isfinite(X[i]):
                return k + 1, STATUS_NAN
        for i in range(2, 6):
            if X[i] <= 0.0 or X[i] > 1e7:
                return k + 1, STATUS_PRESSURE
    return n, STATUS_OK


@njit(cache=True)
def _rig_read(
    X: Array, pp: Array, sc: Array, nF: float, nx: float
) -> tuple[float, float]:  # pragma: no cover
    """A/D counts (F, x) of the rig now, with noise (nF, nx): the counts of :func:`measure`."""
    cF = adc_counts(force(X, pp) + nF, sc[S_FMIN], sc[S_FLSB], sc[S_FTOP])
    cx = adc_counts(X[0] + nx, sc[S_XMIN], sc[S_XLSB], sc[S_XTOP])
    return cF, cx


@njit(cache=True)
def _rig_advance(
    kind: int,
    pp: Array,
    X: Array,
    mode: int,
    sc: Array,
    ca: float,
    cb: float,
    delay: int,
    u_prev: Array,
    ua: Array,
    h: float,
    nsub: int,
    work: Array,
) -> int:  # pragma: no cover - compiled
    """Apply D/A counts (ca, cb) and integrate one sample; the arithmetic of ``_loop``."""
    va = sc[S_DMIN] + sc[S_DLSB] * ca - sc[S_DCEN]
    vb = sc[S_DMIN] + sc[S_DLSB] * cb - sc[S_DCEN]
    if delay == 1:
        ua[0] = u_prev[0]
        ua[1] = u_prev[1]
        u_prev[0] = va
        u_prev[1] = vb
    else:
        ua[0] = va
        ua[1] = vb
    for _ in range(nsub):
        mode = plant_step(kind, pp, X, ua, h, mode, work)
    return mode


@dataclass(frozen=True)
class SensorModel:
    """Sensors and D/A of a plant: ``ideal`` (paper plant) or the rig's 12-bit converters.

    ``vector`` is the packed form the compiled kernels read; ``noise_std`` is (F, x).
    """

    ideal: bool
    vector: Array
    noise_std: tuple[float, float]


def sensor_model(rig: Rig, ideal: bool) -> SensorModel:
    """Sensor and D/A model of ``rig`` (``ideal`` bypasses noise and quantization)."""
    s = rig.sensors
    sc = np.zeros(11)
    sc[S_IDEAL] = 1.0 if ideal else 0.0
    sc[S_XMIN], sc[S_XLSB], sc[S_XTOP] = s.x_min, s.lsb("x"), 2**s.x_bits - 1
    sc[S_FMIN], sc[S_FLSB], sc[S_FTOP] = s.F_min, s.lsb("F"), 2**s.F_bits - 1
    sc[S_DMIN], sc[S_DLSB], sc[S_DTOP] = s.da_min, s.lsb("da"), 2**s.da_bits - 1
    sc[S_DCEN] = 0.5 * (s.da_min + s.da_max)
    return SensorModel(ideal, sc, (0.0, 0.0) if ideal else (s.F_noise, s.x_noise))


def sensor_noise(model: SensorModel, n: int, seed: int) -> Array:
    """Seeded sensor noise (n, 2) [N, m]: the same sequence for simulate and VirtualRig."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n, 2))
    return np.ascontiguousarray(z * np.asarray(model.noise_std))


def simulate(
    plant: Plant,
    controller: StateSpaceController,
    references: Array,
    *,
    seed: int = 0,
    ideal_sensors: bool | None = None,
    substeps: int | None = None,
    delay_samples: int | None = None,
    reset: bool = True,
) -> SimResult:
    """Run the sampled closed loop from the plant's equilibrium.

    Parameters
    ----------
    plant : Plant
        From :func:`pneutrack.plant.make_plant`; starts at its equilibrium.
    controller : StateSpaceController
        Stepped once per sample; reset to zero state first unless ``reset`` is False.
    references : ndarray, shape (n, 2)
        Absolute (F_ref [N], x_ref [m]) at t_k = k Ts.
    seed : int
        Seed of the sensor noise (rig sensors only).
    ideal_sensors : bool, optional
        Default: ideal for the paper plant, 12-bit noisy converters for the rig.
    substeps : int, optional
        RK4 steps per sample; default ``rig.timing.substeps``.
    delay_samples : int, optional
        0 or 1; default ``rig.timing.delay_samples`` for the rig, 0 for the paper plant.

    Raises
    ------
    SimulationDiverged
        NaN or a pressure outside (0, 100 bar); ``.partial`` holds the samples so far.
    """
    rig = plant.rig
    refs = np.ascontiguousarray(np.asarray(references, dtype=np.float64))
    if refs.ndim != 2 or refs.shape[1] != 2 or refs.shape[0] < 1:
        raise ParameterError(f"references must have shape (n, 2) with n >= 1, got {refs.shape}")
    if not np.all(np.isfinite(refs)):
        raise ParameterError("references contain NaN or infinite values")
    if abs(controller.Ts - rig.timing.Ts) > 1e-12 * rig.timing.Ts:
        raise ParameterError(
            f"controller Ts = {controller.Ts} s differs from [timing] Ts = {rig.timing.Ts} s"
        )
    ideal = plant.kind == PAPER if ideal_sensors is None else ideal_sensors
    nsub = rig.timing.substeps if substeps is None else int(substeps)
    if nsub < 1:
        raise ParameterError(f"substeps = {nsub}: allowed >= 1")
    delay = (
        (rig.timing.delay_samples if plant.kind != PAPER else 0)
        if delay_samples is None
        else delay_samples
    )
    if delay not in (0, 1):
        raise ParameterError(f"delay_samples = {delay}: allowed 0 or 1")
    sm = sensor_model(rig, ideal)
    n = refs.shape[0]
    noise = sensor_noise(sm, n, seed)
    if reset:
        controller.reset()
    X = plant.equilibrium.X.copy()
    op = np.array([rig.paper.F0, rig.paper.x0])
    out = np.zeros((n, len(CHANNELS)))
    u_prev = np.array(
        [dac(plant.equilibrium.u0[0], sm.vector), dac(plant.equilibrium.u0[1], sm.vector)]
    )
    rows, status = _loop(
        plant.kind, plant.pp, X, 1, controller.S, controller.order, controller.u_max,
        controller._xc, refs, noise, op, sm.vector, nsub, rig.timing.Ts / nsub, delay, u_prev, out,
    )  # fmt: skip
    meta = {
        "plant": plant.name,
        "controller": controller.name,
        "anti_windup": controller.anti_windup,
        "seed": seed,
        "Ts": rig.timing.Ts,
        "substeps": nsub,
        "delay_samples": delay,
        "ideal_sensors": ideal,
        "status": "ok" if status == STATUS_OK else _STATUS_TEXT[status],
    }
    result = SimResult(out[:rows], meta)
    if status != STATUS_OK:
        t = (rows - 1) * rig.timing.Ts
        raise SimulationDiverged(
            f"simulation diverged at t = {t:.4f} s: {_STATUS_TEXT[status]} "
            f"(plant {plant.name!r}, controller {controller.name!r})",
            partial=result,
        )
    return result


class VirtualRig:
    """The virtual rig at the level of converter counts, stepped one sample at a time.

    ``read()`` returns the A/D counts (F, x) at the current time; ``write(counts)`` takes
    the D/A counts (u_a, u_b) for the next interval and advances the plant by Ts. The
    noise sequence and the arithmetic are those of :func:`simulate` with the same seed.

    Parameters
    ----------
    plant : Plant
    seed : int
    n_samples : int
        Length of the pre-drawn noise sequence (the rig refuses to run past it).
    """

    def __init__(self, plant: Plant, seed: int = 0, n_samples: int = 600_000) -> None:
        self.plant = plant
        self.rig = plant.rig
        self.sensors = sensor_model(plant.rig, ideal=False)
        self._noise = sensor_noise(self.sensors, n_samples, seed)
        self._work = np.zeros((6, NX))
        self._ua = np.zeros(2)
        self.reset()

    def reset(self) -> None:
        """Back to the equilibrium at t = 0, valves at their holding commands."""
        self.X = self.plant.equilibrium.X.copy()
        self.mode = 1
        self.k = 0
        sc = self.sensors.vector
        self._u_prev = np.array([dac(u, sc) for u in self.plant.equilibrium.u0])

    @property
    def t(self) -> float:
        return self.k * self.rig.timing.Ts

    def read(self) -> tuple[int, int]:
        """A/D counts (F, x) at the current sample."""
        nF, nx = self._noise[self.k]
        cF, cx = _rig_read(self.X, self.plant.pp, self.sensors.vector, nF, nx)
        return int(cF), int(cx)

    def write(self, counts: tuple[int, int]) -> None:
        """Apply D/A counts (u_a, u_b) and advance one sample (zero-order hold)."""
        if self.k + 1 >= self._noise.shape[0]:
            raise ParameterError("virtual rig: ran past its pre-drawn noise sequence (n_samples)")
        tm = self.rig.timing
        self.mode = _rig_advance(
            self.plant.kind, self.plant.pp, self.X, self.mode, self.sensors.vector,
            float(counts[0]), float(counts[1]), tm.delay_samples, self._u_prev, self._ua,
            tm.Ts / tm.substeps, tm.substeps, self._work,
        )  # fmt: skip
        self.k += 1

    def true_outputs(self) -> tuple[float, float]:
        """True (F, x) [N, m] now."""
        return float(force(self.X, self.plant.pp)), float(self.X[0])
