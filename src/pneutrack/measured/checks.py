"""What a measured log must satisfy before anything is fitted to it.

Each check raises one :class:`~pneutrack.errors.ParameterError` line that names the file,
the column and the row (``data row`` counts the samples from 1, ``CSV line`` the file's
lines from 1, the header included) and says what is allowed.

==========================  =============================================================
samples                     at least :data:`MIN_SAMPLES`
time                        strictly increasing; every step within 1 % of the median step
valve commands              ``|u| <= 15 V``
forces (F_meas, F_ref)      ``|F| <= 1e5 N``
positions (x_meas, x_ref)   inside ``x_range`` (default [-0.01, 2] m)
pressures                   absolute: in (0, 5e6) Pa, and not all below 50 kPa
excitation                  u_a or u_b varies by more than 1 mV, and x_meas by more than
                            1 um or F_meas by more than 1 mN
==========================  =============================================================

A value out of range that would be in range in another unit of its quantity names that
unit, when at least 5 % of the samples are out of range (``x_meas up to 143 m ...: a
position in mm read as m? give x_meas=pos:mm``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from pneutrack._types import Array
from pneutrack.errors import ParameterError
from pneutrack.measured.columns import PRESSURES, QUANTITY, SI_UNIT, UNITS, ColumnMap, unit

__all__ = [
    "MIN_SAMPLES",
    "U_MAX",
    "F_MAX",
    "X_RANGE",
    "P_MAX",
    "P_MIN_PEAK",
    "UNIFORM_TOL",
    "Where",
    "check_samples",
]

MIN_SAMPLES = 100
"""Fewest samples a measured log may hold."""
U_MAX = 15.0
"""Largest plausible valve command magnitude [V]."""
F_MAX = 1e5
"""Largest plausible force magnitude [N]."""
X_RANGE = (-0.01, 2.0)
"""Default plausible position range [m]."""
P_MAX = 5e6
"""Pressures must be in (0, P_MAX) [Pa], absolute."""
P_MIN_PEAK = 5e4
"""A pressure column whose largest value is below this [Pa] is a unit mistake: a chamber
fed from a supply above the atmosphere reaches at least the atmospheric pressure in a log
(bar read as Pa gives values of a few Pa, kPa read as Pa a few hundred)."""
P_TYPICAL = 5e5
"""A typical chamber pressure [Pa], to choose between pressure units that all fit."""
HINT_FRACTION = 0.05
"""A unit is suggested only when at least this fraction of the samples is out of range
(values in another unit), not for a few outliers."""
UNIFORM_TOL = 0.01
"""Largest relative deviation of a time step from the median step."""
U_STILL, X_STILL, F_STILL = 1e-3, 1e-6, 1e-3
"""Peak-to-peak below which a command [V], a position [m], a force [N] counts as constant."""


@dataclass(frozen=True)
class Where:
    """How to name a place in the file: its name, the first data line and the columns."""

    source: str
    first_line: int
    columns: ColumnMap

    def row(self, i: int) -> str:
        """Sample index ``i`` (from 0) as ``data row N (CSV line L)``."""
        return f"data row {i + 1} (CSV line {self.first_line + i})"

    def col(self, key: str) -> str:
        """``key`` with the file's column name when it differs."""
        name = self.columns[key].name
        return key if name == key else f"{key} (column {name!r})"

    def fail(self, text: str) -> ParameterError:
        """The error ``'<source>': <text>``."""
        return ParameterError(f"{self.source!r}: {text}")


def _unit_hint(
    where: Where,
    key: str,
    vmin: float,
    vmax: float,
    fits: Callable[[float, float], bool],
    p_atm: float,
) -> str:
    """'; a position in mm read as m? give x_meas=pos:mm' when another unit of the quantity
    brings the extremes ``vmin``, ``vmax`` (SI, as read) inside the range: the first in
    the order of :data:`UNITS`; for a pressure, an absolute unit before a gauge one, then
    the one whose largest value is nearest :data:`P_TYPICAL`."""
    col = where.columns[key]
    given = col.si
    raw = given.from_si(np.array([vmin, vmax], dtype=np.float64), p_atm)
    q = QUANTITY[key]
    names = list(UNITS[q]) + ([n + "_g" for n in UNITS[q]] if q == "pressure" else [])
    found: list[tuple[bool, float, str]] = []
    for name in names:
        if name != given.name:
            u = unit(key, name)
            v = u.to_si(raw, p_atm)
            if fits(float(v[0]), float(v[1])):
                rank = abs(math.log(float(v[1]) / P_TYPICAL)) if q == "pressure" else len(found)
                found.append((u.gauge, rank, name))
    if not found:
        return ""
    name = min(found)[2]
    return f"; a {q} in {name} read as {given.name}? give {key}={col.name}:{name}"


