"""Reference scenarios as data: the paper's Figs. 7-10 shipped as TOML, user files by path.

A scenario file::

    name = "fig8a"
    description = "Steps of +500 N and +0.05 m"
    duration = 5.0                                   # s
    derived_from = "fig8a"                           # optional: built from that scenario
    [paper]                                          # optional: what it is in the paper
    figure = "Fig. 8(a)"                             # the figure it reproduces
    controllers = ["proposed"]                       # the controllers that figure shows
    also = [{ figure = "Fig. 7(a)", controllers = ["p"] }]   # same references, other figures
    [F_ref]                                          # N, deviation from F0
    steps = [{ t = 0.5, height = 500.0 }]
    sines = [{ t = 0.5, amplitude = 300.0, frequency = 0.5, phase = 0.0 }]   # Hz, rad
    [x_ref]                                          # m, deviation from x0
    steps = [{ t = 0.5, height = 0.05 }]
    [metrics]
    steady = [[3.5, 5.0]]                            # steady-state windows [t0, t1], s

The name is a name, not a path (``pneutrack reproduce`` writes each run into
``OUT/<name>/<controller>``): letters, digits, '.', '_' and '-', a letter or digit first, at
most 64 characters.

Each reference is the sum of its components, on either channel any number of each kind
(:mod:`pneutrack.waveforms` computes them; ``docs/scenario-files.md`` has every key)::

    steps  = [{ t, height }]                                  # height from t on
    sines  = [{ t = 0.0, amplitude, frequency, phase = 0.0 }] # sin(2 pi f (t - t0) + phase)
    ramps  = [{ t, rate, duration }]                          # N/s or m/s, then held
    chirps = [{ t, amplitude, f0, f1, duration, sweep = "log" }]  # or "linear"
    prbs   = [{ t, amplitude, clock, duration, seed }]        # +-amplitude, LFSR bits
    csv    = [{ file, column, t = 0.0, time_column = "t", scale = 1.0 }]

Every component is 0 before its ``t``, which (but for a sine) must not be after the end of
the run. A ``csv`` file's path is relative to the scenario file's directory (or absolute);
it is read with the scenario, and :meth:`Scenario.to_toml` writes its absolute path.
:meth:`Scenario.check` refuses what a rig cannot run. Builtin: the paper's :data:`SCENARIOS`
(what ``pneutrack reproduce`` runs) and the identification experiments
:data:`IDENT_SCENARIOS` (``docs/identification-experiments.md``).

The ``[paper]`` table (:mod:`pneutrack.paperinfo`) is what the claims of
:mod:`pneutrack.report.claims` select runs by: every figure that shows the scenario's
references and the controllers each shows (Fig. 7(a) with P and Fig. 8(a) with the proposed
controller are one scenario, ``fig8a``; the names fig7a/b load fig8a/b, :data:`ALIASES`).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pneutrack.errors import ScenarioError
from pneutrack.paperinfo import PaperInfo, check_keys, paper_toml, parse_paper, toml_string
from pneutrack.params import RigParams, read_toml
from pneutrack.waveforms import (
    KINDS,
    REQUIRED,
    SWEEPS,
    Chirp,
    Component,
    CsvReplay,
    Prbs,
    Ramp,
    Sine,
    Step,
    csv_columns,
    prbs_length,
)

__all__ = [
    "ALIASES",
    "BUILTIN",
    "IDENT_SCENARIOS",
    "MAX_SAMPLES",
    "SCENARIOS",
    "Chirp",
    "CsvReplay",
    "PaperInfo",
    "Prbs",
    "Ramp",
    "Scenario",
    "Sine",
    "Step",
    "load_scenario",
    "parse_scenario",
]

Array = NDArray[np.float64]

# The longest run accepted: 4e6 samples (about 67 min at 1 kHz), ~1 GiB of 16 channels held
# by the simulator or the real-time loop and their log.
MAX_SAMPLES = 4_000_000
#: The paper's scenarios, Figs. 7-10: what ``pneutrack reproduce`` runs. Figs. 7 and 8 show
#: the same references (with the P and the proposed controller), so fig8a/b are Fig. 7(a)/(b)
#: too, and each of their runs is made once.
SCENARIOS = ("fig8a", "fig8b", "fig9a", "fig9b", "fig10a", "fig10b")
#: Names that load another builtin scenario: the paper's Fig. 7 panels are fig8a/b's
#: references (``[paper] also`` of those files).
ALIASES = {"fig7a": "fig8a", "fig7b": "fig8b"}
#: The identification experiments (``docs/identification-experiments.md``), not the paper's.
IDENT_SCENARIOS = ("ident-hold", "ident-prbs", "ident-chirp", "ident-ramps")
#: Every scenario shipped with the package, loadable by name.
BUILTIN = SCENARIOS + IDENT_SCENARIOS


_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
_NAME_RULE = (
    "allowed letters, digits, '.', '_', '-' (a letter or digit first), at most 64 characters"
)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; see the module docstring for the file format.

    Attributes
    ----------
    name, description : str
    duration : float
        [s].
    steps, sines : tuple
        Reference events; heights and amplitudes are deviations from (F0, x0) [N, m].
    steady : tuple of (t0, t1)
        Steady-state windows [s].
    paper : PaperInfo
        What the scenario is in the paper.
    derived_from : str
        Name of the scenario this one was built from (the interaction halves and the
        diagnostics of :mod:`pneutrack.reproduce`); "" for a scenario of its own.
    source : str
        Where it was read from (not written by :meth:`to_toml`).
    ramps, chirps, prbs, csv : tuple
        The other kinds of reference components (:mod:`pneutrack.waveforms`), deviations
        from (F0, x0) like the steps and sines.
    """

    name: str
    description: str
    duration: float
    steps: tuple[Step, ...]
    sines: tuple[Sine, ...]
    steady: tuple[tuple[float, float], ...]
    paper: PaperInfo = PaperInfo()
    derived_from: str = ""
    source: str = ""
    ramps: tuple[Ramp, ...] = ()
    chirps: tuple[Chirp, ...] = ()
    prbs: tuple[Prbs, ...] = ()
    csv: tuple[CsvReplay, ...] = ()

    @property
    def paper_figure(self) -> str:
        """``paper.figure``."""
        return self.paper.figure

    @property
    def paper_controllers(self) -> tuple[str, ...]:
        """``paper.controllers``."""
        return self.paper.controllers

    @property
    def components(self) -> tuple[Component, ...]:
        """Every reference component, kind by kind in the order of :data:`KINDS`."""
        return tuple(c for kind in KINDS for c in getattr(self, kind))

    @property
    def reference_kind(self) -> str:
        """'steps', 'sine/sine', 'step/sine' (both kinds of events) or 'none' for the
        paper's kinds; with any other kind, the kinds present joined by '+' in the order of
        :data:`KINDS` ('prbs', 'steps+ramps', 'chirps', 'csv')."""
        kinds = [k for k in KINDS if getattr(self, k)]
        if not set(kinds) <= {"steps", "sines"}:
            return "+".join(kinds)
        if self.steps and self.sines:
            return "step/sine"
        if self.steps:
            return "steps"
        return "sine/sine" if self.sines else "none"

    def step_heights(self, channel: str) -> tuple[float, ...]:
        """Heights of the non-zero steps on ``channel`` ('F' [N] or 'x' [m]), in time order."""
        return tuple(s.height for s in sorted(self.steps, key=lambda s: s.t)
                     if s.channel == channel and s.height != 0.0)  # fmt: skip

    def n_samples(self, rig: RigParams) -> int:
        """Number of control samples: round(duration / Ts); a duration / Ts that overflows
        a float (1.7e308 s) counts as 2^63 samples, refused by :meth:`references` too."""
        n = self.duration / rig.timing.Ts
        return max(1, int(round(n))) if n < 2.0**63 else 2**63

    def deviations(self, t: Array) -> Array:
        """Reference deviations (F_ref - F0, x_ref - x0) at times ``t`` (n,), shape (n, 2):
        the sum of every component's contribution (:mod:`pneutrack.waveforms`)."""
        out = np.zeros((len(t), 2))
        col = {"F": 0, "x": 1}
        for c in self.components:
            out[:, col[c.channel]] += c.at(t)
        return out

    def references(self, rig: RigParams) -> Array:
        """Absolute references (F_ref [N], x_ref [m]) at t_k = k Ts, shape (n, 2).

        Raises
        ------
        ScenarioError
            More than :data:`MAX_SAMPLES` samples (a run that would not fit in memory: the
            simulator and the real-time loop hold every sample of 16 channels).
        """
        n = self.n_samples(rig)
        if n > MAX_SAMPLES:
            need = n * 16 * 8 * 2 / 2**30
            raise ScenarioError(
                f"scenario {self.name!r}: duration = {self.duration!r} s is {n} samples at "
                f"Ts = {rig.timing.Ts!r} s (about {need:.3g} GiB of log); allowed up to "
                f"{MAX_SAMPLES} samples ({MAX_SAMPLES * rig.timing.Ts:g} s at this Ts)"
            )
        t = np.arange(n, dtype=np.float64) * rig.timing.Ts
        r = self.deviations(t)
        r[:, 0] += rig.paper.F0
        r[:, 1] += rig.paper.x0
        return r

    def check(self, rig: RigParams) -> None:
        """Refuse what ``rig`` cannot run: sines and chirps at or above the Nyquist
        frequency, a PRBS clocked faster than Ts, and references that leave the soft
        position limits or the force limit at any sample of the run (every component
        summed, as :meth:`references` gives them).

        Raises
        ------
        ScenarioError
        """
        Ts = rig.timing.Ts
        nyquist = 0.5 / Ts
        fast = [(f"a sine on {w.channel}_ref", w.frequency) for w in self.sines]
        fast += [(f"a chirp on {c.channel}_ref", max(c.f0, c.f1)) for c in self.chirps]
        for what, f in fast:
            if f >= nyquist:
                raise ScenarioError(
                    f"scenario {self.name!r}: {what} at {f!r} Hz is at or above the "
                    f"Nyquist frequency {nyquist:g} Hz of Ts = {Ts!r} s"
                )
        for p in self.prbs:
            if p.clock < Ts * (1.0 - 1e-9):
                raise ScenarioError(
                    f"scenario {self.name!r}: a PRBS on {p.channel}_ref has clock = "
                    f"{p.clock!r} s, allowed >= Ts = {Ts!r} s (one value per control sample)"
                )
        r = self.references(rig)
        s = rig.safety
        lo, hi = float(r[:, 1].min()), float(r[:, 1].max())
        if lo < s.x_soft_min or hi > s.x_soft_max:
            raise ScenarioError(
                f"scenario {self.name!r}: x_ref spans [{lo:.4g}, {hi:.4g}] m, outside the "
                f"soft limits [{s.x_soft_min:.4g}, {s.x_soft_max:.4g}] m ([safety] x_soft_min/max)"
            )
        fmax = float(np.abs(r[:, 0]).max())
        if fmax > s.F_limit:
            raise ScenarioError(
                f"scenario {self.name!r}: |F_ref| reaches {fmax:.4g} N, "
                f"above [safety] F_limit = {s.F_limit:.4g} N"
            )
        for t0, t1 in self.steady:
            if t1 > self.duration + 1e-9:
                raise ScenarioError(
                    f"scenario {self.name!r}: steady window [{t0}, {t1}] s ends after "
                    f"duration {self.duration} s"
                )

    def with_duration(self, duration: float) -> Scenario:
        """Copy with another duration (steady windows clipped to it, empty ones dropped;
        components other than sines that start after its end dropped, as
        :func:`parse_scenario` refuses them: the cut scenario's :meth:`to_toml` reads back)."""
        if not (math.isfinite(duration) and duration > 0):
            raise ScenarioError(f"duration = {duration!r}: must be > 0 s")
        windows = tuple((a, min(b, duration)) for a, b in self.steady if a < duration)
        cut: dict[str, Any] = {
            k: tuple(c for c in getattr(self, k) if c.t <= duration) for k in KINDS if k != "sines"
        }
        return replace(self, duration=float(duration), steady=windows, **cut)

    def to_toml(self) -> str:
        """TOML text that :func:`parse_scenario` reads back to an equal scenario (a ``csv``
        component by its file's absolute path, read again)."""
        lines = [
            f"name = {toml_string(self.name)}",
            f"description = {toml_string(self.description)}",
            f"duration = {self.duration!r}",
        ]
        if self.derived_from:
            lines.append(f"derived_from = {toml_string(self.derived_from)}")
        lines += paper_toml(self.paper)
        for ch in ("F", "x"):
            table = []
            for kind, cls in KINDS.items():
                items = [c for c in getattr(self, kind) if c.channel == ch]
                if items:
                    text = ", ".join(_toml_item(c, cls.KEYS) for c in items)
                    table.append(f"{kind} = [{text}]")
            if table:
                lines += [f"\n[{ch}_ref]", *table]
        lines.append("\n[metrics]")
        lines.append("steady = [" + ", ".join(f"[{a!r}, {b!r}]" for a, b in self.steady) + "]")
        return "\n".join(lines) + "\n"


