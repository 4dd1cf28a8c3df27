"""Running a reproduction: the worker that simulates one run, the figure workers, the pool.

:func:`execute` simulates one :class:`~pneutrack.reproduce.planning.RunSpec` in a worker
process, writes its run directory and returns a :class:`RunOutcome` holding what the rest
of the reproduction needs in memory: the run's record (metrics and scenario), its log and
its normalized step responses. The overlay figures are drawn from those logs and the
summary from those records, so nothing is read back from disk.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from pneutrack.errors import ParameterError, SimulationDiverged
from pneutrack.metrics import run_metrics
from pneutrack.params import RigParams
from pneutrack.report.friction_study import FrictionPoint
from pneutrack.report.summary import (
    ReproduceSummary,
    RunRecord,
    controller_order,
    is_beyond,
    row_base,
)
from pneutrack.reproduce.friction_study import friction_point, study_frictions, study_scenario
from pneutrack.reproduce.output import (
    CONTROLLERS,
    DECOUPLING,
    FRICTION,
    OVERLAY,
    ROBUSTNESS,
    staged,
)
from pneutrack.reproduce.planning import RunSpec, plan
from pneutrack.reproduce.summary import (
    StepResponses,
    linear_baseline,
    linear_loops,
    step_responses,
    summarize,
)
from pneutrack.results import SimResult, save_run, write_json

if TYPE_CHECKING:
    from pneutrack.discrete import StateSpaceController
    from pneutrack.plant import Plant

__all__ = [
    "DEFAULT_OUT",
    "Progress",
    "RunOutcome",
    "record_of",
    "prepare",
    "execute",
    "reproduce",
    "default_jobs",
]

DEFAULT_OUT = "pneutrack-out"
"""Default output directory of ``pneutrack reproduce`` (relative to the working directory)."""

R = TypeVar("R")

_PLANTS: dict[tuple[object, ...], Plant] = {}
_CONTROLLERS: dict[tuple[object, ...], StateSpaceController] = {}
"""Per-process plants and controllers: building them (calibration, equilibrium, design
checks) costs more than simulating a run. Controllers are reset by every simulation."""


@dataclass(frozen=True)
class RunOutcome:
    """What a worker returns.

    Attributes
    ----------
    spec : RunSpec
    record : RunRecord
        The run's metrics and scenario (its ``metrics.json`` is ``record.to_dict()``).
    path : str
        The run directory (inside the staging directory while the reproduction runs).
    seconds : float
        Wall time of the worker [s].
    result : SimResult
        The log, for the overlay figure.
    responses : StepResponses
        Normalized step responses, for the transient invariance.
    """

    spec: RunSpec
    record: RunRecord
    path: str
    seconds: float
    result: SimResult
    responses: StepResponses


Progress = Callable[[int, int, RunOutcome], None]


def record_of(result: SimResult, spec: RunSpec, rig: RigParams) -> RunRecord:
    """The run's :class:`RunRecord`: :func:`pneutrack.metrics.run_metrics` and the spec."""
    m = run_metrics(
        result,
        steps=spec.scenario.steps,
        steady=spec.scenario.steady,
        scenario=spec.scenario.name,
        controller=spec.row,
        plant=spec.plant,
        u_max=rig.valve.u_max,
    )
    return RunRecord(m, spec.scenario, spec.group, spec.variant)


def _plant(rig: RigParams, spec: RunSpec) -> Plant:
    """The run's plant, built once per process."""
    from pneutrack.plant import make_plant

    key = (rig, spec.plant, spec.viscous_only)
    plant = _PLANTS.get(key)
    if plant is None:
        plant = make_plant(rig, spec.plant)
        if spec.viscous_only:
            plant = plant.with_viscous_friction_only()
        _PLANTS[key] = plant
    return plant


def _controller(rig: RigParams, spec: RunSpec) -> StateSpaceController:
    """The run's controller (designed, discretized and checked), built once per process."""
    from pneutrack.discrete import build_controller

    key = (rig, spec.controller, spec.anti_windup, spec.shaping, spec.friction_comp)
    ctrl = _CONTROLLERS.get(key)
    if ctrl is None:
        ctrl = build_controller(
            rig, spec.controller, anti_windup=spec.anti_windup, shaping=spec.shaping,
            friction_comp=spec.friction_comp,
        )  # fmt: skip
        _CONTROLLERS[key] = ctrl
    return ctrl


