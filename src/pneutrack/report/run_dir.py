"""One run directory read from disk, its metrics, and what its report shows (no rendering).

A run directory (:mod:`pneutrack.results`) holds ``rig.toml``, ``scenario.toml``,
``controller.json``, ``log.csv`` and ``manifest.json``. :func:`load_run_dir` reads them into a
:class:`RunDir`; :func:`run_dir_metrics` computes its :class:`RunDirMetrics` (the
``metrics.json`` of the directory) and :func:`run_report` assembles the :class:`RunReport`
that :mod:`pneutrack.report.run_report` renders.

Runs that ended early
---------------------
A run is *partial* when its manifest does not say it completed (a trip, a Ctrl-C, a rig
fault, a diverged simulation, a killed process: :data:`pneutrack._types.ENDINGS`), or its
log holds fewer samples than the run served (a completed run that skipped late samples
served fewer than planned: its manifest's ``samples``; it is complete). Its metrics are
those of the samples that exist, computed as for the same scenario cut to the recorded
duration T (what :meth:`pneutrack.scenarios.Scenario.with_duration` does): steady windows
that start at or after T are skipped, a window that straddles T is clipped to it, steps
after T have no step metrics. A last log line cut short (a process killed in the middle of
a write; the file then does not end with a newline) is dropped by
:func:`pneutrack.results.read_log_csv`; the report says so.

Real-time runs
--------------
For ``pneutrack run`` directories the report adds the manifest's timing statistics
(:class:`Timing`), the interlocks in force (:class:`Interlocks`), the trip record
(:class:`Trip`) and the back-end's lifecycle events (:class:`Backend`). A manifest that
still says ``running`` is never reported as a finished run: its process is checked
(:func:`pneutrack._process.unfinished_run`), and the run is shown as in progress (the rows
logged so far), as not finished (the process is gone: killed or crashed), or as not to be
told (another host). Such a manifest has no timing; the statistics are then recomputed
from the log's timing columns (:func:`pneutrack.results.timing_stats`). The manifest is
written by other modules and read leniently: a value of an unexpected type reads as absent
('?' in the report).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from pneutrack._process import UnfinishedRun, unfinished_run
from pneutrack._types import JSON, OK_ENDINGS, JSONObject
from pneutrack.codec import to_json
from pneutrack.errors import ParameterError
from pneutrack.metrics import RunMetrics, run_metrics
from pneutrack.params import RigParams, load_rig
from pneutrack.report.summary import Variant, row_of
from pneutrack.results import LOG_REQUIRED, SimResult, read_json, read_log_csv
from pneutrack.scenarios import Scenario, load_scenario

__all__ = [
    "RUN_KEYS",
    "RunDir",
    "RunDirMetrics",
    "Quantiles",
    "Timing",
    "Trip",
    "Interlocks",
    "Backend",
    "RunReport",
    "is_run_dir",
    "load_run_dir",
    "run_dir_metrics",
    "run_report",
]

RUN_KEYS = ("paper_figure", "ended", "partial", "samples_planned", "steady_windows_scenario")
"""Keys :class:`RunDirMetrics` adds to :class:`~pneutrack.metrics.RunMetrics`'s JSON form."""

_PROVENANCE = (
    "pneutrack_version", "command", "created_utc", "seed", "method", "anti_windup", "clock",
    "overrun", "scheduling", "wall_time",
)  # fmt: skip
CUT_ROW = "the last log line was cut short (process killed while writing) and is dropped"

Window = tuple[float, float]


def _obj(v: JSON) -> JSONObject | None:
    return v if isinstance(v, Mapping) else None


def _num(v: JSON) -> float | None:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


def _int(v: JSON) -> int | None:
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def is_run_dir(path: str | Path) -> bool:
    """True when ``path`` holds ``log.csv`` and ``manifest.json`` (a single run)."""
    p = Path(path)
    return (p / "log.csv").is_file() and (p / "manifest.json").is_file()


