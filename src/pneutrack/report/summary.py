"""The reproduction's summary as frozen records: what claims, Markdown and HTML read.

:class:`ReproduceSummary` is what :func:`pneutrack.reproduce.summarize` builds and what
``OUT/metrics.json`` holds (:meth:`ReproduceSummary.to_dict`)::

    {"runs": [RunRecord, ...], "interaction": {controller: InteractionRecord},
     "transient_invariance": {controller: Invariance}, "linear": {controller: LinearSummary},
     "u_max", "lsb": {"x", "F"}, "friction": {"F_c", "F_s", "B"}, "claims": [Claim, ...]}

A :class:`RunRecord` is one run's :class:`~pneutrack.metrics.RunMetrics` with the scenario it
ran (its ``[paper]`` metadata is what the claims select runs by) and how the reproduction
made it (group, variant); its ``to_dict`` is the run directory's ``metrics.json``. The JSON
carries the scenario's name, figure and controllers only, so :meth:`RunRecord.from_dict`
takes the scenario (from the run directory's ``scenario.toml``) beside the JSON.

:class:`Catalogue` is the set of scenarios the claims know: those of the runs, then the
builtin ones (so a claim whose runs are missing can say which it needs).

References
----------
Paper, Section 5, Figs. 7-10.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from pneutrack._types import CONTROLLERS, JSON
from pneutrack.codec import Record, as_object, decode, to_json
from pneutrack.errors import ParameterError
from pneutrack.lti import LinearErrors, LinearSummary
from pneutrack.metrics import InteractionMetrics, RunMetrics
from pneutrack.paperinfo import figure_number
from pneutrack.params import RigParams
from pneutrack.report.friction_study import FrictionPoint
from pneutrack.scenarios import ALIASES, SCENARIOS, Scenario, load_scenario

__all__ = [
    "Verdict",
    "VERDICTS",
    "Group",
    "Variant",
    "RunRecord",
    "InteractionRecord",
    "Invariance",
    "RigFigures",
    "Claim",
    "ReproduceSummary",
    "Catalogue",
    "scenario_order",
    "controller_order",
    "names_text",
    "BEYOND",
    "BEYOND_LABEL",
    "BEYOND_VARIANT",
    "ROWS",
    "row_label",
    "row_of",
    "row_base",
    "is_beyond",
]

Verdict = Literal["agrees", "partly", "disagrees", "indeterminate", "not assessed"]
VERDICTS: tuple[Verdict, ...] = ("agrees", "partly", "disagrees", "indeterminate", "not assessed")

Group = Literal["paper", "interaction", "diagnostic"]
"""How a reproduction made a run: a paper scenario, an interaction half, a diagnostic."""


_ORDER = (*ALIASES, *SCENARIOS)  # fig7a/b: the Fig. 7 scenarios of earlier trees


def scenario_order(name: str) -> tuple[int, str]:
    """Builtins in the paper's order, then derived and user scenarios by name."""
    return (_ORDER.index(name), "") if name in _ORDER else (len(_ORDER), name)


BEYOND = "proposed-beyond"
"""Key of the row beyond the paper (run directories, ``metrics.json``, ``--controllers``):
the proposed controller with anti-windup, reference shaping and friction compensation."""

BEYOND_LABEL = "proposed + anti-windup + shaping + friction comp. (beyond the paper)"
"""What every table, figure and report calls the :data:`BEYOND` row."""

ROWS: tuple[str, ...] = (*CONTROLLERS, BEYOND)
"""The rows of a reproduction: the paper's controllers, then the row beyond the paper."""


def controller_order(name: str) -> int:
    """Rows in the order of :data:`ROWS` (the paper's controllers first), others last."""
    return ROWS.index(name) if name in ROWS else len(ROWS)


#: The option suffixes of a row named by :func:`row_of` and what a reader calls them.
_OPTION_WORDS = {"aw": "anti-windup", "shape": "shaping", "fc": "friction comp."}


def is_beyond(name: str) -> bool:
    """The row is not one of the paper's controllers (:data:`BEYOND`, or an option row)."""
    return name != row_base(name)