def _toml_item(c: Component, keys: tuple[tuple[str, str, object], ...]) -> str:
    """``{ key = value, ... }`` of a component, every key of ``keys`` in order."""
    parts = []
    for key, _, _ in keys:
        v = getattr(c, key)
        parts.append(f"{key} = {toml_string(v) if isinstance(v, str) else repr(v)}")
    return "{ " + ", ".join(parts) + " }"


def _num(
    where: str, key: str, value: Any, positive: bool = False, non_negative: bool = False
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {key} = {value!r} must be a finite number")
    if positive and not value > 0:
        raise ScenarioError(f"{where}: {key} = {value!r} must be > 0")
    if non_negative and value < 0:
        raise ScenarioError(f"{where}: {key} = {value!r} must be >= 0")
    return float(value)


def _array(where: str, key: str, table: Mapping[str, Any], what: str) -> list[Any]:
    """``table[key]`` (default empty), which must be a TOML array of ``what``."""
    value = table.get(key, [])
    if not isinstance(value, list):
        raise ScenarioError(f"{where}: {key} = {value!r} must be an array of {what}")
    return value


def parse_scenario(
    data: Mapping[str, Any], source: str = "<data>", base: str | Path | None = None
) -> Scenario:
    """Build a scenario from parsed TOML; every key is checked.

    Parameters
    ----------
    data : mapping
        The parsed TOML.
    source : str
        Where it came from (:attr:`Scenario.source`; messages name it before the name).
    base : path, optional
        The directory a ``csv`` component's relative ``file`` is relative to (the scenario
        file's; :func:`load_scenario` gives it). Default: the current directory.

    Raises
    ------
    ScenarioError
        Unknown or missing keys, wrong types or values (``docs/scenario-files.md``), windows
        outside the run, a ``csv`` file missing, without its columns, or not numbers.
    """
    top = {"name", "description", "duration", "derived_from", "paper", "paper_figure",
           "paper_controllers", "F_ref", "x_ref", "metrics"}  # fmt: skip
    check_keys(f"scenario {source}", data, top, {"name", "duration"})
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"scenario {source}: name must be a non-empty string")
    if _NAME.fullmatch(name) is None:
        raise ScenarioError(f"scenario {source}: name = {name!r}: {_NAME_RULE}")
    where = f"scenario {name!r}"
    duration = _num(where, "duration", data["duration"], positive=True)
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise ScenarioError(f"{where}: description must be a string")
    found: dict[str, list[Any]] = {k: [] for k in KINDS}  # kind -> its components
    for ch in ("F", "x"):
        tab = data.get(f"{ch}_ref", {})
        tw = f"{where} [{ch}_ref]"
        if not isinstance(tab, Mapping):
            raise ScenarioError(f"{tw} must be a table")
        check_keys(tw, tab, set(KINDS))
        for kind, cls in KINDS.items():
            shape = "{ " + ", ".join(k for k, _, _ in cls.KEYS) + " }"
            for i, item in enumerate(_array(tw, kind, tab, f"tables {shape}")):
                w = f"{tw} {kind}[{i}]"
                if not isinstance(item, Mapping):
                    raise ScenarioError(f"{w} must be a table {shape}")
                found[kind].append(_component(w, cls, ch, item, duration, base))
    met = data.get("metrics", {})
    if not isinstance(met, Mapping):
        raise ScenarioError(f"{where} [metrics] must be a table")
    check_keys(f"{where} [metrics]", met, {"steady"})
    windows: list[tuple[float, float]] = []
    for i, win in enumerate(_array(f"{where} [metrics]", "steady", met, "[t0, t1] windows")):
        w = f"{where} [metrics] steady[{i}]"
        if not (isinstance(win, list) and len(win) == 2):
            raise ScenarioError(f"{w} must be [t0, t1]")
        a = _num(w, "t0", win[0], non_negative=True)
        b = _num(w, "t1", win[1])
        if not a < b <= duration + 1e-9:
            raise ScenarioError(f"{w} = [{a}, {b}]: need t0 < t1 <= duration = {duration} s")
        windows.append((a, b))
    derived = data.get("derived_from", "")
    if not isinstance(derived, str) or derived == name:
        raise ScenarioError(
            f"{where}: derived_from = {derived!r} must be the name of another scenario"
        )
    return Scenario(
        name, desc, duration, tuple(found["steps"]), tuple(found["sines"]), tuple(windows),
        parse_paper(where, name, data), derived, source,
        **{k: tuple(v) for k, v in found.items() if k not in ("steps", "sines")},
    )  # fmt: skip


