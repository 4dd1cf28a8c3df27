"""Reproduce the paper's Section 5 (Figs. 7-10) on a simulated plant: orchestration only.

:func:`reproduce` runs every scenario with every controller, in worker processes, and
writes one run directory per run plus the summary files::

    OUT/<scenario>/<controller>/   rig.toml, scenario.toml, controller.json, log.csv,
                                   manifest.json (results.save_run), metrics.json,
                                   figure.png, figure.svg
    OUT/<scenario>/overlay.png|svg every controller on the scenario
    OUT/figures/controllers.png|svg, decoupling.png|svg   frequency responses with H(s)
    OUT/metrics.json               every run's metrics, interaction, transient invariance,
                                   linear-loop figures and the claims
    OUT/summary.md, OUT/report.html

The modules, by role:

* :mod:`~pneutrack.reproduce.planning`: which runs (:func:`plan`): the paper's scenarios, the
  two single-channel halves of ``fig7a`` from which :func:`pneutrack.metrics.interaction_metrics`
  measures the interaction the simultaneous steps of Figs. 7-8 cannot separate, and two
  diagnostic variants of ``fig8a`` with the proposed controller (viscous friction only;
  anti-windup, not the paper's controller); beside the paper's three controllers, the row
  beyond the paper ``proposed-beyond`` (the proposed controller with anti-windup,
  reference shaping and friction compensation) on every scenario they run;
* :mod:`~pneutrack.reproduce.execution`: running them (:func:`execute` in worker processes,
  the figure workers, :func:`reproduce`);
* :mod:`~pneutrack.reproduce.summary`: the typed summary from the runs' records
  (:func:`summarize`), claims included;
* :mod:`~pneutrack.reproduce.rebuilding`: figures, summary and report from an existing tree
  (:func:`rebuild`), without simulating.
* :mod:`~pneutrack.reproduce.output`: which ``OUT`` a reproduction may replace, and the
  staging directory beside it that is swapped in only once the whole reproduction succeeded.

Every run uses the same noise seed, so the controllers are compared on the same sensor
noise sequence. Nothing here plots: figures come from :mod:`pneutrack.report.figures`,
imported inside the functions that draw.
"""

from __future__ import annotations

from pneutrack.reproduce.execution import (
    DEFAULT_OUT,
    Progress,
    RunOutcome,
    default_jobs,
    execute,
    prepare,
    reproduce,
)
from pneutrack.reproduce.planning import (
    DIAGNOSTIC_BASE,
    INTERACTION_BASE,
    RunSpec,
    interaction_scenarios,
    plan,
)
from pneutrack.reproduce.rebuilding import rebuild
from pneutrack.reproduce.summary import TRANSIENT_HORIZON, summarize

__all__ = [
    "DEFAULT_OUT",
    "INTERACTION_BASE",
    "DIAGNOSTIC_BASE",
    "TRANSIENT_HORIZON",
    "Progress",
    "RunSpec",
    "RunOutcome",
    "plan",
    "interaction_scenarios",
    "prepare",
    "execute",
    "reproduce",
    "rebuild",
    "summarize",
    "default_jobs",
]