def row_label(name: str) -> str:
    """The row as a reader sees it: a paper controller's own name, :data:`BEYOND_LABEL`, or
    for another option row (an earlier release's) its options, e.g. 'proposed +
    anti-windup + shaping (beyond the paper)'."""
    if name == BEYOND:
        return BEYOND_LABEL
    base, *opts = name.split("-")
    if opts and all(o in _OPTION_WORDS for o in opts):
        return " + ".join([base, *(_OPTION_WORDS[o] for o in opts)]) + " (beyond the paper)"
    return name


def row_base(name: str) -> str:
    """The paper's controller a row is built on: 'proposed' for :data:`BEYOND` and every
    option row (``proposed-aw-shape``), else the name itself."""
    if name == BEYOND:
        return "proposed"
    base, *opts = name.split("-")
    return base if opts and all(o in _OPTION_WORDS for o in opts) else name


@dataclass(frozen=True)
class Variant(Record):
    """Changes of a run from the paper's set-up (diagnostics, and the row beyond the paper).

    Attributes
    ----------
    viscous_only : bool
        The plant's friction is viscous only (no Coulomb friction, no stiction).
    anti_windup : bool
        The controller has anti-windup (not the paper's controller).
    shaping : bool
        The controller shapes its references (not the paper's controller).
    friction_comp : bool
        The controller has friction compensation (not the paper's controller).
    """

    viscous_only: bool = False
    anti_windup: bool = False
    shaping: bool = False
    friction_comp: bool = False

    def to_dict(self) -> dict[str, JSON]:
        """The fields; ``shaping`` and ``friction_comp`` only when on, so the paper's runs
        write the JSON they wrote before the options existed (a missing key reads as off)."""
        d = super().to_dict()
        for key in ("shaping", "friction_comp"):
            if not d[key]:
                del d[key]
        return d


BEYOND_VARIANT = Variant(anti_windup=True, shaping=True, friction_comp=True)
"""The controller options of the :data:`BEYOND` row (on the proposed controller)."""


def row_of(controller: str, variant: Variant) -> str:
    """The row of a run of ``controller`` with ``variant``: :data:`BEYOND` for the proposed
    controller with :data:`BEYOND_VARIANT`, else the controller's name (a diagnostic run
    with anti-windup alone stays 'proposed', as it always was). Another combination with
    shaping or friction compensation (an earlier release's row beyond the paper) is named
    by its options, ``proposed-aw-shape``, so it never passes for the paper's controller
    or for this release's row."""
    if controller == "proposed" and variant == BEYOND_VARIANT:
        return BEYOND
    if variant.shaping or variant.friction_comp:
        opts = [n for n, on in (("aw", variant.anti_windup), ("shape", variant.shaping),
                                ("fc", variant.friction_comp)) if on]  # fmt: skip
        return "-".join([controller, *opts])
    return controller


@dataclass(frozen=True)
class RunRecord:
    """One run of a reproduction: its metrics, its scenario, how it was made.

    Attributes
    ----------
    metrics : RunMetrics
    scenario : Scenario
        The scenario as run (``metrics.scenario`` is its name).
    group : {'paper', 'interaction', 'diagnostic'}
    variant : Variant
    """

    metrics: RunMetrics
    scenario: Scenario
    group: Group = "paper"
    variant: Variant = Variant()

    def __post_init__(self) -> None:
        if self.metrics.scenario != self.scenario.name:
            raise ParameterError(
                f"run {self.metrics.key}: metrics of scenario {self.metrics.scenario!r} "
                f"with scenario {self.scenario.name!r}"
            )

    @property
    def name(self) -> str:
        """The scenario's name."""
        return self.scenario.name

    @property
    def controller(self) -> str:
        return self.metrics.controller

    @property
    def key(self) -> str:
        """``<scenario>/<controller>``, the run's directory in the output tree."""
        return self.metrics.key

    @property
    def ok(self) -> bool:
        """The run went to its end; a run that did not (diverged) feeds no claim."""
        return self.metrics.ok

    @property
    def status(self) -> str:
        return self.metrics.status

    @property
    def title(self) -> str:
        """``name (figure)``, the figure that shows this run's controller on the scenario's
        references (else every figure that shows them), or the name alone."""
        fig = self.scenario.paper.figure_for(self.controller)
        return f"{self.name} ({fig})" if fig else self.name

    def to_dict(self) -> dict[str, JSON]:
        """The run's ``metrics.json``: the metrics, then group, variant, figure, controllers."""
        return {
            **self.metrics.to_dict(),
            "group": self.group,
            "variant": self.variant.to_dict(),
            "paper_figure": self.scenario.paper.figure_for(self.controller),
            "paper_controllers": list(self.scenario.paper.all_controllers),
        }

    @classmethod
    def from_dict(cls, data: object, scenario: Scenario, where: str = "") -> RunRecord:
        """The record from a run's ``metrics.json`` and the scenario it ran.

        Raises
        ------
        ParameterError
            A key is missing or mistyped, or the JSON is of another scenario.
        """
        where = where or f"run {scenario.name}"
        obj = as_object(data, where)
        group = obj.get("group", "paper")
        if group not in ("paper", "interaction", "diagnostic"):
            raise ParameterError(
                f"{where}.group = {group!r}: allowed 'paper', 'interaction', 'diagnostic'"
            )
        return cls(
            RunMetrics.from_dict(obj, where),
            scenario,
            group,
            Variant.from_dict(obj.get("variant", {}), f"{where}.variant"),
        )