def _range(
    where: Where,
    key: str,
    v: Array,
    lo: float,
    hi: float,
    what: str,
    p_atm: float,
    closed: bool = True,
) -> None:
    """Refuse ``v`` [SI] outside [lo, hi] (the open interval unless ``closed``)."""

    def fits(a: float, b: float) -> bool:
        return lo <= a and b <= hi if closed else lo < a and b < hi

    i_min, i_max = int(np.argmin(v)), int(np.argmax(v))
    vmin, vmax = float(v[i_min]), float(v[i_max])
    if fits(vmin, vmax):
        return
    inside = (lo <= v) & (v <= hi) if closed else (lo < v) & (v < hi)
    many = np.count_nonzero(~inside) >= HINT_FRACTION * len(v)
    hint = _unit_hint(where, key, vmin, vmax, fits, p_atm) if many else ""
    si = SI_UNIT[QUANTITY[key]]
    above = vmax > hi if closed else vmax >= hi
    i, text = (i_max, f"up to {vmax:.6g}") if above else (i_min, f"down to {vmin:.6g}")
    raise where.fail(f"{where.col(key)} {text} {si} at {where.row(i)}: {what}{hint}")


def check_time(where: Where, t: Array) -> float:
    """Refuse a time that does not increase uniformly; return the period Ts [s]."""
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0.0)
    if back.size:
        i = int(back[0])
        verb = "repeats" if dt[i] == 0.0 else f"goes back from {t[i]:.9g} s"
        raise where.fail(
            f"time {where.col('t')} {verb} to {t[i + 1]:.9g} s at {where.row(i + 1)}: time "
            "must increase from row to row"
        )
    med = float(np.median(dt))
    off = np.flatnonzero(np.abs(dt - med) > UNIFORM_TOL * med)
    if off.size:
        i = int(off[0])
        raise where.fail(
            f"time {where.col('t')} steps by {dt[i]:.6g} s to {where.row(i + 1)}, the median "
            f"step is {med:.6g} s: the log must be uniformly sampled (every step within "
            f"{UNIFORM_TOL:.0%} of the median)"
        )
    return float((t[-1] - t[0]) / (len(t) - 1))


def check_samples(
    where: Where,
    arrays: Mapping[str, Array],
    *,
    x_range: tuple[float, float],
    p_atm: float,
) -> float:
    """Every check of the module docstring on SI ``arrays`` by key; returns Ts [s].

    ``arrays`` holds at least t, u_a, u_b, x_meas and F_meas, all finite; a pressure,
    F_ref or x_ref is checked when present.
    """
    n = len(arrays["t"])
    if n < MIN_SAMPLES:
        raise where.fail(f"{n} samples: a measured log needs at least {MIN_SAMPLES}")
    Ts = check_time(where, arrays["t"])
    for key in ("u_a", "u_b"):
        _range(where, key, arrays[key], -U_MAX, U_MAX, f"|u| is at most {U_MAX:g} V", p_atm)
    for key in ("F_meas", "F_ref"):
        if key in arrays:
            _range(where, key, arrays[key], -F_MAX, F_MAX, f"|F| is at most {F_MAX:g} N", p_atm)
    lo, hi = x_range
    for key in ("x_meas", "x_ref"):
        if key in arrays:
            what = f"outside the position range [{lo:g}, {hi:g}] m (x_range)"
            _range(where, key, arrays[key], lo, hi, what, p_atm)
    for key in PRESSURES:
        if key in arrays:
            v = arrays[key]
            what = f"an absolute pressure is in (0, {P_MAX:g}) Pa"
            _range(where, key, v, 0.0, P_MAX, what, p_atm, closed=False)
            if float(np.max(v)) < P_MIN_PEAK:
                hint = _unit_hint(
                    where,
                    key,
                    float(np.min(v)),
                    float(np.max(v)),
                    lambda a, b: P_MIN_PEAK <= b and 0.0 < a and b < P_MAX,
                    p_atm,
                )
                raise where.fail(
                    f"{where.col(key)} at most {float(np.max(v)):.6g} Pa: an absolute chamber "
                    f"pressure does not stay below {P_MIN_PEAK:g} Pa for a whole log{hint}"
                )
    _excitation(where, arrays)
    return Ts


def _ptp(v: Array) -> float:
    return float(np.max(v) - np.min(v))


def _excitation(where: Where, arrays: Mapping[str, Array]) -> None:
    ua, ub = arrays["u_a"], arrays["u_b"]
    if _ptp(ua) <= U_STILL and _ptp(ub) <= U_STILL:
        raise where.fail(
            f"no excitation: u_a and u_b are constant to within {U_STILL * 1e3:g} mV "
            f"(u_a {float(np.min(ua)):.6g} to {float(np.max(ua)):.6g} V, u_b "
            f"{float(np.min(ub)):.6g} to {float(np.max(ub)):.6g} V): nothing can be "
            "identified from a log in which the valves were not driven"
        )
    x, F = arrays["x_meas"], arrays["F_meas"]
    if _ptp(x) <= X_STILL and _ptp(F) <= F_STILL:
        raise where.fail(
            f"no excitation: x_meas and F_meas are constant (x_meas {float(np.min(x)):.6g} m "
            f"to within {X_STILL * 1e6:g} um, F_meas {float(np.min(F)):.6g} N to within "
            f"{F_STILL * 1e3:g} mN): the rig did not respond to its commands (sensors not "
            "connected?)"
        )