@dataclass(frozen=True)
class Backend:
    """The manifest's back-end record of a rig run.

    Attributes
    ----------
    name : str
        '?' when not recorded.
    events : tuple
        Lifecycle events as recorded (objects of ``event`` and its details).
    counters : mapping
    true_outputs : JSON
        What the back-end reports as true outputs ('plant' for a simulated rig).
    """

    name: str = "?"
    events: tuple[JSON, ...] = ()
    counters: JSONObject = field(default_factory=dict)
    true_outputs: JSON = None

    @classmethod
    def of(cls, b: JSON) -> Backend | None:
        """From the manifest's ``backend``: an object, or a name only if never finalised."""
        if isinstance(b, str):
            return cls(name=b)
        o = _obj(b)
        if o is None:
            return None
        ev = o.get("events")
        return cls(
            name=str(o.get("name", "?")),
            events=tuple(ev) if isinstance(ev, list) else (),
            counters=_obj(o.get("counters")) or {},
            true_outputs=o.get("true_outputs"),
        )


@dataclass(frozen=True)
class Quantiles:
    """Median, 99th percentile and maximum [us]; None when not recorded."""

    median: float | None = None
    p99: float | None = None
    max: float | None = None

    @classmethod
    def of(cls, v: JSON) -> Quantiles:
        o = _obj(v) or {}
        return cls(_num(o.get("median")), _num(o.get("p99")), _num(o.get("max")))


@dataclass(frozen=True)
class Timing:
    """Timing statistics of a real-time run (:func:`pneutrack.results.timing_stats`).

    Attributes
    ----------
    clock : str
        'real' or 'fake'.
    Ts : float or None
        Control period [s].
    samples, overruns, missed_deadlines : int or None
    lateness_us, compute_us : Quantiles
        Wake-up lateness and compute time [us].
    """

    clock: str = ""
    Ts: float | None = None
    samples: int | None = None
    lateness_us: Quantiles = Quantiles()
    compute_us: Quantiles = Quantiles()
    overruns: int | None = None
    missed_deadlines: int | None = None

    @classmethod
    def of(cls, tm: JSONObject) -> Timing:
        return cls(
            clock=str(tm.get("clock", "")),
            Ts=_num(tm.get("Ts")),
            samples=_int(tm.get("samples")),
            lateness_us=Quantiles.of(tm.get("lateness_us")),
            compute_us=Quantiles.of(tm.get("compute_us")),
            overruns=_int(tm.get("overruns")),
            missed_deadlines=_int(tm.get("missed_deadlines")),
        )


@dataclass(frozen=True)
class Trip:
    """An interlock trip: which interlock, when [s], its message and the values it saw."""

    interlock: str = "?"
    t: float | None = None
    message: str = ""
    values: JSONObject = field(default_factory=dict)

    @classmethod
    def of(cls, v: JSON) -> Trip:
        o = _obj(v) or {}
        t = o.get("t")
        return cls(
            interlock=str(o.get("interlock", "?")),
            t=t if isinstance(t, int | float) and not isinstance(t, bool) else None,
            message=str(o.get("message") or ""),
            values=_obj(o.get("values")) or {},
        )


@dataclass(frozen=True)
class Interlocks:
    """The manifest's interlock record: limits in force, trips, rate-limited samples."""

    config: JSONObject = field(default_factory=dict)
    trips: tuple[Trip, ...] = ()
    ref_limited_samples: JSON = None

    @classmethod
    def of(cls, v: JSON) -> Interlocks | None:
        o = _obj(v)
        if o is None:
            return None
        trips = o.get("trips")
        return cls(
            config=_obj(o.get("config")) or {},
            trips=tuple(Trip.of(t) for t in trips) if isinstance(trips, list) else (),
            ref_limited_samples=o.get("ref_limited_samples"),
        )


