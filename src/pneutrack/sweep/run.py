"""One batch of a sweep's samples, in a worker: build each sample's rig, run every scenario
with every controller, and return one row of results per (sample, scenario, controller).

What a sample costs: the perturbed rig's plant (its equilibrium and valve calibration, a few
milliseconds, compiled), the controller (built once per worker for the nominal design and
reused; per sample with ``design = "per-sample"``), the simulation, the metrics, and the
closed-loop poles of the perturbed plant's linearization with the controller's continuous
realization (the linear robustness). Design verification (the closed-loop check of
:func:`pneutrack.discrete.build_controller`) runs once per worker for the nominal design; a
per-sample design is checked too, and a design that fails it is recorded as an error, not
run.

Statuses: ``completed`` (the run reached its end), ``diverged`` (the simulator stopped it:
a state left its physical range, the message says which), ``error`` (the sampled rig or its
design is not valid: the message is the one-line reason). The simulator has no interlocks
(the real-time loop has), so no sample ends on one here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pneutrack.errors import DesignError, ParameterError, SimulationDiverged
from pneutrack.params import RigParams
from pneutrack.sweep.spec import SweepSpec, draw, overrides

__all__ = ["METRICS", "STATUSES", "Batch", "run_batch", "TRACE_EVERY"]

STATUSES = ("completed", "diverged", "error")
TRACE_EVERY = 10
"""Decimation of the stored traces (every 10th control sample: 100 Hz at Ts = 1 ms)."""

METRICS = (
    "steady_mean_e_x", "steady_std_e_x", "steady_mean_e_f", "steady_std_e_f",
    "rms_e_x", "rms_e_f", "max_abs_e_x", "max_abs_e_f",
    "overshoot_F_pct", "overshoot_x_pct", "settling_F", "settling_x",
    "cross_e_f", "cross_e_x", "saturated_u_a", "saturated_u_b",
    "linear_stable", "linear_max_real_pole",
)  # fmt: skip
"""The metric columns of a row (SI: m, N, s; saturation as a fraction of samples; the linear
robustness: 1.0 when every closed-loop pole of the perturbed plant's linearization with the
controller lies in the left half plane, and the largest real part [1/s])."""

_NOMINAL: dict[tuple[str, str, str], object] = {}  # per worker: (rig, controller, kind) -> object


@dataclass
class Batch:
    """What a batch returns: its rows and the traces of the samples that keep one."""

    rows: list[dict[str, object]] = field(default_factory=list)
    traces: dict[str, np.ndarray] = field(default_factory=dict)


def _key(rig: RigParams) -> str:
    return repr(rig.to_dict())


def _controller(rig: RigParams, name: str, per_sample: RigParams | None):  # type: ignore[no-untyped-def]
    """The sampled controller and its continuous feedback part (for the linear poles)."""
    from pneutrack.design import design, realize
    from pneutrack.discrete import build_controller
    from pneutrack.lti import SS
    from pneutrack.robustness import feedback_part

    src = per_sample if per_sample is not None else rig
    k = (_key(src), name, "ctrl")
    if per_sample is None and k in _NOMINAL:
        return _NOMINAL[k]
    ctrl = build_controller(src, name)
    r = realize(design(src), name)
    out = (ctrl, feedback_part(SS(r.A, r.B, r.C, r.D), 2))
    if per_sample is None:
        _NOMINAL[k] = out
    return out


def _nan(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def _metrics(m: object) -> dict[str, float]:
    from pneutrack.metrics import RunMetrics

    assert isinstance(m, RunMetrics)

    def per(ch: str, attr: str) -> float:
        vals = [getattr(s, attr) for s in m.steps if s.channel == ch]
        vals = [v for v in vals if v is not None]
        return float(max(vals)) if vals else float("nan")

    return {
        "steady_mean_e_x": _nan(m.steady.e_x.mean),
        "steady_std_e_x": _nan(m.steady.e_x.std),
        "steady_mean_e_f": _nan(m.steady.e_f.mean),
        "steady_std_e_f": _nan(m.steady.e_f.std),
        "rms_e_x": _nan(m.whole.e_x.rms),
        "rms_e_f": _nan(m.whole.e_f.rms),
        "max_abs_e_x": _nan(m.whole.e_x.max_abs),
        "max_abs_e_f": _nan(m.whole.e_f.max_abs),
        "overshoot_F_pct": per("F", "overshoot_pct"),
        "overshoot_x_pct": per("x", "overshoot_pct"),
        "settling_F": per("F", "settling_time"),
        "settling_x": per("x", "settling_time"),
        "cross_e_f": _nan(m.interaction.cross_max_abs.e_f),
        "cross_e_x": _nan(m.interaction.cross_max_abs.e_x),
        "saturated_u_a": float(m.saturation.u_a),
        "saturated_u_b": float(m.saturation.u_b),
    }


def _failed(base: dict[str, object], scenario: str, controller: str, why: str) -> dict[str, object]:
    """The row of a run that could not start: its message, no metrics."""
    return {**base, "scenario": scenario, "controller": controller, "status": "error",
            "message": why, **{k: float("nan") for k in METRICS}}  # fmt: skip


def run_batch(spec: SweepSpec, rig: RigParams, indices: Sequence[int]) -> Batch:
    """Rows (and traces) of samples ``indices`` of ``spec`` on the nominal ``rig``."""
    from pneutrack.linear import linearize
    from pneutrack.lti import SS
    from pneutrack.metrics import run_metrics
    from pneutrack.plant import make_plant
    from pneutrack.robustness import closed_loop_poles
    from pneutrack.sim import simulate

    out = Batch()
    refs = {sc.name: sc.references(rig) for sc in spec.scenarios}
    for i in indices:
        values, noise_seed = draw(spec, i)
        base: dict[str, object] = {"sample": i, "noise_seed": noise_seed, **values}
        try:
            rig_i = rig.with_overrides(**overrides(values))
            plant = make_plant(rig_i, spec.plant)
            lin = linearize(plant)
            P = SS(lin.A, lin.B, lin.C, np.zeros((2, 2)))
        except (ParameterError, DesignError) as exc:
            out.rows += [_failed(base, sc.name, c, str(exc))
                         for sc in spec.scenarios for c in spec.controllers]  # fmt: skip
            continue
        for c in spec.controllers:
            try:
                ctrl, K = _controller(rig, c, rig_i if spec.design == "per-sample" else None)
            except (ParameterError, DesignError) as exc:
                out.rows += [_failed(base, sc.name, c, str(exc)) for sc in spec.scenarios]
                continue
            poles = closed_loop_poles(P, K)
            worst = float(np.max(poles.real)) if poles.size else float("-inf")
            lin_cols = {"linear_stable": float(worst < 0.0), "linear_max_real_pole": worst}
            for sc in spec.scenarios:
                try:
                    res, status, message = (
                        simulate(plant, ctrl, refs[sc.name], seed=noise_seed),
                        "completed",
                        "",
                    )
                except SimulationDiverged as exc:  # its partial log is measured like a run's
                    res, status, message = exc.partial, "diverged", str(exc)
                m = run_metrics(res, steps=sc.steps, steady=sc.steady, scenario=sc.name,
                                controller=c, plant=spec.plant,
                                u_max=rig_i.valve.u_max)  # fmt: skip
                out.rows.append({**base, "scenario": sc.name, "controller": c, "status": status,
                                 "message": message, **_metrics(m), **lin_cols})  # fmt: skip
                if i < spec.traces:
                    key = f"{i}/{sc.name}/{c}"
                    out.traces[key] = np.stack([res["x"], res["F"]])[:, ::TRACE_EVERY].copy()
    return out
