"""Rig parameters: the paper's Table 1 plus everything a real rig needs.

A :class:`RigParams` is an immutable, validated set of tables. Its defaults are the paper's
Table 1 and design gains; every other value is an *assumption* documented on its field
(meaning, unit, source or reason). A TOML rig file overrides any subset::

    [paper]            # the paper's symbols, SI units (stable format, other tools write it)
    A1 = 1.26e-3
    [design]
    K_PF = 0.0125
    [supply]
    P_s = 4.9e5

Unknown tables or keys, wrong types and non-physical values raise
:class:`~pneutrack.errors.ParameterError` naming ``[table] key``, the value and the allowed
range. Nothing is half-applied: a rig is built completely or not at all.

References
----------
Paper, Table 1 and Eqs. (1)-(11), (28), (31).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, cast

from pneutrack.errors import ParameterError

__all__ = [
    "PaperParams",
    "DesignParams",
    "SupplyParams",
    "ValveParams",
    "FrictionParams",
    "SensorParams",
    "TimingParams",
    "SafetyParams",
    "RigParams",
    "load_rig",
    "rig_to_toml",
]


def _doc(unit: str, text: str) -> dict[str, str]:
    return {"unit": unit, "doc": text}


def _number(table: str, name: str, value: Any, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "an integer" if integer else "a number"
        raise ParameterError(f"[{table}] {name} = {value!r}: must be {kind}")
    if integer and not (isinstance(value, int) or float(value).is_integer()):
        raise ParameterError(f"[{table}] {name} = {value!r}: must be an integer")
    if not math.isfinite(float(value)):
        raise ParameterError(f"[{table}] {name} = {value!r}: must be finite")
    return float(value)


def _require(table: str, name: str, value: float, ok: bool, allowed: str) -> None:
    if not ok:
        raise ParameterError(f"[{table}] {name} = {value!r}: allowed {allowed}")


class _Table:
    """Mixin: type-check every field, then run the table's own range checks."""

    TABLE = ""
    INTEGER_FIELDS: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, bool) and f.type in ("bool",):
                continue
            if f.type == "bool":
                if not isinstance(v, bool):
                    raise ParameterError(f"[{self.TABLE}] {f.name} = {v!r}: must be true or false")
                continue
            num = _number(self.TABLE, f.name, v, integer=f.name in self.INTEGER_FIELDS)
            object.__setattr__(self, f.name, int(num) if f.name in self.INTEGER_FIELDS else num)
        self._check()

    def _check(self) -> None:  # pragma: no cover - overridden
        pass

    def _positive(self, *names: str) -> None:
        for n in names:
            v = getattr(self, n)
            _require(self.TABLE, n, v, v > 0, "> 0")

    def _non_negative(self, *names: str) -> None:
        for n in names:
            v = getattr(self, n)
            _require(self.TABLE, n, v, v >= 0, ">= 0")


