"""Rebuilding a reproduction's figures, summary and report from its tree, without simulating.

Each run directory's ``metrics.json`` and ``scenario.toml`` give its
:class:`~pneutrack.report.summary.RunRecord`; with ``recompute`` (or when ``metrics.json`` is
missing) the metrics are recomputed from ``log.csv``. A run's log is read at most once, in
the worker that recomputes its metrics, draws its figure and computes its step responses;
without figures and recomputation only the logs the transient invariance needs are read.
Every log is read with the columns check of a single run's report
(:data:`pneutrack.results.LOG_REQUIRED`): a log without one of them is a one-line error
naming the file and the column.

Trees written before scenarios carried their ``[paper]`` metadata (``compare_with``) and
``derived_from``: a builtin scenario's file gets the builtin's metadata when its figure and
controllers are the builtin's, and an interaction or diagnostic run's scenario named
``<builtin>-<suffix>`` gets ``derived_from = <builtin>`` (how those trees named them). Trees
written when Figs. 7 and 8 were two scenarios (fig7a and fig8a with the same references)
keep both; each gets the other as ``compare_with`` if it lacks it.
"""

from __future__ import annotations

import time
from collections.abc import Collection
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

from pneutrack.errors import ParameterError
from pneutrack.params import RigParams, load_rig
from pneutrack.report.friction_study import FrictionPoint
from pneutrack.report.summary import Group, ReproduceSummary, RunRecord, controller_order
from pneutrack.reproduce.execution import (
    design_controllers,
    design_figures,
    friction_figures,
    overlay,
    pool,
    record_of,
    run_figure,
    submit,
    write_reports,
)
from pneutrack.reproduce.planning import RunSpec
from pneutrack.reproduce.summary import StepResponses, step_responses, summarize
from pneutrack.results import LOG_REQUIRED, SimResult, read_json, read_log_csv, write_json
from pneutrack.scenarios import ALIASES, SCENARIOS, Scenario, load_scenario

__all__ = ["rebuild", "find_runs"]


def find_runs(out: Path) -> list[Path]:
    """Run directories of a reproduce tree (``*/*/manifest.json``), sorted."""
    return sorted(p.parent for p in out.glob("*/*/manifest.json"))


def _group(v: object, where: str) -> Group:
    if v == "paper" or v == "interaction" or v == "diagnostic":
        return v
    raise ParameterError(f"{where}: group = {v!r}, allowed 'paper', 'interaction', 'diagnostic'")


def _with_metadata(sc: Scenario, group: str, names: Collection[str]) -> Scenario:
    """A scenario of a tree written before scenario metadata, with it (module docstring);
    ``names``: the scenarios of the tree."""
    split = {**ALIASES, **{v: k for k, v in ALIASES.items()}}  # fig7a <-> fig8a
    if sc.name in split and split[sc.name] in names:
        # Trees that ran Figs. 7 and 8 as two scenarios: each names the other's references.
        if group == "paper" and not sc.paper.compare_with and not sc.paper.also:
            return replace(sc, paper=replace(sc.paper, compare_with=split[sc.name]))
        return sc
    if sc.name in SCENARIOS:
        b = load_scenario(sc.name)
        old = (sc.paper.figure, sc.paper.controllers) == (b.paper.figure, b.paper.controllers)
        return replace(sc, paper=b.paper) if old and sc.paper != b.paper else sc
    if group != "paper" and not sc.derived_from:
        base = next((b for b in (*SCENARIOS, *ALIASES) if sc.name.startswith(f"{b}-")), "")
        return replace(sc, derived_from=base) if base else sc
    return sc


@dataclass(frozen=True)
class _Stored:
    """What a run directory holds besides its log."""

    dir: Path
    spec: RunSpec
    status: str
    record: RunRecord | None  # None: recompute from the log


def _stored(d: Path, recompute: bool, names: Collection[str]) -> _Stored:
    man = read_json(d / "manifest.json")
    if not isinstance(man, dict):
        raise ParameterError(f"{str(d / 'manifest.json')!r}: not a JSON object")
    mpath = d / "metrics.json"
    stored = read_json(mpath) if mpath.exists() and not recompute else None
    src = stored if isinstance(stored, dict) else man
    group = _group(src.get("group", "paper"), str(mpath if stored is not None else d))
    sc = _with_metadata(load_scenario(d / "scenario.toml"), group, names)
    # The row comes from what ran (controller, anti_windup, shaping, friction_comp), as the
    # reproduction named it (RunSpec.row): the row beyond the paper has all three options.
    spec = RunSpec(
        sc, str(man.get("controller", d.name)), str(man.get("plant", "rig")),
        int(man.get("seed") or 0), group,
        bool(man.get("viscous_only", False)), bool(man.get("anti_windup", False)),
        bool(man.get("shaping")), bool(man.get("friction_comp")),
    )  # fmt: skip
    record = RunRecord.from_dict(stored, sc, str(mpath)) if stored is not None else None
    return _Stored(d, spec, str(man.get("status", "ok")), record)


