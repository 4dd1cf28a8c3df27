"""Running the friction study (:mod:`pneutrack.report.friction_study`): fig8a with the
paper's proposed controller at each friction of the grid, in memory (no run directory:
these runs are a sweep of the plant, not the paper's experiments).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pneutrack.params import RigParams
from pneutrack.report.friction_study import BREAKAWAY_RATIOS, FRICTION_GRID, FrictionPoint
from pneutrack.reproduce.planning import RunSpec
from pneutrack.scenarios import Scenario

__all__ = ["STUDY_SCENARIO", "study_scenario", "study_frictions", "friction_point"]

STUDY_SCENARIO = "fig8a"
"""The scenario of the study: the steps whose statistics the paper reports (Fig. 8(a))."""


def study_scenario(specs: Sequence[RunSpec]) -> list[Scenario]:
    """The study's scenario as the reproduction runs it (cut to its ``--duration``), when
    the reproduction has its extras (the diagnostics of the proposed controller on fig8a)
    and the scenario has steady windows; else none."""
    if not any(s.group == "diagnostic" for s in specs):
        return []
    found = [s.scenario for s in specs if s.group == "paper" and s.row == "proposed"
             and s.scenario.name == STUDY_SCENARIO and s.scenario.steady]  # fmt: skip
    return found[:1]


def study_frictions(rig: RigParams, plant: str) -> list[tuple[float, float]]:
    """(F_c, F_s) of every point: the grid, each F_c with every breakaway ratio (F_c = 0
    once), and the rig's own friction; on the paper plant, which has no stiction, F_s = F_c."""
    ratios = BREAKAWAY_RATIOS if plant == "rig" else (1.0,)
    pts = [(0.0, 0.0)] + [(Fc, r * Fc) for r in ratios for Fc in FRICTION_GRID if Fc > 0.0]
    own = (rig.paper.F_c, rig.friction.F_s if plant == "rig" else rig.paper.F_c)
    if all(abs(a - own[0]) > 1e-9 or abs(b - own[1]) > 1e-9 for a, b in pts):
        pts.append(own)
    return pts


def friction_point(
    rig: RigParams, plant: str, F_c: float, F_s: float, seed: int, sc: Scenario
) -> FrictionPoint:
    """Worker: ``sc`` (fig8a) with the proposed controller on ``rig`` with friction
    (F_c, F_s); the controller is designed for ``rig`` as given (the study changes the plant
    only)."""
    from pneutrack.discrete import build_controller
    from pneutrack.metrics import window_mask
    from pneutrack.plant import make_plant
    from pneutrack.sim import simulate

    varied = rig.with_overrides(paper={"F_c": F_c}, friction={"F_s": F_s})
    res = simulate(make_plant(varied, plant), build_controller(rig, "proposed"),
                   sc.references(rig), seed=seed)  # fmt: skip
    m = window_mask(res.t, sc.steady)

    def std(a: np.ndarray) -> float:
        return float(np.std(a[m]))

    return FrictionPoint(
        F_c, F_s,
        std(res["x_ref"] - res["x"]), std(res["F_ref"] - res["F"]),
        std(res["x_ref"] - res["x_meas"]), std(res["F_ref"] - res["F_meas"]),
    )  # fmt: skip
