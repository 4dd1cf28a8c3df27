"""The sampled controller as data: every matrix and setting, JSON ready (``design --json``).

:func:`export_design` is what ``pneutrack design --json`` and ``--export`` write: the
continuous realization, the sampled controller the simulator and the real-time loop step
(:func:`pneutrack.discrete.build_controller`), its saturation, anti-windup gain and
options, and the derived coefficients of the design.
"""

from __future__ import annotations

from pneutrack._types import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from pneutrack.design import design, realize
from pneutrack.discrete import build_controller
from pneutrack.friction import FrictionCompensation
from pneutrack.params import RigParams
from pneutrack.shaping import ReferenceShaping

__all__ = ["export_design"]


def export_design(
    rig: RigParams,
    name: str,
    method: str = "tustin",
    anti_windup: bool = False,
    shaping: bool | ReferenceShaping = False,
    friction_comp: bool | FrictionCompensation = False,
) -> dict[str, object]:
    """The controller ``name`` as a JSON-ready dict (SI units, deviations from (F0, x0)).

    Shape::

        {"controller", "inputs": ["F_ref", "x_ref", "F", "x"], "outputs": ["u_a", "u_b"],
         "continuous": {"A", "B", "C", "D"},
         "discrete": {"Ts", "method", "A", "B", "C", "D", "u_max", "anti_windup", "L",
                      "shaping": null or {"rate_F", "rate_x", "tau_F", "tau_x"},
                      "friction_comp": null or the FrictionCompensation settings},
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
    ctrl = build_controller(
        rig, name, method=method, anti_windup=anti_windup, shaping=shaping,
        friction_comp=friction_comp,
    )  # fmt: skip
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
            "friction_comp": ctrl.friction.to_dict() if ctrl.friction is not None else None,
        },
        "derived": d.derived(),
    }
