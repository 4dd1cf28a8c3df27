"""The runs of a reproduction: the paper's scenarios, the interaction halves, the diagnostics.

:func:`plan` lists one :class:`RunSpec` per (scenario, controller). Besides the paper's
scenarios it adds (group ``interaction``) the two single-channel halves of
:data:`INTERACTION_BASE` — only the force steps, only the position steps
(:func:`interaction_scenarios`) — and (group ``diagnostic``) two variants of
:data:`DIAGNOSTIC_BASE` with the proposed controller that test the explanations the report
gives: the rig with viscous friction only, and the controller with anti-windup (not the
paper's controller). Derived scenarios carry ``derived_from``, which is
how the summary and the claims find them again.

The rows of a reproduction are :data:`~pneutrack.report.summary.ROWS`: the paper's three
controllers and, beyond the paper, :data:`~pneutrack.report.summary.BEYOND`
(``proposed-beyond``), the proposed controller with anti-windup, reference shaping and
friction compensation (:data:`~pneutrack.report.summary.BEYOND_VARIANT`). That row runs
every scenario the paper's controllers run (paper and interaction groups) under its own
key, so it has its own run directories and table rows and is never taken for the paper's
proposed controller.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from pneutrack.errors import ParameterError, ScenarioError
from pneutrack.params import RigParams
from pneutrack.report.summary import (
    BEYOND_VARIANT,
    ROWS,
    Group,
    Variant,
    row_base,
    row_of,
)
from pneutrack.scenarios import SCENARIOS, PaperInfo, Scenario, Step, load_scenario

__all__ = [
    "INTERACTION_BASE",
    "DIAGNOSTIC_BASE",
    "RunSpec",
    "interaction_scenarios",
    "diagnostic_scenario",
    "plan",
]

INTERACTION_BASE = "fig8a"
"""Step scenario whose single-channel halves measure the interaction."""

DIAGNOSTIC_BASE = "fig8a"
"""Step scenario of the diagnostic runs (proposed controller)."""


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run to execute.

    Attributes
    ----------
    scenario : Scenario
    controller : str
    plant : str
        'rig' or 'paper'.
    seed : int
    group : str
        'paper' (the figures' scenarios), 'interaction' or 'diagnostic'.
    viscous_only : bool
        Plant friction B v only (diagnostic).
    anti_windup : bool
        Controller with anti-windup (diagnostic, or the row beyond the paper).
    shaping : bool
        Controller with reference shaping (the row beyond the paper).
    friction_comp : bool
        Controller with friction compensation (the row beyond the paper).
    """

    scenario: Scenario
    controller: str
    plant: str
    seed: int
    group: Group = "paper"
    viscous_only: bool = False
    anti_windup: bool = False
    shaping: bool = False
    friction_comp: bool = False

    @property
    def key(self) -> str:
        """``<scenario>/<row>``: the run's directory relative to the output."""
        return f"{self.scenario.name}/{self.row}"

    @property
    def variant(self) -> Variant:
        return Variant(
            viscous_only=self.viscous_only, anti_windup=self.anti_windup, shaping=self.shaping,
            friction_comp=self.friction_comp,
        )  # fmt: skip

    @property
    def row(self) -> str:
        """The run's row (:func:`~pneutrack.report.summary.row_of`): the controller's name,
        or ``proposed-beyond`` for the row beyond the paper."""
        return row_of(self.controller, self.variant)

    @property
    def title(self) -> str:
        """``name (figure)`` (the figure that shows this run's controller), or the name when
        the scenario reproduces no figure."""
        fig = self.scenario.paper.figure_for(self.controller)
        return f"{self.scenario.name} ({fig})" if fig else self.scenario.name


def _derived(
    base: Scenario, suffix: str, description: str, steps: tuple[Step, ...] | None = None
) -> Scenario:
    return replace(
        base,
        name=f"{base.name}-{suffix}",
        description=description,
        steps=base.steps if steps is None else steps,
        paper=PaperInfo(),
        derived_from=base.name,
        source=f"derived:{base.name}",
    )


def interaction_scenarios(base: Scenario) -> tuple[Scenario, Scenario]:
    """The force-only and position-only halves of a step scenario (module docstring).

    Raises
    ------
    ScenarioError
        ``base`` has sines, or lacks steps on either channel.
    """
    if base.sines:
        raise ScenarioError(f"scenario {base.name!r}: interaction runs need a steps-only scenario")
    halves = []
    for ch, other in (("F", "x"), ("x", "F")):
        steps = tuple(s for s in base.steps if s.channel == ch)
        if not steps:
            raise ScenarioError(f"scenario {base.name!r} has no {ch} step for an interaction run")
        desc = f"{base.description}: only the {ch}_ref steps, {other}_ref held (interaction run)"
        halves.append(_derived(base, f"{ch}-only", desc, steps=steps))
    return halves[0], halves[1]


def diagnostic_scenario(base: Scenario, suffix: str, what: str) -> Scenario:
    """``base`` under another name for a diagnostic run (the references are the same)."""
    return _derived(base, suffix, f"{base.description}; diagnostic: {what}")