@dataclass(frozen=True)
class PaperParams(_Table):
    """The paper's Table 1, its friction force and the operating point (table ``[paper]``).

    All values SI. Keys are the paper's symbols; this table's format is stable.
    """

    TABLE = "paper"
    A1: float = field(default=1.26e-3, metadata=_doc("m^2", "cap-side piston area, Table 1"))
    A2: float = field(default=1.14e-3, metadata=_doc("m^2", "rod-side piston area, Table 1"))
    B: float = field(default=223.0, metadata=_doc("N/(m/s)", "viscous friction, Eq. (5), Table 1"))
    F_c: float = field(
        default=30.0,
        metadata=_doc(
            "N",
            "Coulomb friction of Eq. (5). ASSUMPTION: not in Table 1; 30 N is the low end of "
            "the 25-50 N typical of two 40 mm cylinders' seals (the paper gives no value)",
        ),
    )
    k_p0: float = field(
        default=3.09e-9,
        metadata=_doc("(kg/s)/Pa", "valve flow-pressure coefficient, Eqs. (7)-(10)"),
    )
    k_qa: float = field(default=1.95e-3, metadata=_doc("(kg/s)/V", "flow gain of valve a, Eq. (7)"))
    k_qb: float = field(default=1.44e-3, metadata=_doc("(kg/s)/V", "flow gain of valve b, Eq. (9)"))
    L: float = field(default=0.3, metadata=_doc("m", "full stroke, Table 1"))
    M: float = field(default=1.0, metadata=_doc("kg", "moving mass of pistons and rods, Eq. (5)"))
    P10: float = field(default=3.5e5, metadata=_doc("Pa", "cap-side pressure at x0 (absolute)"))
    P20: float = field(default=3.8e5, metadata=_doc("Pa", "rod-side pressure at x0 (absolute)"))
    R: float = field(default=287.0, metadata=_doc("J/(kg K)", "gas constant of air"))
    T_atm: float = field(default=293.0, metadata=_doc("K", "air temperature, Eqs. (1)-(4)"))
    V0: float = field(
        default=2.8e-4, metadata=_doc("m^3", "every chamber volume at x0, dead volume included")
    )
    kappa: float = field(default=1.4, metadata=_doc("-", "specific heat ratio"))
    x0: float = field(
        default=0.143, metadata=_doc("m", "operating point; the paper's text swaps the units")
    )
    F0: float = field(default=0.0, metadata=_doc("N", "force at the operating point"))

    def _check(self) -> None:
        self._positive("A1", "A2", "k_p0", "k_qa", "k_qb", "L", "M", "P10", "P20")
        self._positive("R", "T_atm", "V0")
        self._non_negative("B", "F_c")
        _require(
            "paper", "A2", self.A2, self.A2 < self.A1, f"< A1 = {self.A1!r} (single-rod cylinder)"
        )
        _require("paper", "kappa", self.kappa, 1.0 <= self.kappa <= 5.0 / 3.0, "in [1, 5/3]")
        _require("paper", "x0", self.x0, 0.0 < self.x0 < self.L, f"in (0, L = {self.L!r}) m")
        # Chamber volumes V_a1 = V0 - A1 (x - x0), ... must stay positive over the stroke.
        worst = min(
            self.V0 - self.A1 * (self.L - self.x0),
            self.V0 - self.A2 * (self.L - self.x0),
            self.V0 - self.A1 * self.x0,
            self.V0 - self.A2 * self.x0,
        )
        _require(
            "paper",
            "V0",
            self.V0,
            worst > 0.0,
            f"> {self.V0 - worst:.4g} m^3 so that every chamber volume stays positive "
            "over the stroke",
        )

    # Derived quantities of Eq. (11).
    @property
    def eta(self) -> float:
        """eta = kappa R T_atm / V0 [Pa/kg], Eq. (11)."""
        return self.kappa * self.R * self.T_atm / self.V0

    @property
    def K_E(self) -> float:
        """Pneumatic stiffness K_E = kappa (A1^2 P10 + A2^2 P20) / V0 [N/m], Eq. (11)."""
        return self.kappa * (self.A1**2 * self.P10 + self.A2**2 * self.P20) / self.V0


@dataclass(frozen=True)
class DesignParams(_Table):
    """Design gains of Eqs. (28) and (31) (table ``[design]``)."""

    TABLE = "design"
    K_PF: float = field(default=0.0125, metadata=_doc("V/N", "force gain, Eq. (28)"))
    K_PX: float = field(default=200.0, metadata=_doc("V/m", "position gain, Eq. (28)"))
    omega_f: float = field(default=40.0, metadata=_doc("rad/s", "corner of C_f, Eq. (31)"))

    def _check(self) -> None:
        self._positive("K_PF", "K_PX", "omega_f")


@dataclass(frozen=True)
class SupplyParams(_Table):
    """Air supply and exhaust (table ``[supply]``), virtual rig only."""

    TABLE = "supply"
    P_s: float = field(
        default=4.9e5,
        metadata=_doc(
            "Pa",
            "supply pressure, absolute. ASSUMPTION: not in the paper. With a symmetric valve and "
            "b = 0.3 the supply->chamber gain at P10 equals the chamber->exhaust gain at P20 only "
            "near 4.8-5 bar abs, and the centre-leak equilibrium then lands between P10 and P20",
        ),
    )
    P_atm: float = field(default=1.013e5, metadata=_doc("Pa", "exhaust (atmospheric) pressure"))

    def _check(self) -> None:
        self._positive("P_atm")
        _require("supply", "P_s", self.P_s, self.P_s > self.P_atm, f"> P_atm = {self.P_atm!r} Pa")