@dataclass(frozen=True)
class RunDir:
    """The inputs and the log of one run directory, as read from disk.

    Attributes
    ----------
    path : Path
    manifest : mapping
        ``manifest.json`` as written (JSON object).
    rig : RigParams
        From ``rig.toml``.
    scenario : Scenario
        From ``scenario.toml``.
    result : SimResult
        The log, every column (``pneutrack run`` adds the timing columns); ``meta['status']``
        is the manifest's status.
    cut_row : bool
        A cut-short last line was dropped.
    unfinished : UnfinishedRun or None
        The manifest still says ``running``: what became of its process.
    """

    path: Path
    manifest: JSONObject
    rig: RigParams
    scenario: Scenario
    result: SimResult
    cut_row: bool
    unfinished: UnfinishedRun | None = None

    @property
    def kind(self) -> str:
        """'rig run' (``pneutrack run``) or 'simulation' (``pneutrack simulate``)."""
        return "rig run" if self.manifest.get("kind") == "rig run" else "simulation"

    @property
    def ended(self) -> str:
        """How the run ended: the manifest's ``ended``, else its ``status``."""
        if self.unfinished is not None:
            return self.unfinished.status
        man = self.manifest
        ended = man.get("ended") or man.get("status") or "unknown"
        if ended == "running":
            return "running (manifest never finalised: the process was killed or crashed)"
        return str(ended)

    @property
    def Ts(self) -> float:
        """Control period [s]."""
        return self.rig.timing.Ts

    @property
    def samples_planned(self) -> int:
        """Samples the scenario asks for (manifest ``samples_planned`` when recorded)."""
        n = _int(self.manifest.get("samples_planned"))
        return n if n is not None else self.scenario.n_samples(self.rig)

    @property
    def samples_served(self) -> int:
        """Rows of a complete log: a completed run's ``samples`` (late ones skipped) or planned."""
        n = _int(self.manifest.get("samples"))
        ok = n is not None and self.ended in OK_ENDINGS and n <= self.samples_planned
        return n if ok and n is not None else self.samples_planned

    @property
    def partial(self) -> bool:
        """A manifest that does not say it completed, or a log shorter than the run served."""
        return len(self.result) < self.samples_served or self.ended not in OK_ENDINGS

    @property
    def backend(self) -> Backend | None:
        """The manifest's back-end record of a rig run (a name only if never finalised)."""
        return Backend.of(self.manifest.get("backend"))

    @property
    def recorded_duration(self) -> float:
        """Samples in the log times Ts [s]."""
        return len(self.result) * self.Ts


def _read_scenario(path: Path) -> Scenario:
    if not path.exists():
        raise ParameterError(f"{str(path)!r} not found: the run directory is incomplete")
    return load_scenario(path)


def _read_log(path: Path, status: str) -> tuple[SimResult, bool]:
    """The log and whether its last line was cut short (no final newline).

    :func:`pneutrack.results.read_log_csv` drops such a line; it is only noted here, from
    the file's last byte.
    """
    res = read_log_csv(path, meta={"status": status}, require=LOG_REQUIRED)
    with path.open("rb") as fh:
        fh.seek(0, 2)
        if fh.tell() == 0:
            return res, False
        fh.seek(-1, 2)
        return res, fh.read(1) != b"\n"


def load_run_dir(path: str | Path) -> RunDir:
    """Read a run directory (module docstring).

    Raises
    ------
    ParameterError
        A file is missing or unreadable, or the log has no ``t`` column.
    ScenarioError
        ``scenario.toml`` is malformed.
    """
    p = Path(path)
    man = read_json(p / "manifest.json")
    if not isinstance(man, dict):
        raise ParameterError(f"{str(p / 'manifest.json')!r}: not a JSON object")
    rig = load_rig(p / "rig.toml")
    sc = _read_scenario(p / "scenario.toml")
    res, cut = _read_log(p / "log.csv", str(man.get("status", "ok")))
    return RunDir(p, man, rig, sc, res, cut, unfinished_run(man))


def _steady_in_log(run: RunDir) -> tuple[Window, ...]:
    """Scenario windows as they are when the run is complete, else cut to the log."""
    if not run.partial:
        return run.scenario.steady
    T = run.recorded_duration
    return tuple((a, min(b, T)) for a, b in run.scenario.steady if a < T)