def _component(
    w: str,
    cls: type[Component],
    channel: str,
    item: Mapping[str, Any],
    duration: float,
    base: str | Path | None,
) -> Component:
    """One component of kind ``cls`` from its TOML table (``w`` names it in messages)."""
    check_keys(w, item, {k for k, _, _ in cls.KEYS}, [k for k, _, d in cls.KEYS if d is REQUIRED])
    kw: dict[str, Any] = {}
    for key, kind, default in cls.KEYS:
        v = item.get(key, default)
        if kind == "seed":
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ScenarioError(f"{w}: {key} = {v!r} must be an integer >= 0")
        elif kind == "sweep":
            if v not in SWEEPS:
                raise ScenarioError(f"{w}: {key} = {v!r}, allowed {', '.join(SWEEPS)}")
        elif kind == "text":
            if not (isinstance(v, str) and v):
                raise ScenarioError(f"{w}: {key} = {v!r} must be a non-empty string")
        else:
            v = _num(w, key, v, positive=kind == "positive", non_negative=kind == "time")
        kw[key] = v
    if cls is not Sine and kw["t"] > duration:
        raise ScenarioError(f"{w}: t = {kw['t']} s is after the end of the run ({duration} s)")
    if cls is Prbs:
        try:
            prbs_length(kw["duration"], kw["clock"])
        except ScenarioError as exc:
            raise ScenarioError(f"{w}: {exc}") from None
    if cls is CsvReplay:
        name = kw["file"]
        try:
            kw["file"] = str(((Path.cwd() if base is None else Path(base)) / name).resolve())
        except (OSError, ValueError) as exc:  # e.g. a NUL in the name
            raise ScenarioError(f"{w}: file = {name!r} is not a usable path: {exc}") from None
        kw["times"], kw["values"] = _read_csv(f"{w} file {kw['file']!r}", kw)
    return cls(channel=channel, **kw)