@dataclass(frozen=True)
class InteractionRecord:
    """Interaction of one controller and the two single-channel runs it was measured on.

    Attributes
    ----------
    metrics : InteractionMetrics
    runs : ((str, str), (str, str))
        ``(scenario, controller)`` of the force-only and the position-only run.
    """

    metrics: InteractionMetrics
    runs: tuple[tuple[str, str], tuple[str, str]]

    def to_dict(self) -> dict[str, JSON]:
        """The metrics, then ``runs`` as ``"<scenario>/<controller>"`` keys."""
        return {**self.metrics.to_dict(), "runs": [f"{s}/{c}" for s, c in self.runs]}

    @classmethod
    def from_dict(cls, data: object, where: str = "interaction") -> InteractionRecord:
        obj = as_object(data, where)
        runs = obj.get("runs")
        if not (isinstance(runs, list) and len(runs) == 2 and all(
            isinstance(r, str) and "/" in r for r in runs
        )):  # fmt: skip
            raise ParameterError(
                f"{where}.runs = {runs!r}: expected two '<scenario>/<controller>' keys"
            )
        f, x = (tuple(r.rsplit("/", 1)) for r in runs)
        return cls(InteractionMetrics.from_dict(obj, where), ((f[0], f[1]), (x[0], x[1])))


@dataclass(frozen=True)
class Invariance(Record):
    """Transient invariance of one controller (:func:`pneutrack.metrics.response_spread`).

    Attributes
    ----------
    scenarios : tuple of str
        The step scenarios compared.
    horizon : float
        Seconds of each step response compared [s].
    F, x : float or None
        Largest difference of the normalized force / position responses [fraction of the
        step]; None with fewer than two steps.
    """

    scenarios: tuple[str, ...]
    horizon: float
    F: float | None
    x: float | None


@dataclass(frozen=True)
class RigFigures:
    """The rig's figures the claims quote (valve limit, A/D counts, friction), SI.

    Attributes
    ----------
    u_max : float
        Valve command limit [V].
    lsb_x, lsb_F : float
        One A/D count of the position [m] and force [N] sensors.
    F_c, F_s, B : float
        Coulomb friction [N], breakaway (stiction) force [N], viscous coefficient [N s/m].
    """

    u_max: float
    lsb_x: float
    lsb_F: float
    F_c: float
    F_s: float
    B: float

    @classmethod
    def of(cls, rig: RigParams) -> RigFigures:
        return cls(
            u_max=rig.valve.u_max,
            lsb_x=rig.sensors.lsb("x"),
            lsb_F=rig.sensors.lsb("F"),
            F_c=rig.paper.F_c,
            F_s=rig.friction.F_s,
            B=rig.paper.B,
        )

    def to_dict(self) -> dict[str, JSON]:
        """``{"u_max", "lsb": {"x", "F"}, "friction": {"F_c", "F_s", "B"}}``."""
        return {
            "u_max": self.u_max,
            "lsb": {"x": self.lsb_x, "F": self.lsb_F},
            "friction": {"F_c": self.F_c, "F_s": self.F_s, "B": self.B},
        }

    @classmethod
    def from_dict(cls, data: object, where: str = "summary") -> RigFigures:
        """From the summary's ``u_max``, ``lsb`` and ``friction`` keys."""
        s = decode(_RigShape, data, where)
        return cls(s.u_max, s.lsb.x, s.lsb.F, s.friction.F_c, s.friction.F_s, s.friction.B)