@dataclass(frozen=True)
class RunDirMetrics:
    """A run directory's ``metrics.json``: the run's metrics and how it ended.

    Attributes
    ----------
    metrics : RunMetrics
        Over the samples that exist (module docstring).
    paper_figure : str
    ended : str
        The manifest's ``ended`` (else ``status``).
    partial : bool
    samples_planned : int
    steady_windows_scenario : tuple of (t0, t1)
        The scenario's windows, before any cut to the recorded duration [s].
    kept : mapping
        Keys another writer stored in an existing ``metrics.json`` beside these (a
        reproduce tree's group, variant, ...): kept as they are.
    """

    metrics: RunMetrics
    paper_figure: str
    ended: str
    partial: bool
    samples_planned: int
    steady_windows_scenario: tuple[Window, ...]
    kept: JSONObject = field(default_factory=dict)

    def to_dict(self) -> dict[str, JSON]:
        """The kept keys, then the metrics, then :data:`RUN_KEYS`."""
        own: dict[str, JSON] = {
            **self.metrics.to_dict(),
            "paper_figure": self.paper_figure,
            "ended": self.ended,
            "partial": self.partial,
            "samples_planned": self.samples_planned,
            "steady_windows_scenario": to_json(self.steady_windows_scenario),
        }
        return {**{k: v for k, v in self.kept.items() if k not in own}, **own}


def _row(man: JSONObject) -> str:
    """The manifest's controller; in a reproduce tree (its manifests have a ``group``) the
    row it is stored under, ``proposed-beyond`` for the row beyond the paper, so that this
    ``metrics.json`` stays the one ``pneutrack report`` of the tree reads."""
    ctrl = str(man.get("controller", "?"))
    if "group" not in man:
        return ctrl
    v = Variant(
        anti_windup=man.get("anti_windup") is True,
        shaping=bool(man.get("shaping")),
        friction_comp=bool(man.get("friction_comp")),
    )
    return row_of(ctrl, v)


def run_dir_metrics(run: RunDir, kept: JSONObject | None = None) -> RunDirMetrics:
    """:func:`pneutrack.metrics.run_metrics` of the log, and how the run ended.

    Over the samples that exist; for a partial run the steady windows are cut to the
    recorded duration (module docstring). ``status`` is the manifest's. ``kept`` are the
    keys of an existing ``metrics.json`` to keep beside.
    """
    man = run.manifest
    m = run_metrics(
        run.result,
        steps=run.scenario.steps,
        steady=_steady_in_log(run),
        scenario=run.scenario.name,
        controller=_row(man),
        plant=str(man.get("plant", "?")),
        u_max=run.rig.valve.u_max,
    )
    return RunDirMetrics(
        m,
        run.scenario.paper.figure_for(str(man.get("controller", ""))),
        run.ended,
        run.partial,
        run.samples_planned,
        tuple((float(a), float(b)) for a, b in run.scenario.steady),
        kept or {},
    )


@dataclass(frozen=True)
class RunReport:
    """What the report of one run directory shows (:func:`run_report`).

    Attributes
    ----------
    dir : Path
    kind : {'simulation', 'rig run'}
    scenario, description, paper_figure, controller, plant : str
    backend : Backend or None
    ended : str
    partial : bool
    partial_reasons : tuple of str
    samples, samples_planned : int
    duration_recorded, duration_planned, Ts, u_max : float
        [s], [s], [s], [V].
    steady_kept, steady_skipped, steady_clipped : tuple of (t0, t1)
        Windows used, beyond the end of a partial run, and cut at its end [s].
    metrics : RunDirMetrics
    timing : Timing or None
    timing_source : {'manifest', 'log', ''}
    interlocks : Interlocks or None
    trip : Trip or None
        The first trip.
    figure : str or None
        The figure's file name in ``dir``.
    provenance : mapping
        Version, command line, seed, clock, ... as in the manifest.
    unfinished : str
        One line on a run whose manifest still says ``running`` ('' otherwise).
    in_progress : bool
        That run's process is alive on this host.
    """

    dir: Path
    kind: str
    scenario: str
    description: str
    paper_figure: str
    controller: str
    plant: str
    backend: Backend | None
    ended: str
    partial: bool
    partial_reasons: tuple[str, ...]
    samples: int
    samples_planned: int
    duration_recorded: float
    duration_planned: float
    Ts: float
    u_max: float
    steady_kept: tuple[Window, ...]
    steady_skipped: tuple[Window, ...]
    steady_clipped: tuple[Window, ...]
    metrics: RunDirMetrics
    timing: Timing | None
    timing_source: str
    interlocks: Interlocks | None
    trip: Trip | None
    figure: str | None
    provenance: JSONObject
    unfinished: str = ""
    in_progress: bool = False

    @property
    def title(self) -> str:
        """``scenario (figure)``, or the scenario when it reproduces no figure."""
        return f"{self.scenario} ({self.paper_figure})" if self.paper_figure else self.scenario

    @property
    def where(self) -> str:
        """'plant rig' for a simulation, 'back-end sim' for a rig run."""
        if self.kind == "rig run" and self.backend is not None:
            return f"back-end {self.backend.name}"
        return f"plant {self.plant}"

    @property
    def fake_clock(self) -> bool:
        """Timing from a fake clock (``--fast``): void as real-time figures."""
        tm = self.timing
        clock = self.provenance.get("clock", "")
        return (tm is not None and tm.clock == "fake") or str(clock).startswith("fake")