def prepare(rig: RigParams, specs: Sequence[RunSpec]) -> None:
    """Build every plant and controller the runs need, in this process, before any run.

    A rig or design that cannot give one (e.g. a loop the sampling period cannot hold) is
    refused here, before anything is written or announced; the workers forked afterwards
    inherit what was built.

    Raises
    ------
    PneutrackError
        From :func:`pneutrack.plant.make_plant` or :func:`pneutrack.discrete.build_controller`.
    """
    for spec in specs:
        _plant(rig, spec)
        _controller(rig, spec)


def execute(
    spec: RunSpec,
    rig: RigParams,
    out: str,
    command: Sequence[str] | None,
    figures: bool = True,
    svg: bool = False,
) -> RunOutcome:
    """Simulate one run and write its directory (worker entry point, picklable arguments).

    A diverged run keeps its partial log; its metrics carry the divergence as ``status``.
    """
    from pneutrack.export import controller_document
    from pneutrack.sim import simulate

    t0 = time.perf_counter()
    plant, ctrl = _plant(rig, spec), _controller(rig, spec)
    refs = spec.scenario.references(rig)
    try:
        result = simulate(plant, ctrl, refs, seed=spec.seed)
        status = "ok"
    except SimulationDiverged as exc:
        result = exc.partial
        status = f"diverged: {exc}"
    result.meta["status"] = status
    d = Path(out) / spec.key
    record = record_of(result, spec, rig)
    save_run(
        d,
        result,
        rig=rig,
        seed=spec.seed,
        command=command,
        controller=controller_document(ctrl, rig),
        scenario_toml=spec.scenario.to_toml(),
        extra={
            "scenario": spec.scenario.name,
            "group": spec.group,
            "viscous_only": spec.viscous_only,
            "paper_figure": spec.scenario.paper.figure_for(spec.controller),
        },
    )
    write_json(d / "metrics.json", record.to_dict())
    if figures:
        run_figure(result, record, d, svg, rig.valve.u_max)
    responses = step_responses(result, record.metrics.steps)
    return RunOutcome(spec, record, str(d), time.perf_counter() - t0, result, responses)


def run_figure(
    result: SimResult, record: RunRecord, d: Path, svg: bool = False, u_max: float | None = None
) -> None:
    """The run's figure, ``d/figure.png`` (and ``.svg`` with ``svg``)."""
    from pneutrack.report import figures as fg

    fig = fg.run_figure(
        result,
        title=record.title,
        controller=record.controller,
        steady=record.metrics.steady_windows,
        u_max=u_max,
    )
    fg.save(fig, d / "figure", svg=svg)


def overlay(
    out: str,
    scenario: str,
    title: str,
    results: Mapping[str, SimResult],
    steady: Sequence[tuple[float, float]],
    svg: bool = False,
) -> str:
    """Worker: the per-scenario overlay figure of every controller's log."""
    from pneutrack.report import figures as fg

    base = Path(out) / scenario
    fg.save(fg.overlay_figure(results, title=title, steady=steady), base / OVERLAY, svg=svg)
    return str(base / f"{OVERLAY}.png")


def paper_controllers(rows: Iterable[str]) -> list[str]:
    """The paper's controllers among ``rows``, in order: the linear loops' table (the row
    beyond the paper has the proposed controller's loop; its shaper, a rate limit, has no
    frequency response)."""
    return sorted({r for r in rows if not is_beyond(r)}, key=controller_order)


def design_controllers(rows: Iterable[str]) -> list[str]:
    """The controllers whose frequency responses the design figures draw: the paper's
    controller each row is built on ('proposed' for the row beyond the paper, whose
    feedback it is), so a reproduction of that row alone still has its figures."""
    return sorted({row_base(r) for r in rows}, key=controller_order)