@dataclass(frozen=True)
class _Loaded:
    """What :func:`_load_run` returns: the record, the log if figures are drawn, responses."""

    record: RunRecord
    result: SimResult | None
    responses: StepResponses
    seconds: float


def _load_run(s: _Stored, status: str, figures: bool, svg: bool = False) -> _Loaded:
    """Worker: read the log once; recompute the metrics if needed, draw the figure."""
    t0 = time.perf_counter()
    res = read_log_csv(s.dir / "log.csv", meta={"status": status}, require=LOG_REQUIRED)
    record = s.record
    if record is None or figures:
        rig = load_rig(s.dir / "rig.toml")
        if record is None:
            record = record_of(res, s.spec, rig)
            write_json(s.dir / "metrics.json", record.to_dict())
        if figures:
            run_figure(res, record, s.dir, svg, rig.valve.u_max)
    resp = step_responses(res, record.metrics.steps)
    return _Loaded(record, res if figures else None, resp, time.perf_counter() - t0)


def rebuild(
    out: str | Path,
    *,
    jobs: int = 2,
    figures: bool = True,
    recompute: bool = False,
    svg: bool = False,
) -> ReproduceSummary:
    """Rebuild figures, summary and report of an existing output tree without simulating.

    Each run's ``metrics.json`` is used as stored, or recomputed from ``log.csv`` and
    ``scenario.toml`` when missing or with ``recompute``.

    Raises
    ------
    ParameterError
        ``out`` holds no run directory, or a run's files are unreadable.
    """
    outp = Path(out)
    dirs = find_runs(outp)
    if not dirs:
        raise ParameterError(f"{str(outp)!r} holds no run directory (*/*/manifest.json)")
    rig = load_rig(dirs[0] / "rig.toml")
    names = {d.parent.name for d in dirs}
    stored = [_stored(d, recompute, names) for d in dirs]
    ex = pool(jobs)
    loaded: dict[str, _Loaded] = {}
    try:
        work = [s for s in stored if figures or s.record is None]
        futs = [submit(ex, _load_run, s, s.status, figures, svg) for s in work]
        for f in futs:
            o = f.result()
            loaded[o.record.key] = o
        records = [s.record if s.record is not None else loaded[s.spec.key].record for s in stored]
        if figures:
            _figures(ex, outp, rig, records, loaded, svg)
    finally:
        if ex is not None:
            ex.shutdown(cancel_futures=True)

    def responses(r: RunRecord) -> StepResponses:
        if r.key in loaded:
            return loaded[r.key].responses
        res = read_log_csv(
            outp / r.key / "log.csv", meta={"status": r.status}, require=LOG_REQUIRED
        )
        return step_responses(res, r.metrics.steps)

    points = _stored_study(outp)
    if points and figures:
        friction_figures(str(outp), points, rig, svg)
    summary = summarize(records, rig, responses, friction_study=points)
    write_reports(outp, summary)
    return summary


def _stored_study(out: Path) -> tuple[FrictionPoint, ...]:
    """The friction study of the tree's ``metrics.json`` (it is not re-simulated); none
    for a tree written before the study or without it."""
    try:
        data = read_json(out / "metrics.json")
    except ParameterError:  # missing or unreadable: rewritten below, without a study
        return ()
    pts = data.get("friction_study", []) if isinstance(data, dict) else []
    if not isinstance(pts, list):
        raise ParameterError(f"{out / 'metrics.json'}: friction_study: expected a list")
    where = f"{out / 'metrics.json'}: friction_study"
    return tuple(FrictionPoint.from_dict(p, f"{where}[{i}]") for i, p in enumerate(pts))


def _figures(
    ex: ProcessPoolExecutor | None,
    out: Path,
    rig: RigParams,
    records: list[RunRecord],
    loaded: dict[str, _Loaded],
    svg: bool = False,
) -> None:
    """The overlays from the logs in memory, and the design figures."""
    by: dict[str, list[RunRecord]] = {}
    for r in records:
        by.setdefault(r.name, []).append(r)
    futs = []
    for name, rs in by.items():
        results = {}
        for r in sorted(rs, key=lambda r: controller_order(r.controller)):
            res = loaded[r.key].result
            assert res is not None  # loaded with figures
            results[r.controller] = res
        first = rs[0]
        futs.append(
            submit(
                ex,
                overlay,
                str(out),
                name,
                first.title,
                results,
                first.metrics.steady_windows,
                svg,
            )  # fmt: skip
        )
    ctrls = design_controllers(r.controller for r in records)
    futs.append(submit(ex, design_figures, str(out), rig, ctrls, svg))
    for f in futs:
        f.result()