def _read_csv(w: str, kw: Mapping[str, Any]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The time and value columns a ``csv`` component names, from its file."""
    try:
        text = Path(kw["file"]).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{w} not found") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ScenarioError(f"{w} cannot be read: {exc}") from None
    times, values = csv_columns(text, kw["time_column"], kw["column"], w)
    return tuple(times.tolist()), tuple(values.tolist())


def load_scenario(name_or_path: str | Path, rig: RigParams | None = None) -> Scenario:
    """A builtin scenario by name (see :data:`BUILTIN`; a name of :data:`ALIASES` loads the
    scenario it names) or a TOML file by path.

    With ``rig`` the references are checked against its [safety] limits.

    Raises
    ------
    ScenarioError
        Unknown name, unreadable or malformed file, or references outside the limits.
    """
    key = ALIASES.get(str(name_or_path), str(name_or_path))
    if key in BUILTIN:
        text = (
            resources.files("pneutrack")
            .joinpath("data", "scenarios", f"{key}.toml")
            .read_text("utf-8")
        )
        data = tomllib.loads(text)  # shipped with the package, valid by its own tests
        source = f"builtin:{key}"
    else:
        p = Path(key)
        if not (p.suffix == ".toml" or p.exists()):
            raise ScenarioError(
                f"unknown scenario {key!r}: allowed {', '.join((*ALIASES, *BUILTIN))} "
                "or a .toml file"
            )
        data = read_toml(p, "scenario file", ScenarioError)
        source = str(p)
    sc = parse_scenario(data, source, None if key in BUILTIN else Path(key).parent)
    if rig is not None:
        sc.check(rig)
    return sc
