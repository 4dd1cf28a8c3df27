"""A sweep specification (TOML) and the samples it draws.

A spec file::

    [sweep]
    n = 2000                       # samples
    seed = 1                       # of the draws and of each sample's sensor noise
    scenarios = ["fig8a"]          # builtin names or scenario files (relative to the spec)
    controllers = ["p", "proposed"]
    design = "nominal"             # controller from the nominal rig; "per-sample" redesigns
    plant = "rig"                  # or "paper"
    batch = 16                     # samples per task (task overhead stays small)
    traces = 50                    # samples whose x and F are kept for the envelopes
    [vary]
    "paper.k_qa"   = { dist = "uniform", rel = 0.1 }          # nominal * (1 +- 0.1)
    "paper.B"      = { dist = "normal",  rel = 0.15 }         # sigma = 0.15 nominal, +-3 sigma
    "friction.F_s" = { dist = "uniform", low = 30.0, high = 90.0 }
    "design.K_PX"  = { dist = "loguniform", low = 100.0, high = 400.0 }
    "valve.tau"    = { dist = "grid", values = [0.002, 0.004, 0.008] }

Any key of a rig file's tables may vary. ``uniform`` and ``loguniform`` take ``low`` and
``high`` or ``rel`` (``nominal (1 - rel)`` to ``nominal (1 + rel)``); ``normal`` takes ``sigma``
or ``rel`` (``sigma = rel |nominal|``), centred on ``mean`` (default the nominal value), and
is truncated at three sigma or to ``low``/``high`` when given; ``grid`` takes ``values``, and
sample i takes ``values[i % len(values)]``. A distribution whose support leaves the key's valid
range is refused when the spec is read: the rig is built at each end of the support, and
every support end must make a valid rig with the nominal values of the other keys.

Sample ``i`` draws from its own generator, ``numpy.random.default_rng([seed, i])``, and its
sensor noise seed is derived from the same pair, so a sample's values and results do not
depend on how the samples are split into tasks or over which workers they run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pneutrack._types import CONTROLLERS
from pneutrack.errors import ParameterError
from pneutrack.params import RigParams, read_toml
from pneutrack.scenarios import Scenario, load_scenario

__all__ = ["DISTS", "DESIGNS", "Vary", "SweepSpec", "parse_spec", "load_spec", "draw"]

DISTS = ("uniform", "normal", "loguniform", "grid")
DESIGNS = ("nominal", "per-sample")
_SWEEP_KEYS = {"n", "seed", "scenarios", "controllers", "design", "plant", "batch", "traces"}
_DIST_KEYS = {
    "uniform": {"dist", "low", "high", "rel"},
    "loguniform": {"dist", "low", "high", "rel"},
    "normal": {"dist", "mean", "sigma", "rel", "low", "high"},
    "grid": {"dist", "values"},
}
MAX_SAMPLES = 10_000_000


@dataclass(frozen=True)
class Vary:
    """One varied key: ``table.key`` and its distribution (module docstring).

    Attributes
    ----------
    table, key : str
    dist : str
        One of :data:`DISTS`.
    low, high : float
        Support (for ``normal``: the truncation; for ``grid``: min and max of ``values``).
    mean, sigma : float
        ``normal`` only (0 otherwise).
    values : tuple of float
        ``grid`` only.
    """

    table: str
    key: str
    dist: str
    low: float
    high: float
    mean: float = 0.0
    sigma: float = 0.0
    values: tuple[float, ...] = ()

    @property
    def name(self) -> str:
        """``table.key``: the column of the results."""
        return f"{self.table}.{self.key}"

    def sample(self, rng: np.random.Generator, index: int) -> float:
        """This key's value for sample ``index`` (``rng``: the sample's own generator)."""
        if self.dist == "grid":
            return self.values[index % len(self.values)]
        if self.dist == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        while True:  # truncated normal: redraw outside the support (at most 0.3 % at 3 sigma)
            v = float(rng.normal(self.mean, self.sigma))
            if self.low <= v <= self.high:
                return v


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep specification (module docstring).

    Attributes
    ----------
    n, seed, batch, traces : int
    scenarios : tuple of Scenario
    controllers : tuple of str
    design : {'nominal', 'per-sample'}
    plant : {'rig', 'paper'}
    vary : tuple of Vary
    source : str
        Where it was read from.
    """

    n: int
    seed: int
    scenarios: tuple[Scenario, ...]
    controllers: tuple[str, ...]
    design: str
    plant: str
    batch: int
    traces: int
    vary: tuple[Vary, ...]
    source: str = ""

    @property
    def columns(self) -> tuple[str, ...]:
        """The varied keys, in the spec's order."""
        return tuple(v.name for v in self.vary)

    def fingerprint(self) -> dict[str, object]:
        """What identifies the sweep's samples: a directory resumes only the same sweep."""
        return {
            "n": self.n,
            "seed": self.seed,
            "scenarios": [s.to_toml() for s in self.scenarios],
            "controllers": list(self.controllers),
            "design": self.design,
            "plant": self.plant,
            "vary": [
                [v.name, v.dist, v.low, v.high, v.mean, v.sigma, list(v.values)] for v in self.vary
            ],
        }