def design_figures(out: str, rig: RigParams, controllers: Sequence[str], svg: bool = False) -> str:
    """Worker: controllers' and closed loops' frequency responses with H(s)."""
    from pneutrack.design import design
    from pneutrack.loops import frequency_response
    from pneutrack.lti import eval_diag
    from pneutrack.report import figures as fg
    from pneutrack.robustness_curves import loop_responses

    w = np.logspace(-1, 3, 300)
    d = design(rig)
    frs = [frequency_response(d, c, w) for c in controllers]
    s = np.asarray(1j * w, dtype=np.complex128)

    def diag(m: np.ndarray) -> np.ndarray:
        return np.diagonal(m, axis1=1, axis2=2)

    fdir = Path(out) / "figures"
    fg.save(fg.controller_figure(frs), fdir / CONTROLLERS, svg=svg)
    fg.save(
        fg.decoupling_figure(frs, H_YR=diag(eval_diag(d.H_YR, s)), Hm=diag(eval_diag(d.Hm, s))),
        fdir / DECOUPLING,
        svg=svg,
    )
    lrs = loop_responses(d, controllers)
    fg.save(fg.robustness_figure(lrs), fdir / ROBUSTNESS, svg=svg)
    return str(fdir)


def warm_up(rig: RigParams, plant: str) -> None:
    """Compile (or load from numba's cache) every kernel a run needs, in this process.

    Called before the pool forks its workers: they inherit the compiled code instead of
    each compiling (or loading) the same kernels. A two-sample run of the proposed
    controller reaches the simulator loop, the plant and the controller kernel; building
    the plant reaches the valve calibration's flow law.
    """
    from pneutrack.discrete import build_controller
    from pneutrack.plant import make_plant
    from pneutrack.sim import simulate

    p = make_plant(rig, plant)
    ref = np.array([[rig.paper.F0, rig.paper.x0]] * 2)
    simulate(p, build_controller(rig, "proposed"), ref)


def pool(jobs: int) -> ProcessPoolExecutor | None:
    """A process pool of ``jobs`` workers, or None to run in this process."""
    return ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None


def submit(pool: ProcessPoolExecutor | None, fn: Callable[..., R], *args: object) -> Future[R]:
    """``fn(*args)`` in ``pool``, or here (the future then holds the result or the error)."""
    if pool is not None:
        return pool.submit(fn, *args)
    f: Future[R] = Future()
    try:
        f.set_result(fn(*args))
    except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
        f.set_exception(exc)
    return f


def friction_figures(out: str, points: Sequence[FrictionPoint], rig: RigParams, svg: bool) -> str:
    """``OUT/figures/friction.png``: the friction study (:mod:`pneutrack.report.friction_study`)."""
    from pneutrack.report import figures as fg
    from pneutrack.report.friction_study import friction_figure

    d = Path(out) / "figures"
    d.mkdir(parents=True, exist_ok=True)
    fg.save(friction_figure(points, rig.paper.F_c, rig.friction.F_s), d / FRICTION, svg=svg)
    return str(d / f"{FRICTION}.png")


def write_reports(out: Path, summary: ReproduceSummary) -> None:
    """``OUT/metrics.json``, ``OUT/summary.md`` and ``OUT/report.html``."""
    from pneutrack.report.html import write_html
    from pneutrack.report.markdown import write_markdown

    write_json(out / "metrics.json", summary.to_dict())
    write_markdown(out / "summary.md", summary)
    write_html(out / "report.html", summary, out)


def reproduce(
    out: str | Path = DEFAULT_OUT,
    rig: RigParams | None = None,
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
    svg: bool = False,
) -> ReproduceSummary:
    """Run the reproduction and write the tree of :mod:`pneutrack.reproduce`.

    Parameters
    ----------
    out : path
        Output directory: a new path, an empty directory or a previous reproduction,
        which is replaced only once the whole reproduction has succeeded (built beside it
        and swapped in: :mod:`pneutrack.reproduce.output`).
    rig : RigParams, optional
        Default Table 1 and the documented assumptions.
    plant : {'rig', 'paper'}
    seed : int
        Sensor-noise seed, the same for every run.
    jobs : int
        Worker processes (1: run in this process).
    scenarios, controllers, duration, extras
        See :func:`~pneutrack.reproduce.planning.plan`.
    command : sequence of str, optional
        Command line recorded in every manifest.
    progress : callable, optional
        ``progress(done, total, outcome)`` after each finished run.
    svg : bool
        Also write every figure as SVG (PNG only by default: the report embeds PNG).

    Returns
    -------
    ReproduceSummary
        What ``OUT/metrics.json`` holds (:func:`~pneutrack.reproduce.summary.summarize`).

    Raises
    ------
    ParameterError
        ``out`` may not be replaced (:func:`~pneutrack.reproduce.output.check_out`),
        before anything is written. A run that fails leaves ``out`` as it was.
    """
    rig = rig if rig is not None else RigParams()
    if jobs < 1:
        raise ParameterError(f"jobs = {jobs}: allowed >= 1")
    specs = plan(
        rig, scenarios=scenarios, controllers=controllers, plant=plant, seed=seed,
        duration=duration, extras=extras,
    )  # fmt: skip
    prepare(rig, specs)
    with staged(out) as outp:
        return _run_all(outp, rig, specs, plant, jobs, command, progress, svg)


