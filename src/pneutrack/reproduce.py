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

Besides the paper's scenarios it runs (group ``interaction``) the two single-channel
halves of ``fig7a`` — only the force step, only the position step — from which
:func:`pneutrack.metrics.interaction_metrics` measures the interaction the simultaneous
steps of Figs. 7-8 cannot separate, and (group ``diagnostic``) two variants of
``fig8a`` with the proposed controller that test the explanations the report gives:
the rig with viscous friction only (no Coulomb friction or stiction) and the controller
with anti-windup (not the paper's controller; NOTES.md trap 5).

:func:`rebuild` recomputes figures, summary and report from an existing tree (the logs,
manifests, scenario files and metrics on disk), without simulating.

Every run uses the same noise seed, so the controllers are compared on the same sensor
noise sequence. Nothing here plots: figures come from :mod:`pneutrack.report.figures`,
imported inside the functions that draw.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pneutrack.errors import ParameterError, ScenarioError, SimulationDiverged
from pneutrack.params import Rig, load_rig
from pneutrack.results import SimResult, read_json, read_log_csv, save_run, write_json
from pneutrack.scenarios import SCENARIOS, PaperInfo, Scenario, load_scenario

__all__ = [
    "DEFAULT_OUT",
    "INTERACTION_BASE",
    "RunSpec",
    "RunOutcome",
    "plan",
    "interaction_scenarios",
    "execute",
    "reproduce",
    "rebuild",
    "summarize",
]

DEFAULT_OUT = "pneutrack-out"
"""Default output directory of ``pneutrack reproduce`` (relative to the working directory)."""

INTERACTION_BASE = "fig7a"
"""Step scenario whose single-channel halves measure the interaction."""

DIAGNOSTIC_BASE = "fig8a"
TRANSIENT_HORIZON = 1.0
"""Seconds of each step response compared by the transient-invariance metric."""

Progress = Callable[[int, int, "RunOutcome"], None]

_CACHE: dict[tuple[Any, ...], Any] = {}
"""Per-process plants and controllers: building them (calibration, equilibrium, design
checks) costs more than simulating a run. Controllers are reset by every simulation."""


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
        Controller with anti-windup (diagnostic; not the paper's controller).
    """

    scenario: Scenario
    controller: str
    plant: str
    seed: int
    group: str = "paper"
    viscous_only: bool = False
    anti_windup: bool = False

    @property
    def key(self) -> str:
        """``<scenario>/<controller>``: the run's directory relative to the output."""
        return f"{self.scenario.name}/{self.controller}"


@dataclass(frozen=True)
class RunOutcome:
    """What a worker returns: the spec, its metrics, where it went and how long it took."""

    spec: RunSpec
    metrics: dict[str, Any]
    path: str
    seconds: float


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
        halves.append(
            replace(
                base,
                name=f"{base.name}-{ch}-only",
                description=f"{base.description}: only the {ch}_ref steps, {other}_ref held "
                f"(interaction run)",
                steps=steps,
                paper=PaperInfo(),
                derived_from=base.name,
                source=f"derived:{base.name}",
            )
        )
    return halves[0], halves[1]


def plan(
    rig: Rig,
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
    rig : Rig
    scenarios : sequence of str, optional
        Builtin names or TOML paths; default every builtin (:data:`~pneutrack.scenarios.SCENARIOS`).
    controllers : sequence of str, optional
        Default every controller of :data:`pneutrack._types.CONTROLLERS`.
    plant : {'rig', 'paper'}
    seed : int
    duration : float, optional
        Override every scenario's duration [s] (steady windows clipped; for quick runs).
    extras : bool
        Add the interaction runs (when ``fig7a`` is in the set) and the diagnostics (when
        ``fig8a`` is in the set and 'proposed' among the controllers).

    Raises
    ------
    ScenarioError, ParameterError
        Unknown scenario, controller or plant.
    """
    from pneutrack._types import CONTROLLERS

    if plant not in ("rig", "paper"):
        raise ParameterError(f"plant {plant!r}: allowed rig, paper")
    names = list(SCENARIOS if scenarios is None else scenarios)
    ctrls = list(CONTROLLERS if controllers is None else controllers)
    for c in ctrls:
        if c not in CONTROLLERS:
            raise ParameterError(f"unknown controller {c!r}: allowed {', '.join(CONTROLLERS)}")
    if not names or not ctrls:
        raise ParameterError("nothing to run: give at least one scenario and one controller")
    loaded = []
    for n in names:
        sc = load_scenario(n, rig)
        loaded.append(sc.with_duration(duration) if duration is not None else sc)
    specs = [RunSpec(sc, c, plant, seed) for sc in loaded for c in ctrls]
    by_name = {sc.name: sc for sc in loaded}
    if extras and INTERACTION_BASE in by_name:
        for half in interaction_scenarios(by_name[INTERACTION_BASE]):
            specs += [RunSpec(half, c, plant, seed, group="interaction") for c in ctrls]
    if extras and DIAGNOSTIC_BASE in by_name and "proposed" in ctrls:
        base = by_name[DIAGNOSTIC_BASE]
        for suffix, kw, what in (
            ("viscous-friction", {"viscous_only": True}, "plant with viscous friction only"),
            ("anti-windup", {"anti_windup": True}, "proposed controller with anti-windup"),
        ):
            sc = replace(
                base,
                name=f"{base.name}-{suffix}",
                description=f"{base.description}; diagnostic: {what}",
                paper=PaperInfo(),
                derived_from=base.name,
                source=f"derived:{base.name}",
            )
            specs.append(RunSpec(sc, "proposed", plant, seed, group="diagnostic", **kw))
    return specs


def _run_metrics(result: SimResult, spec: RunSpec, rig: Rig) -> dict[str, Any]:
    from pneutrack.metrics import run_metrics

    m = run_metrics(
        result,
        steps=spec.scenario.steps,
        steady=spec.scenario.steady,
        scenario=spec.scenario.name,
        controller=spec.controller,
        plant=spec.plant,
        u_max=rig.valve.u_max,
    ).to_dict()
    m["group"] = spec.group
    m["variant"] = {"viscous_only": spec.viscous_only, "anti_windup": spec.anti_windup}
    m["paper_figure"] = spec.scenario.paper_figure
    m["paper_controllers"] = list(spec.scenario.paper_controllers)
    return m


def _run_title(spec_or_metrics: RunSpec | dict[str, Any]) -> str:
    if isinstance(spec_or_metrics, RunSpec):
        name, fig = spec_or_metrics.scenario.name, spec_or_metrics.scenario.paper_figure
    else:
        name, fig = spec_or_metrics["scenario"], spec_or_metrics.get("paper_figure", "")
    return f"{name} ({fig})" if fig else name


def execute(
    spec: RunSpec, rig: Rig, out: str, command: Sequence[str] | None, figures: bool = True
) -> RunOutcome:
    """Simulate one run and write its directory (worker entry point, picklable arguments).

    A diverged run keeps its partial log; its metrics carry the divergence as ``status``.
    """
    from pneutrack.discrete import build_controller
    from pneutrack.plant import make_plant
    from pneutrack.sim import simulate

    t0 = time.perf_counter()
    pkey = ("plant", rig, spec.plant, spec.viscous_only)
    plant = _CACHE.get(pkey)
    if plant is None:
        plant = make_plant(rig, spec.plant)
        if spec.viscous_only:
            plant = plant.with_viscous_friction_only()
        _CACHE[pkey] = plant
    ckey = ("controller", rig, spec.controller, spec.anti_windup)
    ctrl = _CACHE.get(ckey)
    if ctrl is None:
        ctrl = _CACHE[ckey] = build_controller(rig, spec.controller, anti_windup=spec.anti_windup)
    refs = spec.scenario.references(rig)
    try:
        result = simulate(plant, ctrl, refs, seed=spec.seed)
        status = "ok"
    except SimulationDiverged as exc:
        result = exc.partial
        status = f"diverged: {exc}"
    result.meta["status"] = status
    d = Path(out) / spec.scenario.name / spec.controller
    metrics = _run_metrics(result, spec, rig)
    save_run(
        d,
        result,
        rig=rig,
        seed=spec.seed,
        command=command,
        controller=ctrl.to_dict(),
        scenario_toml=spec.scenario.to_toml(),
        extra={
            "scenario": spec.scenario.name,
            "group": spec.group,
            "viscous_only": spec.viscous_only,
            "paper_figure": spec.scenario.paper_figure,
        },
    )
    write_json(d / "metrics.json", metrics)
    if figures:
        _run_figure(result, metrics, d)
    return RunOutcome(spec, metrics, str(d), time.perf_counter() - t0)


def _run_figure(result: SimResult, metrics: dict[str, Any], d: Path) -> None:
    from pneutrack.report import figures as fg

    fig = fg.run_figure(
        result,
        title=_run_title(metrics),
        controller=str(metrics["controller"]),
        steady=metrics.get("steady_windows", []),
    )
    fg.save(fig, d / "figure")


def _overlay(out: str, scenario: str, title: str, controllers: Sequence[str], steady: Any) -> str:
    """Worker: the per-scenario overlay figure from the logs on disk."""
    from pneutrack.report import figures as fg

    base = Path(out) / scenario
    results = {c: read_log_csv(base / c / "log.csv") for c in controllers}
    fg.save(fg.overlay_figure(results, title=title, steady=steady), base / "overlay")
    return str(base / "overlay.png")


def _design_figures(out: str, rig: Rig, controllers: Sequence[str]) -> str:
    """Worker: controllers' and closed loops' frequency responses with H(s)."""
    from pneutrack.design import design
    from pneutrack.loops import frequency_response
    from pneutrack.lti import eval_diag
    from pneutrack.report import figures as fg

    w = np.logspace(-1, 3, 300)
    d = design(rig)
    frs = [frequency_response(d, c, w) for c in controllers]
    s = np.asarray(1j * w, dtype=np.complex128)

    def diag(m: np.ndarray) -> np.ndarray:
        return np.diagonal(m, axis1=1, axis2=2)

    fdir = Path(out) / "figures"
    fg.save(fg.controller_figure(frs), fdir / "controllers")
    fg.save(
        fg.decoupling_figure(frs, H_YR=diag(eval_diag(d.H_YR, s)), Hm=diag(eval_diag(d.Hm, s))),
        fdir / "decoupling",
    )
    return str(fdir)


def _rerender_run(out: str, key: str) -> str:
    """Worker for :func:`rebuild`: a run's figure from its log and metrics."""
    d = Path(out) / key
    m = read_json(d / "metrics.json")
    _run_figure(read_log_csv(d / "log.csv"), m, d)
    return key


def _pool(jobs: int) -> ProcessPoolExecutor | None:
    return ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None


def _submit(pool: ProcessPoolExecutor | None, fn: Callable[..., Any], *args: Any) -> Future[Any]:
    if pool is not None:
        return pool.submit(fn, *args)
    f: Future[Any] = Future()
    try:
        f.set_result(fn(*args))
    except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
        f.set_exception(exc)
    return f


def _scenario_groups(metrics: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    groups: dict[str, dict[str, Any]] = {}
    for m in metrics:
        g = groups.setdefault(
            m["scenario"],
            {
                "controllers": [],
                "steady": m.get("steady_windows", []),
                "title": _run_title(m),
                "group": m.get("group", "paper"),
            },
        )
        g["controllers"].append(m["controller"])
    return groups


def _report_figures(
    pool: ProcessPoolExecutor | None, out: str, rig: Rig, metrics: Sequence[dict[str, Any]]
) -> None:
    groups = _scenario_groups(metrics)
    futs = [
        _submit(
            pool,
            _overlay,
            out,
            name,
            g["title"],
            sorted(g["controllers"], key=_controller_order),
            g["steady"],
        )
        for name, g in groups.items()
    ]
    ctrls = sorted({m["controller"] for m in metrics}, key=_controller_order)
    futs.append(_submit(pool, _design_figures, out, rig, ctrls))
    for f in futs:
        f.result()


def _scenario_order(name: str) -> tuple[int, str]:
    """Builtins in the paper's order, then derived and user scenarios by name."""
    return (SCENARIOS.index(name), "") if name in SCENARIOS else (len(SCENARIOS), name)


def _controller_order(name: str) -> int:
    from pneutrack._types import CONTROLLERS

    return CONTROLLERS.index(name) if name in CONTROLLERS else len(CONTROLLERS)


def _linear_all(rig: Rig, controllers: Sequence[str]) -> dict[str, dict[str, float]]:
    from pneutrack.design import design
    from pneutrack.loops import linear_summary

    d = design(rig)
    return {c: linear_summary(d, c).to_dict() for c in controllers}


def summarize(
    out: str | Path,
    rig: Rig,
    metrics: Sequence[dict[str, Any]],
    linear: dict[str, dict[str, float]] | None = None,
) -> dict[str, Any]:
    """The top-level summary: runs, interaction, transient invariance, linear loops, claims.

    Reads the step runs' logs from ``out`` for the transient-invariance and interaction
    metrics; ``linear`` (:func:`pneutrack.loops.linear_summary` per controller) is
    computed when not given.
    """
    from pneutrack.metrics import interaction_metrics, transient_spread
    from pneutrack.report.claims import evaluate_claims

    out = Path(out)
    runs = sorted(
        metrics, key=lambda m: (*_scenario_order(m["scenario"]), _controller_order(m["controller"]))
    )
    by = {(m["scenario"], m["controller"]): m for m in runs}
    ctrls = sorted({m["controller"] for m in runs}, key=_controller_order)
    interaction: dict[str, Any] = {}
    fo, xo = f"{INTERACTION_BASE}-F-only", f"{INTERACTION_BASE}-x-only"
    for c in ctrls:
        if (fo, c) in by and (xo, c) in by:
            rf = read_log_csv(out / fo / c / "log.csv")
            rx = read_log_csv(out / xo / c / "log.csv")
            hf = sum(s["height"] for s in by[(fo, c)]["steps"] if s["channel"] == "F")
            hx = sum(s["height"] for s in by[(xo, c)]["steps"] if s["channel"] == "x")
            interaction[c] = interaction_metrics(rf, rx, F_height=hf, x_height=hx).to_dict()
            interaction[c]["runs"] = [f"{fo}/{c}", f"{xo}/{c}"]
    invariance: dict[str, Any] = {}
    step_sets = {
        "p": ("fig7a", "fig7b"),
        "noninteracting": ("fig7a", "fig7b"),
        "proposed": ("fig8a", "fig8b"),
    }
    for c in ctrls:
        names = [n for n in step_sets.get(c, ()) if (n, c) in by]
        if not names:
            continue
        pairs = []
        for n in names:
            r = read_log_csv(out / n / c / "log.csv")
            steps = [_StepRec(s["t"], s["channel"], s["height"]) for s in by[(n, c)]["steps"]]
            pairs.append((r, steps))
        invariance[c] = {
            "scenarios": names,
            "horizon": TRANSIENT_HORIZON,
            "F": transient_spread(pairs, "F", TRANSIENT_HORIZON),
            "x": transient_spread(pairs, "x", TRANSIENT_HORIZON),
        }
    if linear is None:
        linear = _linear_all(rig, ctrls)
    summary: dict[str, Any] = {
        "runs": runs,
        "interaction": interaction,
        "transient_invariance": invariance,
        "linear": linear,
        "u_max": rig.valve.u_max,
        "lsb": {"x": rig.sensors.lsb("x"), "F": rig.sensors.lsb("F")},
        "friction": {"F_c": rig.paper.F_c, "F_s": rig.friction.F_s, "B": rig.paper.B},
    }
    summary["claims"] = evaluate_claims(summary)
    return summary


@dataclass(frozen=True)
class _StepRec:
    t: float
    channel: str
    height: float


def _write_reports(out: Path, summary: dict[str, Any]) -> None:
    from pneutrack.report.html import write_html
    from pneutrack.report.markdown import write_markdown

    write_json(out / "metrics.json", summary)
    write_markdown(out / "summary.md", summary)
    write_html(out / "report.html", summary, out)


def reproduce(
    out: str | Path = DEFAULT_OUT,
    rig: Rig | None = None,
    *,
    plant: str = "rig",
    seed: int = 0,
    jobs: int = 2,
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    duration: float | None = None,
    extras: bool = True,
    command: Sequence[str] | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Run the reproduction and write the tree of the module docstring.

    Parameters
    ----------
    out : path
        Output directory (created; existing run directories are overwritten).
    rig : Rig, optional
        Default Table 1 and the documented assumptions.
    plant : {'rig', 'paper'}
    seed : int
        Sensor-noise seed, the same for every run.
    jobs : int
        Worker processes (1: run in this process).
    scenarios, controllers, duration, extras
        See :func:`plan`.
    command : sequence of str, optional
        Command line recorded in every manifest.
    progress : callable, optional
        ``progress(done, total, outcome)`` after each finished run.

    Returns
    -------
    dict
        The summary written to ``OUT/metrics.json`` (see :func:`summarize`).
    """
    rig = rig if rig is not None else Rig()
    if jobs < 1:
        raise ParameterError(f"jobs = {jobs}: allowed >= 1")
    specs = plan(
        rig, scenarios=scenarios, controllers=controllers, plant=plant, seed=seed,
        duration=duration, extras=extras,
    )  # fmt: skip
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    cmd = list(command) if command is not None else None
    pool = _pool(min(jobs, len(specs)))
    outcomes: list[RunOutcome] = []
    ctrls = sorted({s.controller for s in specs}, key=_controller_order)
    try:
        # The design figures need no run: start them first so they overlap the runs.
        side = [_submit(pool, _design_figures, str(outp), rig, ctrls)]
        lin_fut = _submit(pool, _linear_all, rig, ctrls)
        left: dict[str, int] = {}
        for s in specs:
            left[s.scenario.name] = left.get(s.scenario.name, 0) + 1
        run_futs = {_submit(pool, execute, s, rig, str(outp), cmd): s for s in specs}
        pending = set(run_futs)
        done_by: dict[str, list[str]] = {}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=lambda f: specs.index(run_futs[f])):
                o = f.result()
                outcomes.append(o)
                if progress is not None:
                    progress(len(outcomes), len(specs), o)
                name = o.spec.scenario.name
                done_by.setdefault(name, []).append(o.spec.controller)
                left[name] -= 1
                if left[name] == 0:  # every controller of this scenario is on disk
                    side.append(
                        _submit(
                            pool, _overlay, str(outp), name, _run_title(o.spec),
                            sorted(done_by[name], key=_controller_order),
                            [list(w) for w in o.spec.scenario.steady],
                        )
                    )  # fmt: skip
        for f in side:
            f.result()
        linear = lin_fut.result()
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    order = {s.key: i for i, s in enumerate(specs)}
    metrics = [o.metrics for o in sorted(outcomes, key=lambda o: order[o.spec.key])]
    summary = summarize(outp, rig, metrics, linear)
    _write_reports(outp, summary)
    return summary


def _find_runs(out: Path) -> list[Path]:
    return sorted(p.parent for p in out.glob("*/*/manifest.json"))


def rebuild(
    out: str | Path, *, jobs: int = 2, figures: bool = True, recompute: bool = False
) -> dict[str, Any]:
    """Rebuild figures, summary and report of an existing output tree without simulating.

    Each run's ``metrics.json`` is used as stored, or recomputed from ``log.csv`` and
    ``scenario.toml`` when missing or with ``recompute``.

    Raises
    ------
    ParameterError
        ``out`` holds no run directory.
    """
    outp = Path(out)
    dirs = _find_runs(outp)
    if not dirs:
        raise ParameterError(f"{str(outp)!r} holds no run directory (*/*/manifest.json)")
    rig = load_rig(dirs[0] / "rig.toml")
    metrics = []
    for d in dirs:
        mpath = d / "metrics.json"
        if mpath.exists() and not recompute:
            metrics.append(read_json(mpath))
            continue
        man = read_json(d / "manifest.json")
        run_rig = load_rig(d / "rig.toml")
        sc = load_scenario(str(d / "scenario.toml"))
        res = read_log_csv(d / "log.csv", meta={"status": man.get("status", "ok")})
        spec = RunSpec(
            sc, str(man.get("controller", d.name)), str(man.get("plant", "rig")),
            int(man.get("seed") or 0), str(man.get("group", "paper")),
            bool(man.get("viscous_only", False)), bool(man.get("anti_windup", False)),
        )  # fmt: skip
        m = _run_metrics(res, spec, run_rig)
        write_json(mpath, m)
        metrics.append(m)
    pool = _pool(jobs)
    try:
        if figures:
            futs = [
                _submit(pool, _rerender_run, str(outp), f"{d.parent.name}/{d.name}") for d in dirs
            ]
            for f in futs:
                f.result()
            _report_figures(pool, str(outp), rig, metrics)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    summary = summarize(outp, rig, metrics)
    _write_reports(outp, summary)
    return summary


def default_jobs() -> int:
    """min(2, CPUs available to this process)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(2, n))
