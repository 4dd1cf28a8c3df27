"""Experiment plans: which builtin scenarios to run, with which controller, in which order.

:data:`IDENT_PLAN` is the plan for identifying a rig from its logs: the four
identification experiments of ``docs/identification-experiments.md``, each under the
paper's P controller (Fig. 6), which needs no model of the rig beyond its two gains and so
can run on a rig that is not yet identified. :func:`plan_scenarios` loads a plan's
scenarios, checked against a rig.
"""

from __future__ import annotations

from pneutrack._types import CONTROLLERS
from pneutrack.errors import ScenarioError
from pneutrack.params import RigParams
from pneutrack.scenarios import BUILTIN, Scenario, load_scenario

__all__ = ["IDENT_PLAN", "plan_scenarios"]

#: (builtin scenario, controller) of each identification run, in the order to run them:
#: from the least motion to the most, so that a rig that does not behave as its rig file
#: says shows it in the gentlest experiment, before anything moves far or fast.
#:
#: 1. ``ident-hold``: force steps with the position held (the pistons nearly still); the
#:    holding commands give the leakage k_p0 relative to the flow gains, the transients
#:    the flow gains k_qa and k_qb.
#: 2. ``ident-prbs``: small broadband excitation of both channels (+-150 N, +-10 mm): the
#:    flow gains and the viscous B.
#: 3. ``ident-chirp``: swept sines (+-150 N, +-15 mm) up to 4-5 Hz, where the P loop
#:    amplifies (x up to 36 mm from x0 on the virtual rig): the frequency responses.
#: 4. ``ident-ramps``: the largest and longest travel (+-30 mm at 5-50 mm/s, 31.5 s):
#:    friction against velocity (F_c, F_s, the Stribeck velocity, B).
IDENT_PLAN: tuple[tuple[str, str], ...] = (
    ("ident-hold", "p"),
    ("ident-prbs", "p"),
    ("ident-chirp", "p"),
    ("ident-ramps", "p"),
)


def plan_scenarios(
    plan: tuple[tuple[str, str], ...] = IDENT_PLAN, rig: RigParams | None = None
) -> tuple[tuple[Scenario, str], ...]:
    """Each run of ``plan`` as (scenario, controller), the scenarios checked against ``rig``.

    Parameters
    ----------
    plan : tuple of (str, str)
        (builtin scenario name, controller name) pairs; default :data:`IDENT_PLAN`.
    rig : RigParams, optional
        The rig each scenario is checked against (:meth:`Scenario.check`); default Table 1.

    Raises
    ------
    ScenarioError
        A name that is not a builtin scenario, an unknown controller, or a scenario the
        rig cannot run (outside its limits, too fast for its Ts).
    """
    r = RigParams() if rig is None else rig
    runs = []
    for name, controller in plan:
        if name not in BUILTIN:
            raise ScenarioError(f"plan: scenario {name!r}, allowed {', '.join(BUILTIN)}")
        if controller not in CONTROLLERS:
            raise ScenarioError(
                f"plan: {name!r} with controller {controller!r}, allowed {', '.join(CONTROLLERS)}"
            )
        runs.append((load_scenario(name, r), controller))
    return tuple(runs)