def _run_all(
    outp: Path,
    rig: RigParams,
    specs: Sequence[RunSpec],
    plant: str,
    jobs: int,
    command: Sequence[str] | None,
    progress: Progress | None,
    svg: bool,
) -> ReproduceSummary:
    """Every run, figure and summary file of :func:`reproduce`, written under ``outp``."""
    cmd = list(command) if command is not None else None
    n_jobs = min(jobs, len(specs))
    if n_jobs > 1:
        warm_up(rig, plant)  # once, before the workers fork (they inherit the kernels)
    ex = pool(n_jobs)
    outcomes: list[RunOutcome] = []
    rows = [s.row for s in specs]
    try:
        # The design figures need no run: start them first so they overlap the runs.
        side: list[Future[str]] = [
            submit(ex, design_figures, str(outp), rig, design_controllers(rows), svg)
        ]
        lin_fut = submit(ex, linear_loops, rig, paper_controllers(rows))
        paper_sc = list({s.scenario.name: s.scenario for s in specs if s.group == "paper"
                         and s.scenario.paper.figure}.values())  # fmt: skip
        base_fut = submit(ex, linear_baseline, rig, paper_controllers(rows), paper_sc)
        frictions = [(sc, f) for sc in study_scenario(specs) for f in study_frictions(rig, plant)]
        study = [
            submit(ex, friction_point, rig, plant, *f, specs[0].seed, sc) for sc, f in frictions
        ]
        left: dict[str, int] = {}
        for s in specs:
            left[s.scenario.name] = left.get(s.scenario.name, 0) + 1
        run_futs = {submit(ex, execute, s, rig, str(outp), cmd, True, svg): s for s in specs}
        pending = set(run_futs)
        done_by: dict[str, list[RunOutcome]] = {}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=lambda f: specs.index(run_futs[f])):
                o = f.result()
                outcomes.append(o)
                if progress is not None:
                    progress(len(outcomes), len(specs), o)
                name = o.spec.scenario.name
                done_by.setdefault(name, []).append(o)
                left[name] -= 1
                if left[name] == 0:  # every controller of this scenario has run
                    same = done_by.pop(name)
                    same.sort(key=lambda g: controller_order(g.spec.row))
                    results = {g.spec.row: g.result for g in same}
                    sc = o.spec.scenario
                    title = f"{name} ({sc.paper.label})" if sc.paper.label else name
                    side.append(
                        submit(ex, overlay, str(outp), name, title, results,
                               o.spec.scenario.steady, svg)
                    )  # fmt: skip
        for sf in side:
            sf.result()
        linear = lin_fut.result()
        baseline = base_fut.result()
        points = tuple(f.result() for f in study)
        if points:
            friction_figures(str(outp), points, rig, svg)
    finally:
        if ex is not None:
            ex.shutdown(cancel_futures=True)
    order = {s.key: i for i, s in enumerate(specs)}
    outcomes.sort(key=lambda o: order[o.spec.key])
    responses = {o.record.key: o.responses for o in outcomes}
    summary = summarize(
        [o.record for o in outcomes], rig, lambda r: responses[r.key], linear, baseline, points
    )
    write_reports(outp, summary)
    return summary


def default_jobs() -> int:
    """min(2, CPUs available to this process)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(2, n))