def _timing(run: RunDir) -> tuple[Timing | None, str]:
    tm = _obj(run.manifest.get("timing"))
    if tm is not None:
        return Timing.of(tm), "manifest"
    from pneutrack._types import LOOP_CHANNELS
    from pneutrack.results import timing_stats

    if run.kind != "rig run" or run.result.channels != LOOP_CHANNELS:
        return None, ""
    realtime = str(run.manifest.get("clock", "")).startswith("monotonic")
    return Timing.of(timing_stats(run.result.data, run.Ts, realtime).to_dict()), "log"


def _partial_reasons(run: RunDir) -> list[str]:
    out = []
    n, N = len(run.result), run.samples_planned
    if n < N:
        out.append(
            f"the log holds {n} of the {N} samples the scenario plans "
            f"({n * run.Ts:.3f} of {N * run.Ts:.3f} s)"
        )
    recorded = _int(run.manifest.get("samples"))
    if recorded is not None and n < recorded:
        out.append(f"the manifest records {recorded} samples: the log was cut after it was written")
    if run.cut_row:
        out.append(CUT_ROW)
    bad = run.result.meta.get("bad_rows")
    if bad:
        shown = ", ".join(str(b) for b in bad[:10]) + (", ..." if len(bad) > 10 else "")
        out.append(f"{len(bad)} malformed log line(s) skipped (line {shown}; 1 is the header)")
    if run.unfinished is not None:
        out.insert(0, run.unfinished.describe(run.path, len(run.result)))
    elif run.ended not in OK_ENDINGS:
        out.append(f"the run ended: {run.ended}")
    return out


def run_report(run: RunDir, metrics: RunDirMetrics, figure: str | None = None) -> RunReport:
    """What the report of ``run`` shows, with its ``metrics`` (no rendering)."""
    man = run.manifest
    T = run.recorded_duration
    steady = run.scenario.steady
    skipped = tuple((a, b) for a, b in steady if a >= T) if run.partial else ()
    clipped = tuple((a, b) for a, b in steady if a < T < b) if run.partial else ()
    timing, timing_source = _timing(run)
    ilk = Interlocks.of(man.get("interlocks"))
    return RunReport(
        dir=run.path,
        kind=run.kind,
        scenario=run.scenario.name,
        description=run.scenario.description,
        paper_figure=metrics.paper_figure,
        controller=metrics.metrics.controller,
        plant=metrics.metrics.plant,
        backend=run.backend,
        ended=run.ended,
        partial=run.partial,
        partial_reasons=tuple(_partial_reasons(run)) if run.partial else (),
        samples=len(run.result),
        samples_planned=run.samples_planned,
        duration_recorded=T,
        duration_planned=run.samples_planned * run.Ts,
        Ts=run.Ts,
        u_max=run.rig.valve.u_max,
        steady_kept=metrics.metrics.steady_windows,
        steady_skipped=skipped,
        steady_clipped=clipped,
        metrics=metrics,
        timing=timing,
        timing_source=timing_source,
        interlocks=ilk,
        trip=ilk.trips[0] if ilk and ilk.trips else None,
        figure=figure,
        provenance={k: man[k] for k in _PROVENANCE if k in man},
        unfinished=run.unfinished.describe(run.path, len(run.result)) if run.unfinished else "",
        in_progress=run.unfinished is not None and run.unfinished.alive,
    )
