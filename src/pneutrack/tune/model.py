"""What the tuning page computes for one setting of its controls (no Bokeh here).

A :class:`Setting` is the page's controls: the controller and its options, the design gains
(K_PF, K_PX, omega_f and J's bandwidth factors, the paper's 3 and 3), the scenario, and the
rig values a user doubts most (Coulomb friction F_c, breakaway F_s, valve bandwidth, and the
mismatch of the plant's flow gains k_qa, k_qb against the ones the design assumes).
:func:`evaluate` builds the controller from the *design rig* (the nominal rig with the
setting's gains) and simulates it on the *plant rig* (the design rig with the setting's rig
values and the flow-gain mismatch), exactly as ``pneutrack simulate`` does with the same rig
file, and adds the linear view of the design with H(s): each valve's loop gain (the loop
broken at that valve, the plant input, with the other closed: 1/S_ii - 1 of the input
sensitivity S = (I + K H)^-1), the closed-loop poles, the disk margins at the plant input.

:func:`saved_rig` is the rig file the page saves: the design rig with the setting's rig
values. It holds one k_qa and one k_qb, the design's, so a flow-gain mismatch is the one
thing a saved file does not carry (the page says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pneutrack._types import Array, CArray
from pneutrack.errors import DesignError, ParameterError, SimulationDiverged
from pneutrack.metrics import RunMetrics
from pneutrack.params import RigParams
from pneutrack.robustness import Side
from pneutrack.scenarios import Scenario

__all__ = ["Setting", "Evaluation", "RANGES", "evaluate", "saved_rig", "OMEGA", "DECIMATE"]

OMEGA = np.logspace(-1, 4, 200)
"""Frequencies of the page's Bode plots [rad/s]."""
DECIMATE = 5
"""The page plots every 5th control sample (200 Hz at Ts = 1 ms)."""

RANGES: dict[str, tuple[float, float]] = {
    "K_PF": (0.001, 0.1),
    "K_PX": (20.0, 2000.0),
    "omega_f": (5.0, 400.0),
    "J_factor_F": (1.5, 10.0),
    "J_factor_x": (1.5, 10.0),
    "F_c": (0.0, 120.0),
    "F_s": (0.0, 200.0),
    "bandwidth_hz": (10.0, 400.0),
    "k_qa_ratio": (0.7, 1.3),
    "k_qb_ratio": (0.7, 1.3),
}
"""The slider ranges of the numeric controls (values typed outside them are refused)."""


@dataclass(frozen=True)
class Setting:
    """The page's controls (module docstring); :meth:`of` gives a rig's own."""

    K_PF: float
    K_PX: float
    omega_f: float
    J_factor_F: float
    J_factor_x: float
    F_c: float
    F_s: float
    bandwidth_hz: float
    k_qa_ratio: float = 1.0
    k_qb_ratio: float = 1.0
    controller: str = "proposed"
    anti_windup: bool = False
    shape_refs: bool = False
    friction_comp: bool = False
    scenario: str = "fig8a"

    @classmethod
    def of(cls, rig: RigParams, scenario: str = "fig8a") -> Setting:
        """The setting that reproduces ``rig`` as it is."""
        d, p = rig.design, rig.paper
        return cls(
            scenario=scenario, K_PF=d.K_PF, K_PX=d.K_PX, omega_f=d.omega_f,
            J_factor_F=d.J_factor_F, J_factor_x=d.J_factor_x, F_c=p.F_c, F_s=rig.friction.F_s,
            bandwidth_hz=rig.valve.bandwidth_hz,
        )  # fmt: skip

    def with_value(self, name: str, value: float) -> Setting:
        """A copy with one numeric control set; out of its range is a ParameterError."""
        if name not in RANGES:
            raise ParameterError(f"unknown control {name!r}: allowed {', '.join(RANGES)}")
        lo, hi = RANGES[name]
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ParameterError(f"{name} = {value!r}: allowed {lo:g} to {hi:g}")
        changed: dict[str, Any] = {name: float(value)}
        return replace(self, **changed)