@dataclass(frozen=True)
class ValveParams(_Table):
    """Proportional 5/3 flow valves, MPYE-5 class (table ``[valve]``).

    The sonic conductances are not set here: the virtual rig calibrates them so that its
    linearization at the operating point reproduces Table 1's k_qa, k_qb and k_p0
    (see :func:`pneutrack.plant.calibrate_valves`).
    """

    TABLE = "valve"
    u_max: float = field(default=5.0, metadata=_doc("V", "command limit about the 5 V centre"))
    bandwidth_hz: float = field(
        default=100.0,
        metadata=_doc("Hz", "spool natural frequency. ASSUMPTION: MPYE-class data, ~100 Hz"),
    )
    damping: float = field(default=0.7, metadata=_doc("-", "spool damping ratio. ASSUMPTION"))
    dead_band: float = field(
        default=0.0,
        metadata=_doc(
            "V",
            "half-width of the spool overlap about centre in which the main orifices stay shut. "
            "ASSUMPTION: 0, MPYE valves are zero-lap; a dead band removes the small-signal flow "
            "gain at centre, so the rig linearization then no longer matches Table 1",
        ),
    )
    b: float = field(default=0.3, metadata=_doc("-", "critical pressure ratio, ISO 6358"))
    laminar_ratio: float = field(
        default=0.995,
        metadata=_doc("-", "pressure ratio above which the flow is linearized (laminar), ISO 6358"),
    )

    def _check(self) -> None:
        self._positive("u_max", "bandwidth_hz", "damping")
        self._non_negative("dead_band")
        _require(
            "valve",
            "dead_band",
            self.dead_band,
            self.dead_band < self.u_max,
            f"< u_max = {self.u_max!r} V",
        )
        _require("valve", "b", self.b, 0.0 < self.b < 1.0, "in (0, 1)")
        _require(
            "valve",
            "laminar_ratio",
            self.laminar_ratio,
            self.b < self.laminar_ratio < 1.0,
            f"in (b = {self.b!r}, 1)",
        )


@dataclass(frozen=True)
class FrictionParams(_Table):
    """Stribeck friction with stiction, virtual rig only (table ``[friction]``).

    F_fric = B v + (F_c + (F_s - F_c) exp(-(v/v_s)^2)) sgn(v) while sliding; while stuck
    the friction balances the driving force up to the breakaway force F_s.
    """

    TABLE = "friction"
    F_s: float = field(
        default=50.0,
        metadata=_doc("N", "breakaway (static) force. ASSUMPTION: 40-70 N, typical of seals"),
    )
    v_s: float = field(
        default=0.01, metadata=_doc("m/s", "Stribeck velocity. ASSUMPTION: 5-25 mm/s typical")
    )

    def _check(self) -> None:
        self._non_negative("F_s")
        self._positive("v_s")


@dataclass(frozen=True)
class SensorParams(_Table):
    """Sensors, A/D and D/A (table ``[sensors]``).

    Counts map linearly onto the ranges: value = min + counts (max - min) / (2^bits - 1).
    """

    TABLE = "sensors"
    INTEGER_FIELDS = ("x_bits", "F_bits", "da_bits")
    x_min: float = field(default=0.0, metadata=_doc("m", "potentiometer reading at count 0"))
    x_max: float = field(default=0.3, metadata=_doc("m", "potentiometer reading at full scale"))
    x_bits: int = field(default=12, metadata=_doc("bit", "A/D resolution of x (paper: 12)"))
    x_noise: float = field(
        default=2.0e-5, metadata=_doc("m", "potentiometer noise, std. ASSUMPTION: 0.02 mm")
    )
    F_min: float = field(
        default=-1000.0,
        metadata=_doc("N", "load-cell reading at count 0. ASSUMPTION: 100 kgf cell"),
    )
    F_max: float = field(default=1000.0, metadata=_doc("N", "load-cell reading at full scale"))
    F_bits: int = field(default=12, metadata=_doc("bit", "A/D resolution of F (paper: 12)"))
    F_noise: float = field(default=1.0, metadata=_doc("N", "load-cell noise, std. ASSUMPTION"))
    da_bits: int = field(default=12, metadata=_doc("bit", "D/A resolution (paper: 12)"))
    da_min: float = field(default=0.0, metadata=_doc("V", "D/A output at count 0"))
    da_max: float = field(default=10.0, metadata=_doc("V", "D/A output at full scale"))

    def _check(self) -> None:
        for n in ("x_bits", "F_bits", "da_bits"):
            v = getattr(self, n)
            _require("sensors", n, v, 1 <= v <= 24, "an integer in [1, 24]")
        for lo, hi in (("x_min", "x_max"), ("F_min", "F_max"), ("da_min", "da_max")):
            _require(
                "sensors", hi, getattr(self, hi), getattr(self, hi) > getattr(self, lo), f"> {lo}"
            )
        self._non_negative("x_noise", "F_noise")

    def lsb(self, channel: str) -> float:
        """Size of one count of ``channel`` ('x', 'F' or 'da') in SI units."""
        lo, hi, bits = (
            getattr(self, f"{channel}_min"),
            getattr(self, f"{channel}_max"),
            getattr(self, f"{channel}_bits"),
        )
        return float((hi - lo) / (2**bits - 1))