def draw(spec: SweepSpec, index: int) -> tuple[dict[str, float], int]:
    """Sample ``index``'s values of the varied keys and its sensor-noise seed."""
    rng = np.random.default_rng([spec.seed, index])
    values = {v.name: v.sample(rng, index) for v in spec.vary}
    noise_seed = int(rng.integers(0, 2**31 - 1))
    return values, noise_seed


def overrides(values: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """``{"paper.k_qa": v}`` as the nested tables of :meth:`RigParams.with_overrides`."""
    out: dict[str, dict[str, float]] = {}
    for name, v in values.items():
        table, key = name.split(".", 1)
        out.setdefault(table, {})[key] = v
    return out


def _num(where: str, key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError(f"{where}: {key} = {v!r} must be a finite number")
    return float(v)


def _int(where: str, key: str, v: object, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ParameterError(f"{where}: {key} = {v!r} must be an integer in [{lo}, {hi}]")
    return v


def _names(where: str, key: str, v: object) -> list[str]:
    if not (isinstance(v, list) and v and all(isinstance(x, str) for x in v)):
        raise ParameterError(f"{where}: {key} = {v!r} must be a non-empty list of names")
    if len(set(v)) != len(v):
        raise ParameterError(f"{where}: {key} = {v!r} names one twice")
    return v


def _nominal(rig: RigParams, table: str, key: str, where: str) -> float:
    tables = rig.to_dict()
    if table not in tables:
        raise ParameterError(
            f"{where}: unknown rig table {table!r}: allowed {', '.join(sorted(tables))}"
        )
    known = tables[table]
    if key not in known:
        raise ParameterError(f"{where}: unknown key {key!r}: allowed {', '.join(sorted(known))}")
    v = known[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f"{where}: [{table}] {key} = {v!r} is not a number and cannot vary")
    return float(v)


def _vary(name: str, item: object, rig: RigParams) -> Vary:
    where = f"[vary] {name!r}"
    if "." not in name:
        raise ParameterError(f'{where}: give the key as "table.key", e.g. "paper.k_qa"')
    table, key = name.split(".", 1)
    nominal = _nominal(rig, table, key, where)
    if not isinstance(item, Mapping):
        raise ParameterError(f"{where} must be a table {{ dist = ..., ... }}")
    dist = item.get("dist")
    if dist not in DISTS:
        raise ParameterError(f"{where}: dist = {dist!r}, allowed {', '.join(DISTS)}")
    for k in item:
        if k not in _DIST_KEYS[dist]:
            allowed = ", ".join(sorted(_DIST_KEYS[dist]))
            raise ParameterError(f"{where}: unknown key {k!r} for {dist}, allowed {allowed}")
    if dist == "grid":
        vals = item.get("values")
        if not (isinstance(vals, list) and vals):
            raise ParameterError(f"{where}: values must be a non-empty list of numbers")
        values = tuple(_num(where, "values", x) for x in vals)
        return Vary(table, key, dist, min(values), max(values), values=values)
    rel = _num(where, "rel", item["rel"]) if "rel" in item else None
    if rel is not None and rel <= 0.0:
        raise ParameterError(f"{where}: rel = {rel!r} must be > 0")
    if dist == "normal":
        mean = _num(where, "mean", item.get("mean", nominal))
        if "sigma" in item and rel is not None:
            raise ParameterError(f"{where}: give sigma or rel, not both")
        if "sigma" in item:
            sigma = _num(where, "sigma", item["sigma"])
        elif rel is not None:
            sigma = rel * abs(mean)
        else:
            raise ParameterError(f"{where}: normal needs sigma or rel")
        if sigma <= 0.0:
            raise ParameterError(f"{where}: sigma = {sigma!r} must be > 0")
        low = _num(where, "low", item["low"]) if "low" in item else mean - 3.0 * sigma
        high = _num(where, "high", item["high"]) if "high" in item else mean + 3.0 * sigma
        if not low < mean < high:
            raise ParameterError(
                f"{where}: low < mean < high is needed ({low!r}, {mean!r}, {high!r})"
            )
        return Vary(table, key, dist, low, high, mean, sigma)
    if rel is not None and ("low" in item or "high" in item):
        raise ParameterError(f"{where}: give low and high, or rel, not both")
    if rel is not None:
        low, high = nominal * (1.0 - rel), nominal * (1.0 + rel)
        low, high = min(low, high), max(low, high)
    elif "low" in item and "high" in item:
        low, high = _num(where, "low", item["low"]), _num(where, "high", item["high"])
    else:
        raise ParameterError(f"{where}: {dist} needs low and high, or rel")
    if not low < high:
        raise ParameterError(f"{where}: low = {low!r} must be below high = {high!r}")
    if dist == "loguniform" and low <= 0.0:
        raise ParameterError(f"{where}: loguniform needs low > 0, got {low!r}")
    return Vary(table, key, dist, low, high)


def _check_support(v: Vary, rig: RigParams) -> None:
    """Every end of ``v``'s support makes a valid rig (the nominal values elsewhere)."""
    for end in (v.low, v.high) if v.dist != "grid" else v.values:
        try:
            rig.with_overrides(**{v.table: {v.key: end}})
        except ParameterError as exc:
            raise ParameterError(
                f"[vary] {v.name!r}: the {v.dist} support reaches {end!r}, where the rig is "
                f"not valid ({exc})"
            ) from None


def parse_spec(
    data: Mapping[str, Any], rig: RigParams, source: str = "", base: Path | None = None
) -> SweepSpec:
    """A :class:`SweepSpec` from parsed TOML ``data`` on the nominal ``rig``.

    Raises
    ------
    ParameterError, ScenarioError
        The first thing wrong, in one line naming the key and what is allowed.
    """
    for k in data:
        if k not in ("sweep", "vary"):
            raise ParameterError(f"{source}: unknown table [{k}], allowed [sweep], [vary]")
    sw = data.get("sweep")
    if not isinstance(sw, Mapping):
        raise ParameterError(f"{source}: a [sweep] table is needed (n, scenarios, controllers)")
    for k in sw:
        if k not in _SWEEP_KEYS:
            raise ParameterError(
                f"[sweep]: unknown key {k!r}, allowed {', '.join(sorted(_SWEEP_KEYS))}"
            )
    if "n" not in sw:
        raise ParameterError("[sweep]: missing key 'n' (the number of samples)")
    n = _int("[sweep]", "n", sw["n"], 1, MAX_SAMPLES)
    seed = _int("[sweep]", "seed", sw.get("seed", 0), 0, 2**32 - 1)
    batch = _int("[sweep]", "batch", sw.get("batch", 16), 1, 100_000)
    traces = _int("[sweep]", "traces", sw.get("traces", 50), 0, 10_000)
    names = _names("[sweep]", "scenarios", sw.get("scenarios", ["fig8a"]))
    ctrls = _names("[sweep]", "controllers", sw.get("controllers", ["proposed"]))
    for c in ctrls:
        if c not in CONTROLLERS:
            raise ParameterError(
                f"[sweep]: controllers has {c!r}, allowed {', '.join(CONTROLLERS)}"
            )
    design = sw.get("design", "nominal")
    if design not in DESIGNS:
        raise ParameterError(f"[sweep]: design = {design!r}, allowed {', '.join(DESIGNS)}")
    plant = sw.get("plant", "rig")
    if plant not in ("rig", "paper"):
        raise ParameterError(f"[sweep]: plant = {plant!r}, allowed rig, paper")
    scenarios = []
    for name in names:
        p = name if base is None or not name.endswith(".toml") else str(base / name)
        scenarios.append(load_scenario(p, rig))
    vary_tab = data.get("vary", {})
    if not isinstance(vary_tab, Mapping) or not vary_tab:
        raise ParameterError(
            '[vary]: give at least one key to vary, e.g. "paper.k_qa" = '
            '{ dist = "uniform", rel = 0.1 }'
        )
    vary = tuple(_vary(k, v, rig) for k, v in vary_tab.items())
    for v in vary:
        _check_support(v, rig)
    return SweepSpec(
        n, seed, tuple(scenarios), tuple(ctrls), design, plant, batch, traces, vary, source
    )


def load_spec(path: str | Path, rig: RigParams) -> SweepSpec:
    """Read a sweep spec file (:func:`parse_spec`); a missing or malformed file is a
    one-line ParameterError."""
    p = Path(path)
    data = read_toml(p, "sweep spec", ParameterError)
    return parse_spec(data, rig, str(p), p.parent)