def design_rig(rig: RigParams, s: Setting) -> RigParams:
    """The rig the controller is designed for: ``rig`` with the setting's gains."""
    gains = ("K_PF", "K_PX", "omega_f", "J_factor_F", "J_factor_x")
    return rig.with_overrides(design={k: getattr(s, k) for k in gains})


def saved_rig(rig: RigParams, s: Setting) -> RigParams:
    """The rig file the page saves (module docstring)."""
    return design_rig(rig, s).with_overrides(
        paper={"F_c": s.F_c}, friction={"F_s": s.F_s}, valve={"bandwidth_hz": s.bandwidth_hz}
    )


def plant_rig(rig: RigParams, s: Setting) -> RigParams:
    """The rig simulated: the saved rig with the plant's flow gains off by the ratios."""
    saved = saved_rig(rig, s)
    if s.k_qa_ratio == 1.0 and s.k_qb_ratio == 1.0:
        return saved
    p = saved.paper
    return saved.with_overrides(
        paper={"k_qa": p.k_qa * s.k_qa_ratio, "k_qb": p.k_qb * s.k_qb_ratio}
    )


@dataclass(frozen=True)
class Evaluation:
    """What the page shows for a setting.

    ``error`` is the one-line reason when there is nothing to plot (the design fails its
    check, the rig is not valid); ``diverged`` the reason a run stopped early (its samples
    up to then are kept). Arrays are decimated by :data:`DECIMATE`; F in N, x in m, u in V.
    """

    setting: Setting
    error: str = ""
    diverged: str = ""
    t: Array | None = None
    F_ref: Array | None = None
    x_ref: Array | None = None
    F: Array | None = None
    x: Array | None = None
    u_a: Array | None = None
    u_b: Array | None = None
    u_max: float = 5.0
    metrics: RunMetrics | None = None
    loop: CArray | None = None  # (len(OMEGA), 2): each valve's loop gain with H(s)
    poles: CArray | None = None
    margins: Side | None = None
    seconds: float = 0.0


def evaluate(rig: RigParams, s: Setting, scenario: Scenario) -> Evaluation:
    """Simulate and analyse ``s`` on ``rig`` (module docstring)."""
    import time

    from pneutrack.design import assemble, design
    from pneutrack.discrete import build_controller
    from pneutrack.metrics import run_metrics
    from pneutrack.plant import make_plant
    from pneutrack.robustness import closed_loop_poles, feedback_part, loop_margins, plant_model
    from pneutrack.robustness_curves import loop_response
    from pneutrack.sim import simulate

    t0 = time.perf_counter()
    try:
        drig = design_rig(rig, s)
        prig = plant_rig(rig, s)
        ctrl = build_controller(drig, s.controller, anti_windup=s.anti_windup,
                                shaping=s.shape_refs, friction_comp=s.friction_comp)  # fmt: skip
        plant = make_plant(prig, "rig")
    except (ParameterError, DesignError) as exc:
        return Evaluation(s, error=str(exc), seconds=time.perf_counter() - t0)
    diverged = ""
    try:
        res = simulate(plant, ctrl, scenario.references(drig), seed=0)
    except SimulationDiverged as exc:
        res, diverged = exc.partial, str(exc)
    m = run_metrics(res, steps=scenario.steps, steady=scenario.steady, scenario=scenario.name,
                    controller=s.controller, plant="rig", u_max=prig.valve.u_max)  # fmt: skip
    d = design(drig)
    P = plant_model(d, "H")
    K = feedback_part(assemble(d, s.controller), 2)
    loop = loop_response(d, s.controller, "H", OMEGA).loop  # each valve's, 1/S_ii - 1
    margins, _ = loop_margins(P, K)
    k = slice(None, None, DECIMATE)
    return Evaluation(
        s, diverged=diverged, t=res.t[k], F_ref=res["F_ref"][k], x_ref=res["x_ref"][k],
        F=res["F"][k], x=res["x"][k], u_a=res["u_a"][k], u_b=res["u_b"][k],
        u_max=prig.valve.u_max, metrics=m, loop=np.asarray(loop), poles=closed_loop_poles(P, K),
        margins=margins, seconds=time.perf_counter() - t0,
    )  # fmt: skip