@dataclass(frozen=True)
class _Lsb(Record):
    x: float
    F: float


@dataclass(frozen=True)
class _Friction(Record):
    F_c: float
    F_s: float
    B: float


@dataclass(frozen=True)
class _RigShape(Record):
    u_max: float
    lsb: _Lsb
    friction: _Friction


@dataclass(frozen=True)
class Claim(Record):
    """One of the paper's claims judged from the metrics (:mod:`pneutrack.report.claims`).

    Attributes
    ----------
    id : str
        Stable identifier, e.g. 'fig8-std-e_x'.
    figure : str
        The paper's figure(s) the claim is about.
    claim : str
        The paper's statement.
    measure : str
        How it is measured here.
    paper : str
        The paper's number, when it gives one.
    values : tuple of (label, text)
        The values that decide the verdict, formatted (mm and N).
    verdict : Verdict
    explanation : str
        Where the simulation disagrees (or a run diverged), why, from further metrics.
    """

    id: str
    figure: str
    claim: str
    measure: str
    paper: str
    values: tuple[tuple[str, str], ...]
    verdict: Verdict
    explanation: str


@dataclass(frozen=True)
class ReproduceSummary:
    """Everything the report shows (module docstring).

    Attributes
    ----------
    runs : tuple of RunRecord
        In the paper's scenario order, then controller order.
    rig : RigFigures
    interaction : mapping controller -> InteractionRecord
    transient_invariance : mapping controller -> Invariance
    linear : mapping controller -> LinearSummary
    baseline : mapping scenario -> controller -> LinearErrors
        The scenarios' RMS errors on the paper's own linear model (unsaturated, no
        Coulomb friction): what a claim about error ratios is read against.
    friction_study : tuple of FrictionPoint
        fig8a's steady statistics over a grid of friction (:mod:`~pneutrack.report.friction_study`).
    claims : tuple of Claim
        Empty until :func:`pneutrack.report.claims.evaluate_claims` has judged the rest.
    """

    runs: tuple[RunRecord, ...]
    rig: RigFigures
    interaction: Mapping[str, InteractionRecord] = field(default_factory=dict)
    transient_invariance: Mapping[str, Invariance] = field(default_factory=dict)
    linear: Mapping[str, LinearSummary] = field(default_factory=dict)
    baseline: Mapping[str, Mapping[str, LinearErrors]] = field(default_factory=dict)
    friction_study: tuple[FrictionPoint, ...] = ()
    claims: tuple[Claim, ...] = ()

    @property
    def plant(self) -> str:
        """The plant of the first run ('?' without runs)."""
        return self.runs[0].metrics.plant if self.runs else "?"

    def to_dict(self) -> dict[str, JSON]:
        """``OUT/metrics.json`` (module docstring)."""
        return {
            "runs": [r.to_dict() for r in self.runs],
            "interaction": {c: i.to_dict() for c, i in self.interaction.items()},
            "transient_invariance": {c: v.to_dict() for c, v in self.transient_invariance.items()},
            "linear": {c: v.to_dict() for c, v in self.linear.items()},
            "baseline": {
                n: {c: v.to_dict() for c, v in row.items()} for n, row in self.baseline.items()
            },
            "friction_study": [p.to_dict() for p in self.friction_study],
            **self.rig.to_dict(),
            "claims": to_json(self.claims),
        }

    @classmethod
    def from_dict(
        cls, data: object, scenario: Callable[[str], Scenario], where: str = "summary"
    ) -> ReproduceSummary:
        """The summary from ``OUT/metrics.json``; ``scenario(name)`` gives each run's scenario.

        Raises
        ------
        ParameterError
            A key is missing or mistyped.
        """
        obj = as_object(data, where)

        def table(key: str) -> Mapping[str, JSON]:
            return as_object(obj.get(key, {}), f"{where}.{key}")

        runs = _list(obj.get("runs", []), f"{where}.runs")
        records = []
        for i, r in enumerate(runs):
            name = as_object(r, f"{where}.runs[{i}]").get("scenario")
            if not isinstance(name, str):
                raise ParameterError(f"{where}.runs[{i}].scenario = {name!r}: expected a name")
            records.append(RunRecord.from_dict(r, scenario(name), f"{where}.runs[{i}]"))
        claims = _list(obj.get("claims", []), f"{where}.claims")
        w = where
        return cls(
            runs=tuple(records),
            interaction={
                c: InteractionRecord.from_dict(v, f"{w}.interaction.{c}")
                for c, v in table("interaction").items()
            },
            transient_invariance={
                c: Invariance.from_dict(v, f"{w}.transient_invariance.{c}")
                for c, v in table("transient_invariance").items()
            },
            linear={
                c: LinearSummary.from_dict(v, f"{w}.linear.{c}") for c, v in table("linear").items()
            },
            baseline={
                n: {
                    c: LinearErrors.from_dict(v, f"{w}.baseline.{n}.{c}")
                    for c, v in as_object(row, f"{w}.baseline.{n}").items()
                }
                for n, row in table("baseline").items()
            },
            friction_study=tuple(
                FrictionPoint.from_dict(p, f"{w}.friction_study[{i}]")
                for i, p in enumerate(_list(obj.get("friction_study", []), f"{w}.friction_study"))
            ),
            rig=RigFigures.from_dict(obj, where),
            claims=tuple(Claim.from_dict(c, f"{w}.claims[{i}]") for i, c in enumerate(claims)),
        )