@dataclass(frozen=True)
class TimingParams(_Table):
    """Sampling (table ``[timing]``)."""

    TABLE = "timing"
    INTEGER_FIELDS = ("substeps", "delay_samples")
    Ts: float = field(default=1e-3, metadata=_doc("s", "control sampling period (1 kHz)"))
    substeps: int = field(
        default=2,
        metadata=_doc(
            "-",
            "RK4 steps of the plant per control sample; 2 (0.5 ms) is the largest step that "
            "keeps the rig's closed-loop response within 0.1 % of a ten times finer step "
            "(benchmarks/bench_sim.py, tests/test_sim.py)",
        ),
    )
    delay_samples: int = field(
        default=0, metadata=_doc("-", "computation delay of the virtual rig, 0 or 1 sample")
    )

    def _check(self) -> None:
        _require("timing", "Ts", self.Ts, 1e-5 <= self.Ts <= 0.1, "in [1e-5, 0.1] s")
        _require("timing", "substeps", self.substeps, 1 <= self.substeps <= 1000, "in [1, 1000]")
        _require(
            "timing", "delay_samples", self.delay_samples, self.delay_samples in (0, 1), "0 or 1"
        )


@dataclass(frozen=True)
class SafetyParams(_Table):
    """Interlocks of the real-time loop (table ``[safety]``)."""

    TABLE = "safety"
    INTEGER_FIELDS = ("watchdog_missed", "stuck_samples")
    x_soft_min: float = field(default=0.01, metadata=_doc("m", "soft lower position limit"))
    x_soft_max: float = field(default=0.29, metadata=_doc("m", "soft upper position limit"))
    F_limit: float = field(default=900.0, metadata=_doc("N", "|F| above which the loop trips"))
    watchdog_missed: int = field(
        default=10, metadata=_doc("-", "consecutive missed deadlines that trip the watchdog")
    )
    stuck_samples: int = field(
        default=500,
        metadata=_doc("-", "samples of a bit-identical sensor reading that count as stuck"),
    )
    ref_rate_x: float = field(
        default=2.0, metadata=_doc("m/s", "rate limit applied to the position reference")
    )
    ref_rate_F: float = field(
        default=2.0e5, metadata=_doc("N/s", "rate limit applied to the force reference")
    )

    def _check(self) -> None:
        _require(
            "safety",
            "x_soft_max",
            self.x_soft_max,
            self.x_soft_max > self.x_soft_min,
            "> x_soft_min",
        )
        self._positive("F_limit", "watchdog_missed", "stuck_samples", "ref_rate_x", "ref_rate_F")


_TABLES: dict[str, type[_Table]] = {
    "paper": PaperParams,
    "design": DesignParams,
    "supply": SupplyParams,
    "valve": ValveParams,
    "friction": FrictionParams,
    "sensors": SensorParams,
    "timing": TimingParams,
    "safety": SafetyParams,
}