def plan(
    rig: RigParams,
    *,
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    plant: str = "rig",
    seed: int = 0,
    duration: float | None = None,
    extras: bool = True,
) -> list[RunSpec]:
    """The runs of a reproduction.

    Parameters
    ----------
    rig : RigParams
    scenarios : sequence of str, optional
        Builtin names or TOML paths; default every builtin (:data:`~pneutrack.scenarios.SCENARIOS`).
    controllers : sequence of str, optional
        Rows of :data:`~pneutrack.report.summary.ROWS`: the paper's controllers and
        ``proposed-beyond`` (beyond the paper); default all of them.
    plant : {'rig', 'paper'}
    seed : int
    duration : float, optional
        Override every scenario's duration [s] (steady windows clipped; for quick runs).
    extras : bool
        Add the interaction runs (when :data:`INTERACTION_BASE` is in the set) and the
        diagnostics (when :data:`DIAGNOSTIC_BASE` is in the set and 'proposed' among the
        controllers). The interaction runs have every row of ``controllers``.

    Raises
    ------
    ScenarioError, ParameterError
        Unknown scenario, controller or plant; a controller given twice; two scenarios
        with one name; a scenario the rig cannot run (as cut to ``duration``).
    """
    if plant not in ("rig", "paper"):
        raise ParameterError(f"plant {plant!r}: allowed rig, paper")
    names = list(SCENARIOS if scenarios is None else scenarios)
    ctrls = list(ROWS if controllers is None else controllers)
    for i, c in enumerate(ctrls):
        if c not in ROWS:
            raise ParameterError(f"unknown controller {c!r}: allowed {', '.join(ROWS)}")
        if c in ctrls[:i]:  # its runs would share their run directories and be counted twice
            raise ParameterError(f"controller {c!r} is given twice: give each once")
    if not names or not ctrls:
        raise ParameterError("nothing to run: give at least one scenario and one controller")
    loaded: list[Scenario] = []
    for n in names:
        sc = load_scenario(n)
        if any(s.source == sc.source for s in loaded):
            continue  # fig7a and fig8a name one scenario: run it once
        sc = sc.with_duration(duration) if duration is not None else sc
        sc.check(rig)  # as cut: its length and its references, before any run starts
        _refuse_same_references(sc, loaded)
        loaded.append(sc)
    specs = [_row(sc, c, plant, seed, "paper") for sc in loaded for c in ctrls]
    by_name = {sc.name: sc for sc in loaded}
    if extras and INTERACTION_BASE in by_name:
        for half in interaction_scenarios(by_name[INTERACTION_BASE]):
            specs += [_row(half, c, plant, seed, "interaction") for c in ctrls]
    if extras and DIAGNOSTIC_BASE in by_name and "proposed" in ctrls:
        base = by_name[DIAGNOSTIC_BASE]
        for suffix, viscous, aw, what in (
            ("viscous-friction", True, False, "plant with viscous friction only"),
            ("anti-windup", False, True, "proposed controller with anti-windup"),
        ):
            sc = diagnostic_scenario(base, suffix, what)
            specs.append(RunSpec(sc, "proposed", plant, seed, "diagnostic", viscous, aw))
    _refuse_shared_names(specs)
    return specs


def _row(sc: Scenario, row: str, plant: str, seed: int, group: Group) -> RunSpec:
    """The run of ``row`` (a paper controller, or the row beyond the paper) on ``sc``."""
    base = row_base(row)
    if base == row:
        return RunSpec(sc, row, plant, seed, group)
    v = BEYOND_VARIANT
    spec = RunSpec(
        sc, base, plant, seed, group, v.viscous_only, v.anti_windup, v.shaping, v.friction_comp
    )
    assert spec.row == row
    return spec


def _refuse_same_references(sc: Scenario, loaded: Sequence[Scenario]) -> None:
    """Two scenarios with the same references would be the same experiment run twice (a
    reproduction runs each once, whatever figures show it): refuse the second."""

    def key(s: Scenario) -> tuple[object, ...]:
        return (s.duration, sorted(s.components, key=repr), s.steady)

    for other in loaded:
        if other.name != sc.name and key(other) == key(sc):  # one name: refused as such below
            raise ScenarioError(
                f"scenario {sc.name!r} ({sc.source}) has the references, duration and steady "
                f"windows of {other.name!r} ({other.source}): give one of them (each experiment "
                "runs once; its [paper] also lists the figures that show it)"
            )


def _refuse_shared_names(specs: Sequence[RunSpec]) -> None:
    """Two scenarios with one name would write into one run directory: refuse them."""
    seen: dict[str, Scenario] = {}
    for spec in specs:
        sc = spec.scenario
        first = seen.setdefault(sc.name, sc)
        if first is not sc:
            raise ScenarioError(
                f"scenario name {sc.name!r} is given twice ({first.source} and {sc.source}): "
                "each scenario of a reproduction needs its own name (its run directory)"
            )