def _list(v: JSON, where: str) -> list[JSON]:
    if not isinstance(v, list):
        raise ParameterError(f"{where}: expected a list")
    return v


@functools.cache
def _builtins() -> tuple[Scenario, ...]:
    return tuple(load_scenario(n) for n in SCENARIOS)


@dataclass(frozen=True)
class Catalogue:
    """The scenarios the claims know, in the paper's order (module docstring).

    Attributes
    ----------
    scenarios : tuple of Scenario
        One per name: the runs' own, then the builtins that no run has.
    """

    scenarios: tuple[Scenario, ...]

    @classmethod
    def of(cls, runs: Iterable[RunRecord], builtins: bool = True) -> Catalogue:
        """The scenarios of ``runs``, then (with ``builtins``) the builtins not among them."""
        by: dict[str, Scenario] = {}
        for r in runs:
            by.setdefault(r.name, r.scenario)
        for sc in _builtins() if builtins else ():
            by.setdefault(sc.name, sc)
        return cls(tuple(sorted(by.values(), key=lambda s: scenario_order(s.name))))

    def get(self, name: str) -> Scenario | None:
        return next((s for s in self.scenarios if s.name == name), None)

    def figure(self, group: str, controller: str | None = None) -> tuple[Scenario, ...]:
        """The scenarios whose references figure ``group`` ("Fig. 7") shows, optionally only
        those on which it shows ``controller``."""
        return tuple(s for s in self.scenarios if s.paper.shows(group, controller))

    def figures(self, controller: str) -> tuple[str, ...]:
        """The figures (without panel) on which the paper shows ``controller``, in order."""
        out: list[str] = []
        for s in self.scenarios:
            for g in s.paper.figure_groups:
                if g not in out and s.paper.shows(g, controller):
                    out.append(g)
        return tuple(sorted(out, key=figure_number))

    def step_figure(self, controller: str) -> str | None:
        """The figure of step scenarios that shows ``controller``; for a controller the paper
        shows on no step scenario, the first figure of step scenarios."""
        steps = [s for s in self.scenarios if s.paper.figure and s.reference_kind == "steps"]
        groups = sorted({g for s in steps for g in s.paper.figure_groups}, key=figure_number)
        shown = [g for g in groups if any(s.paper.shows(g, controller) for s in steps)]
        if shown:
            return shown[0]
        return groups[0] if groups else None

    def same_references(self, s: Scenario, controller: str) -> Scenario | None:
        """The scenario with the references of ``s`` on which the paper shows ``controller``:
        ``s`` itself when one of its figures does, else its ``compare_with`` (trees written
        when Figs. 7 and 8 were separate scenarios)."""
        if controller in s.paper.all_controllers:
            return s
        other = self.get(s.paper.compare_with) if s.paper.compare_with else None
        return other if other is not None and controller in other.paper.all_controllers else None


def names_text(names: Sequence[str]) -> str:
    """ "fig7a/b" for names that differ in their last letter only, else "a, b"."""
    if len(names) > 1 and len({len(n) for n in names}) == 1 and len({n[:-1] for n in names}) == 1:
        return names[0] + "/" + "/".join(n[-1] for n in names[1:])
    return ", ".join(names)