@dataclass(frozen=True)
class RigParams:
    """A complete, validated rig: one attribute per TOML table.

    Cross-table checks (soft limits inside the stroke, breakaway above Coulomb friction,
    supply above the operating pressures, sensor ranges covering the stroke) run here.
    Build variants with :func:`dataclasses.replace` or :meth:`with_overrides`.
    """

    paper: PaperParams = field(default_factory=PaperParams)
    design: DesignParams = field(default_factory=DesignParams)
    supply: SupplyParams = field(default_factory=SupplyParams)
    valve: ValveParams = field(default_factory=ValveParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    timing: TimingParams = field(default_factory=TimingParams)
    safety: SafetyParams = field(default_factory=SafetyParams)

    def __post_init__(self) -> None:
        p = self.paper
        _require(
            "friction",
            "F_s",
            self.friction.F_s,
            self.friction.F_s >= p.F_c,
            f">= [paper] F_c = {p.F_c!r} N",
        )
        top = max(p.P10, p.P20)
        _require(
            "supply", "P_s", self.supply.P_s, self.supply.P_s > top, f"> max(P10, P20) = {top!r} Pa"
        )
        low = min(p.P10, p.P20)
        _require(
            "supply",
            "P_atm",
            self.supply.P_atm,
            self.supply.P_atm < low,
            f"< min(P10, P20) = {low!r} Pa",
        )
        s = self.safety
        _require(
            "safety",
            "x_soft_min",
            s.x_soft_min,
            0.0 <= s.x_soft_min < p.x0,
            f"in [0, x0 = {p.x0!r}) m",
        )
        _require(
            "safety",
            "x_soft_max",
            s.x_soft_max,
            p.x0 < s.x_soft_max <= p.L,
            f"in (x0 = {p.x0!r}, L = {p.L!r}] m",
        )
        sn = self.sensors
        _require(
            "sensors",
            "x_min",
            sn.x_min,
            sn.x_min <= 0.0,
            "<= 0 m (the range must cover the stroke)",
        )
        _require(
            "sensors",
            "x_max",
            sn.x_max,
            sn.x_max >= p.L,
            f">= L = {p.L!r} m (the range must cover the stroke)",
        )
        _require("sensors", "F_min", sn.F_min, sn.F_min < p.F0, f"< F0 = {p.F0!r} N")
        _require("sensors", "F_max", sn.F_max, sn.F_max > p.F0, f"> F0 = {p.F0!r} N")
        _require(
            "safety",
            "F_limit",
            s.F_limit,
            s.F_limit <= max(-sn.F_min, sn.F_max),
            "<= the load-cell range",
        )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], base: RigParams | None = None) -> RigParams:
        """Build a rig from nested tables (as parsed from TOML), overriding ``base``.

        Raises
        ------
        ParameterError
            Unknown table or key, wrong type, or non-physical value.
        """
        base = base if base is not None else cls()
        updates: dict[str, _Table] = {}
        for tname, tvalue in data.items():
            if tname not in _TABLES:
                raise ParameterError(
                    f"unknown rig table [{tname}]: allowed {', '.join(sorted(_TABLES))}"
                )
            if not isinstance(tvalue, Mapping):
                raise ParameterError(f"rig table [{tname}] must be a table of key = value pairs")
            current = getattr(base, tname)
            known = {f.name for f in fields(current)}
            for key in tvalue:
                if key not in known:
                    raise ParameterError(
                        f"unknown key [{tname}] {key}: allowed {', '.join(sorted(known))}"
                    )
            updates[tname] = replace(current, **dict(tvalue))
        return replace(base, **cast(dict[str, Any], updates))

    def with_overrides(self, **tables: Mapping[str, Any]) -> RigParams:
        """Return a copy with ``table={key: value}`` overrides, validated."""
        return RigParams.from_mapping(tables, base=self)

    def to_dict(self) -> dict[str, dict[str, float | int | bool]]:
        """Every table as plain dicts (JSON/TOML ready, SI units)."""
        return {name: asdict(getattr(self, name)) for name in _TABLES}


def read_toml(path: str | Path, label: str, error: type[Exception]) -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file raises ``error``.

    Messages read "<label> 'PATH' not found / cannot be read: ... / is not valid TOML: ...".
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{label} {str(p)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{label} {str(p)!r} cannot be read: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{label} {str(p)!r} is not valid TOML: {exc}") from None


def load_rig(path: str | Path | None) -> RigParams:
    """Read a TOML rig file on top of the defaults (``None`` gives the defaults).

    Raises
    ------
    ParameterError
        The file is missing or unreadable, is not valid TOML, or holds a bad key or value.
    """
    if path is None:
        return RigParams()
    p = Path(path)
    data = read_toml(p, "rig file", ParameterError)
    try:
        return RigParams.from_mapping(data)
    except ParameterError as exc:
        raise ParameterError(f"rig file {str(p)!r}: {exc}") from None


def _toml_value(v: float | int | bool) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def rig_to_toml(rig: RigParams) -> str:
    """Serialize every table of ``rig`` as TOML that :func:`load_rig` reads back exactly."""
    lines: list[str] = []
    for name, table in rig.to_dict().items():
        lines.append(f"[{name}]")
        for key, value in table.items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)
