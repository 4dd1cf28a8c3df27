"""The sampled controller as data: the controller file (``design --export``, run directories).

:func:`controller_document` is the one writer of the controller file
(:mod:`pneutrack.controller_file`, ``docs/controller-file.md``): the continuous
realization, the sampled controller the simulator and the real-time loop step
(:func:`pneutrack.discrete.build_controller`), its saturation, anti-windup gain and
options, the operating point, the valve centre, the converters' scaling, the derived
coefficients of the design and the provenance. :func:`export_design` builds the
controller first; ``pneutrack design --json`` prints the same document with the
design's robustness added.
"""

from __future__ import annotations

import dataclasses
import functools
import time

from pneutrack import __version__
from pneutrack._types import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, JSON, PLANTS, JsonDict
from pneutrack.controller_file import SCHEMA, UNITS, rig_sha256
from pneutrack.design import design, realize
from pneutrack.discrete import StateSpaceController, build_controller
from pneutrack.errors import PneutrackError
from pneutrack.friction import FrictionCompensation
from pneutrack.params import RigParams
from pneutrack.sensors import Calibration
from pneutrack.shaping import ReferenceShaping

__all__ = ["controller_document", "export_design"]


@functools.lru_cache(maxsize=16)
def _hold_commands(rig: RigParams) -> tuple[tuple[float, ...] | None, ...]:
    """Each plant's holding commands, once per rig: a reproduction writes the controller
    file of every run, and building both plants for each (the virtual rig calibrated
    anew) was 68 plants for 34 runs."""
    from pneutrack.plant import make_plant

    out: list[tuple[float, ...] | None] = []
    for name in PLANTS:
        try:
            out.append(tuple(float(v) for v in make_plant(rig, name).equilibrium.u0))
        except PneutrackError:
            out.append(None)
    return tuple(out)


def _u_hold(rig: RigParams) -> dict[str, JSON]:
    """The valve commands [V about the centre] that hold the operating point, per plant
    (the plants' equilibria; None where a plant cannot be built for this rig)."""
    return {
        name: None if u is None else list(u)
        for name, u in zip(PLANTS, _hold_commands(rig), strict=True)
    }


def controller_document(ctrl: StateSpaceController, rig: RigParams) -> JsonDict:
    """The controller file of ``ctrl``, built from ``rig`` (schema :data:`SCHEMA`).

    Shape (``docs/controller-file.md`` says what every key means)::

        {"schema", "controller", "inputs", "outputs", "units",
         "operating_point": {"F0", "x0", "u_hold": {"paper", "rig"}},
         "continuous": {"A", "B", "C", "D"},
         "discrete": {"Ts", "method", "A", "B", "C", "D", "u_max", "anti_windup", "L",
                      "shaping": null or {"rate_F", "rate_x", "tau_F", "tau_x"},
                      "friction_comp": null or the FrictionCompensation settings},
         "converters": the fields of pneutrack.sensors.Calibration (A/D, D/A, centre),
         "derived": {"eta", "K_E", "beta", "alpha", "h": [h2, h1, h0], "g": [g4, ..., g0]},
         "provenance": {"pneutrack_version", "rig_sha256", "created_utc"}}

    Raises
    ------
    DesignError
        ``ctrl.name`` has no realization in the design of ``rig``.
    """
    d = design(rig)
    r = realize(d, ctrl.name)
    return {
        "schema": SCHEMA,
        "controller": ctrl.name,
        "inputs": list(CONTROLLER_INPUTS),
        "outputs": list(CONTROLLER_OUTPUTS),
        "units": dict(UNITS),
        "operating_point": {"F0": rig.paper.F0, "x0": rig.paper.x0, "u_hold": _u_hold(rig)},
        "continuous": {"A": r.A.tolist(), "B": r.B.tolist(), "C": r.C.tolist(), "D": r.D.tolist()},
        "discrete": {
            "Ts": ctrl.Ts,
            "method": ctrl.method,
            "A": ctrl.A.tolist(),
            "B": ctrl.B.tolist(),
            "C": ctrl.C.tolist(),
            "D": ctrl.D.tolist(),
            "u_max": ctrl.u_max,
            "anti_windup": ctrl.anti_windup,
            "L": ctrl.L.tolist(),
            "shaping": ctrl.shaping.to_dict() if ctrl.shaping is not None else None,
            "friction_comp": ctrl.friction.to_dict() if ctrl.friction is not None else None,
        },
        "converters": dataclasses.asdict(Calibration.from_rig(rig)),
        "derived": d.derived(),
        "provenance": {
            "pneutrack_version": __version__,
            "rig_sha256": rig_sha256(rig),
            "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        },
    }


def export_design(
    rig: RigParams,
    name: str,
    method: str = "tustin",
    anti_windup: bool = False,
    shaping: bool | ReferenceShaping = False,
    friction_comp: bool | FrictionCompensation = False,
) -> JsonDict:
    """The controller file of the controller ``name`` of ``rig`` (:func:`controller_document`).

    ``anti_windup`` does not change (A, B, C, D); the saturation ``u_max`` [V] and the
    anti-windup gain ``L`` (n, 2) of ``x+ = A x + B w + L (sat(u) - u)`` (zeros when off)
    complete the discrete controller beyond the required keys.

    Raises
    ------
    DesignError
        Unknown name or method, or the design fails :func:`pneutrack.loops.closed_loop_check`.
    """
    ctrl = build_controller(
        rig, name, method=method, anti_windup=anti_windup, shaping=shaping,
        friction_comp=friction_comp,
    )  # fmt: skip
    return controller_document(ctrl, rig)
