"""Catalogue data of a rig: the options, their units, and the validated :class:`Catalogue`.

References
----------
Paper, Table 1 and Eqs. (1)-(11).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from pneutrack import iso6358
from pneutrack.catalogue.flows import LAMINAR_RATIO, conductance_from_flow, nominal_flow
from pneutrack.errors import ParameterError
from pneutrack.params import PaperParams, SupplyParams, ValveParams, read_toml

__all__ = [
    "LEAKAGE_FRACTION",
    "REQUIRED",
    "GROUPS",
    "Spec",
    "SPECS",
    "Catalogue",
    "parse_quantity",
    "show",
    "catalogue_from_inputs",
    "read_catalogue",
]

# ASSUMPTION (docs/rig-new.md): we found no centre-leakage figure for MPYE-class valves in
# FESTO's published data. This fraction of the nominal flow is the blocked-port leakage
# that reproduces Table 1's k_p0 = 3.09e-9 (kg/s)/Pa with the paper's hardware (SMC 40 mm
# bore, 12 mm rod, 300 mm stroke; MPYE-5 valves of 700 and 350 l/min; 3.85 bar gauge supply,
# b = 0.3): the catalogue tests recompute it.
LEAKAGE_FRACTION = 0.1413

GROUPS = ("cylinders", "valves", "supply and air", "friction", "sensors", "safety")


@dataclass(frozen=True)
class Spec:
    """One catalogue datum: its key (TOML) and option (``--key-name``), unit kind and help.

    The first unit of :data:`_UNITS` of ``kind`` is the default unit: a bare number is
    read in it, and messages show values in it.
    """

    name: str
    kind: str
    group: str
    help: str
    integer: bool = False

    @property
    def option(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def unit(self) -> str:
        """The default unit ("" for a pure number)."""
        return _UNITS[self.kind][0].name

    @property
    def units(self) -> tuple[str, ...]:
        """Every unit the datum may be given in."""
        return tuple(u.name for u in _UNITS[self.kind] if u.name)


@dataclass(frozen=True)
class _Unit:
    """A unit: SI value = value mul / div (two factors, so that 143 mm is exactly 0.143 m);
    ``absolute`` is False for a gauge pressure, which gets the atmosphere added."""

    name: str
    mul: float
    div: float = 1.0
    absolute: bool = True


_GAUGE = False  # absolute=_GAUGE: a gauge pressure
_UNITS: dict[str, tuple[_Unit, ...]] = {
    "length": (_Unit("mm", 1, 1e3), _Unit("cm", 1, 1e2), _Unit("m", 1)),
    "volume": (_Unit("cm^3", 1, 1e6), _Unit("ml", 1, 1e6), _Unit("l", 1, 1e3), _Unit("m^3", 1)),
    "flow": (_Unit("l/min", 1, 6e4), _Unit("l/s", 1, 1e3), _Unit("m^3/s", 1)),
    "conductance": (
        _Unit("l/(s bar)", 1, 1e8),
        _Unit("dm^3/(s bar)", 1, 1e8),
        _Unit("m^3/(s Pa)", 1),
    ),
    "mass": (_Unit("kg", 1), _Unit("g", 1, 1e3)),
    "force": (_Unit("N", 1), _Unit("kN", 1e3)),
    "damping": (_Unit("N/(m/s)", 1), _Unit("N s/m", 1)),
    "temperature": (_Unit("K", 1),),
    "ratio": (_Unit("", 1), _Unit("-", 1)),
    "bits": (_Unit("bit", 1),),
    "gauge pressure": (
        _Unit("bar gauge", 1e5, absolute=_GAUGE),
        _Unit("bar", 1e5, absolute=_GAUGE),
        _Unit("barg", 1e5, absolute=_GAUGE),
        _Unit("kPa", 1e3, absolute=_GAUGE),
        _Unit("MPa", 1e6, absolute=_GAUGE),
        _Unit("bar abs", 1e5),
        _Unit("bara", 1e5),
        _Unit("Pa abs", 1),
    ),
    "pressure": (_Unit("bar abs", 1e5), _Unit("bar", 1e5), _Unit("kPa", 1e3), _Unit("Pa", 1)),
}

SPECS: tuple[Spec, ...] = (
    Spec("bore", "length", "cylinders", "bore D of both cylinders (required)"),
    Spec("rod", "length", "cylinders", "rod diameter d of both cylinders (required)"),
    Spec("stroke", "length", "cylinders", "stroke L (required)"),
    Spec(
        "dead_volume",
        "volume",
        "cylinders",
        "dead volume Vd per chamber at its end stop, tubing and fittings to the valve "
        "included (required)",
    ),
    Spec("x0", "length", "cylinders", "operating position x0 (default: mid-stroke L/2)"),
    Spec("mass", "mass", "cylinders", "moving mass M: both pistons, rods and the load (required)"),
    Spec("f0", "force", "cylinders", "force F0 of Eq. (6) at the operating point (default 0)"),
    Spec(
        "flow_a",
        "flow",
        "valves",
        "standard nominal flow of valve a (force cylinder), ANR, at 6 -> 5 bar gauge "
        "(ISO 6358), e.g. 700 for an MPYE-5-1/8-HF (this or --conductance-a required)",
    ),
    Spec(
        "flow_b",
        "flow",
        "valves",
        "standard nominal flow of valve b (position cylinder), as --flow-a "
        "(this or --conductance-b required)",
    ),
    Spec("conductance_a", "conductance", "valves", "sonic conductance C of valve a, ISO 6358"),
    Spec("conductance_b", "conductance", "valves", "sonic conductance C of valve b, ISO 6358"),
    Spec(
        "critical_ratio",
        "ratio",
        "valves",
        "critical pressure ratio b of both valves, ISO 6358 (default 0.3, MPYE class)",
    ),
    Spec(
        "leakage_a",
        "flow",
        "valves",
        "centre leakage of valve a: the air it consumes, ANR, centred with both ports "
        f"blocked at 6 bar gauge (default ASSUMPTION: {100 * LEAKAGE_FRACTION:.4g} % of "
        "its nominal flow, see docs/rig-new.md)",
    ),
    Spec("leakage_b", "flow", "valves", "centre leakage of valve b, as --leakage-a"),
    Spec(
        "supply",
        "gauge pressure",
        "supply and air",
        "supply pressure, gauge unless the unit says abs (required)",
    ),
    Spec("p_atm", "pressure", "supply and air", "exhaust (atmospheric) pressure (default 1.013)"),
    Spec("temperature", "temperature", "supply and air", "air temperature T (default 293)"),
    Spec("kappa", "ratio", "supply and air", "specific heat ratio of air (default 1.4)"),
    Spec(
        "coulomb_friction",
        "force",
        "friction",
        "Coulomb friction F_c of both cylinders together (default: pneutrack's, "
        "30 N sqrt(A1 / 1.26e-3), Table 1's assumption scaled with the bore)",
    ),
    Spec(
        "breakaway_friction",
        "force",
        "friction",
        "breakaway force F_s of both cylinders (default: pneutrack's, 5/3 F_c)",
    ),
    Spec(
        "viscous_friction",
        "damping",
        "friction",
        "viscous friction B of Eq. (5) (default: Table 1's 223)",
    ),
    Spec("x_min", "length", "sensors", "position sensor reading at count 0"),
    Spec("x_max", "length", "sensors", "position sensor reading at full scale"),
    Spec("x_bits", "bits", "sensors", "A/D resolution of the position", integer=True),
    Spec("load_cell", "force", "sensors", "load-cell capacity: the range is -capacity..+capacity"),
    Spec("force_bits", "bits", "sensors", "A/D resolution of the force", integer=True),
    Spec("da_bits", "bits", "sensors", "D/A resolution of the valve commands", integer=True),
    Spec("soft_min", "length", "safety", "soft lower position limit of the real-time loop"),
    Spec("soft_max", "length", "safety", "soft upper position limit of the real-time loop"),
    Spec("force_limit", "force", "safety", "|F| above which the real-time loop trips"),
)
_SPEC = {s.name: s for s in SPECS}
REQUIRED = ("bore", "rod", "stroke", "dead_volume", "mass", "supply")


#: Largest magnitude of any datum in SI units, far beyond any pneumatic rig.
MAX_SI = 1e9


def _norm(unit: str) -> str:
    return "".join(unit.split()).replace("*", "").replace("\u00b7", "").lower()


def parse_quantity(spec: Spec, raw: object) -> tuple[float, bool]:
    """``raw`` (a number in the default unit, or text "VALUE [UNIT]") in SI units.

    Returns ``(value, absolute)``; ``absolute`` is False for a gauge pressure.

    Raises
    ------
    ParameterError
        Not a finite number, an unknown unit, or not an integer where one is needed.
    """
    if isinstance(raw, bool) or not isinstance(raw, int | float | str):
        raise ParameterError(f"{raw!r}: must be a number or text 'VALUE UNIT'")
    if isinstance(raw, str):
        text = raw.strip()
        cut = len(text)
        while cut > 0:
            try:
                value = float(text[:cut])
            except ValueError:
                cut -= 1
                continue
            break
        else:
            raise ParameterError(f"{raw!r} is not a number")
        unit = text[cut:].strip()
    else:
        value, unit = float(raw), ""
    if not math.isfinite(value):
        raise ParameterError(f"{raw!r}: must be finite")
    choices = _UNITS[spec.kind]
    if unit:
        match = [c for c in choices if _norm(c.name) == _norm(unit)]
        if not match:
            allowed = ", ".join(spec.units) if spec.unit else "none, a pure number"
            raise ParameterError(f"{raw!r}: unknown unit {unit!r} (allowed {allowed})")
        chosen = match[0]
    else:
        chosen = choices[0]
    if spec.integer and not float(value).is_integer():
        raise ParameterError(f"{raw!r}: must be an integer")
    si = value * chosen.mul / chosen.div
    if abs(si) > MAX_SI:  # 1e300 mm overflowed the derivation (a traceback)
        u = choices[0]
        limit = MAX_SI * u.div / u.mul
        raise ParameterError(
            f"{raw!r}: allowed |value| <= {limit:g}{' ' if u.name else ''}{u.name} "
            "(plausibility bound)"
        )
    return si, chosen.absolute


def show(name: str, value: float) -> str:
    """``--option VALUE UNIT`` of an SI value, in the option's default unit (an absolute
    pressure in bar abs)."""
    spec = _SPEC[name]
    if spec.kind == "gauge pressure":
        return f"{spec.option} {value / 1e5:.6g} bar abs"
    u = _UNITS[spec.kind][0]
    return f"{spec.option} {value * u.div / u.mul:.6g}{' ' if u.name else ''}{u.name}"


@dataclass(frozen=True)
class Catalogue:
    """Catalogue data of a rig, SI units; ``None`` means "not given: derive or default".

    Pressures are absolute [Pa]; flows are ANR volume flows [m^3/s] (ISO 6358 reference
    atmosphere, density :data:`pneutrack.iso6358.RHO0`); conductances [m^3/(s Pa)]. Each
    valve needs its nominal flow or its sonic conductance. The options and their units are
    :data:`SPECS`.

    Raises
    ------
    ParameterError
        A value is non-physical; the message names the options (``--rod 45 mm >= --bore
        40 mm``).
    """

    bore: float
    rod: float
    stroke: float
    dead_volume: float
    mass: float
    supply: float
    x0: float | None = None
    f0: float = 0.0
    flow_a: float | None = None
    flow_b: float | None = None
    conductance_a: float | None = None
    conductance_b: float | None = None
    critical_ratio: float = ValveParams.b
    leakage_a: float | None = None
    leakage_b: float | None = None
    p_atm: float = SupplyParams.P_atm
    temperature: float = PaperParams.T_atm
    kappa: float = PaperParams.kappa
    coulomb_friction: float | None = None
    breakaway_friction: float | None = None
    viscous_friction: float | None = None
    x_min: float | None = None
    x_max: float | None = None
    x_bits: int | None = None
    load_cell: float | None = None
    force_bits: int | None = None
    da_bits: int | None = None
    soft_min: float | None = None
    soft_max: float | None = None
    force_limit: float | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ParameterError(f"{_SPEC[f.name].option} {v!r}: must be a finite number")
            if _SPEC[f.name].integer:
                if not float(v).is_integer():
                    raise ParameterError(f"{_SPEC[f.name].option} {v!r}: must be an integer")
                object.__setattr__(self, f.name, int(v))
        self._check()

    def _positive(self, *names: str) -> None:
        for n in names:
            v = getattr(self, n)
            if v is not None and not v > 0:
                raise ParameterError(f"{show(n, v)}: must be > 0")

    def _check(self) -> None:
        self._positive("bore", "rod", "stroke", "dead_volume", "mass", "temperature")
        self._positive("flow_a", "flow_b", "conductance_a", "conductance_b", "load_cell")
        self._positive("force_limit")
        for n in ("leakage_a", "leakage_b", "coulomb_friction", "breakaway_friction"):
            v = getattr(self, n)
            if v is not None and v < 0:
                raise ParameterError(f"{show(n, v)}: must be >= 0")
        if self.viscous_friction is not None and self.viscous_friction < 0:
            raise ParameterError(f"{show('viscous_friction', self.viscous_friction)}: must be >= 0")
        if self.rod >= self.bore:
            raise ParameterError(f"{show('rod', self.rod)} >= {show('bore', self.bore)}")
        if self.x0 is not None and not 0.0 < self.x0 < self.stroke:
            raise ParameterError(
                f"{show('x0', self.x0)} is outside the stroke (0, {show('stroke', self.stroke)})"
            )
        for v in "ab":
            flow, cond = getattr(self, f"flow_{v}"), getattr(self, f"conductance_{v}")
            if (flow is None) == (cond is None):
                raise ParameterError(
                    f"valve {v}: give one of --flow-{v} and --conductance-{v}"
                    + (", not both" if flow is not None else "")
                )
        lam = LAMINAR_RATIO
        if not 0.0 < self.critical_ratio < lam:
            raise ParameterError(
                f"--critical-ratio {self.critical_ratio!r}: allowed in (0, {lam!r}) "
                "(below the laminar ratio of [valve] laminar_ratio)"
            )
        if not 1.0 <= self.kappa <= 5.0 / 3.0:
            raise ParameterError(f"--kappa {self.kappa!r}: allowed in [1, 5/3]")
        self._positive("p_atm")
        if not self.supply > self.p_atm:
            raise ParameterError(
                f"{show('supply', self.supply)}: must exceed {show('p_atm', self.p_atm)}"
            )
        if self.supply > iso6358.P_SUPPLY_MAX:
            raise ParameterError(
                f"{show('supply', self.supply)}: allowed up to "
                f"{iso6358.P_SUPPLY_MAX / 1e5:g} bar abs, the highest supply of MPYE-class valves"
            )
        f_c, f_s = self.coulomb_friction, self.breakaway_friction
        if f_c is not None and f_s is not None and f_s < f_c:
            raise ParameterError(
                f"{show('breakaway_friction', f_s)} < {show('coulomb_friction', f_c)}"
            )

    # Values with their defaults -------------------------------------------------------
    @property
    def position(self) -> float:
        """x0 [m]: as given, else mid-stroke."""
        return 0.5 * self.stroke if self.x0 is None else self.x0

    @property
    def areas(self) -> tuple[float, float]:
        """(A1, A2) [m^2]: ``pi D^2/4`` and ``pi (D^2 - d^2)/4``."""
        return math.pi * self.bore**2 / 4.0, math.pi * (self.bore**2 - self.rod**2) / 4.0

    def conductance(self, valve: str) -> float:
        """Sonic conductance of valve 'a' or 'b' [m^3/(s Pa)], given or from its nominal flow."""
        c = getattr(self, f"conductance_{valve}")
        if c is not None:
            return float(c)
        return conductance_from_flow(getattr(self, f"flow_{valve}"), self.critical_ratio)

    def leakage(self, valve: str) -> float:
        """Blocked-port centre leakage of valve 'a' or 'b' [m^3/s ANR], given or assumed."""
        q = getattr(self, f"leakage_{valve}")
        if q is not None:
            return float(q)
        return LEAKAGE_FRACTION * nominal_flow(self.conductance(valve), self.critical_ratio)

    def given(self) -> list[tuple[str, float | int]]:
        """(key, SI value) of every datum that is not ``None``, in :data:`SPECS` order."""
        return [(s.name, getattr(self, s.name)) for s in SPECS if getattr(self, s.name) is not None]


def catalogue_from_inputs(
    from_file: dict[str, object], from_flags: dict[str, object], file_label: str = "catalogue"
) -> Catalogue:
    """A :class:`Catalogue` from raw values of a catalogue TOML and of options.

    Keys are :data:`SPECS` names; values are numbers in the default unit or text with a
    unit. Options override the file; an option for a valve's size (``--flow-a`` or
    ``--conductance-a``) replaces both of the file's entries for that valve. A gauge supply
    gets ``p_atm`` added.

    Raises
    ------
    ParameterError
        Unknown key, unreadable value, missing required datum, or a non-physical value.
    """
    for source, label in ((from_file, file_label), (from_flags, "options")):
        for key in source:
            if key not in _SPEC:
                raise ParameterError(
                    f"{label}: unknown key {key!r}: allowed {', '.join(s.name for s in SPECS)}"
                )
    parsed: list[dict[str, tuple[float, bool]]] = []
    for source, where in ((from_file, f"{file_label}:"), (from_flags, "")):
        out = {}
        for k, raw in source.items():
            name = f"{where} {k} =" if where else _SPEC[k].option
            try:
                out[k] = parse_quantity(_SPEC[k], raw)
            except ParameterError as exc:
                raise ParameterError(f"{name} {exc}") from None
        parsed.append(out)
    merged, flags = parsed
    for v in "ab":
        if f"flow_{v}" in flags or f"conductance_{v}" in flags:
            merged.pop(f"flow_{v}", None)
            merged.pop(f"conductance_{v}", None)
    merged.update(flags)
    missing = [k for k in REQUIRED if k not in merged]
    if missing:
        raise ParameterError(
            "missing " + ", ".join(_SPEC[k].option for k in missing) + " (option or catalogue key)"
        )
    values = {k: v for k, (v, _) in merged.items()}
    if not merged["supply"][1]:  # a gauge supply
        values["supply"] += values.get("p_atm", SupplyParams.P_atm)
    return Catalogue(**values)  # type: ignore[arg-type]


def read_catalogue(path: str | Path) -> dict[str, object]:
    """The key = value pairs of a catalogue TOML (one flat table, keys of :data:`SPECS`).

    Raises
    ------
    ParameterError
        The file is missing, unreadable or not valid TOML, or holds a table.
    """
    data = read_toml(path, "catalogue file", ParameterError)
    for key, value in data.items():
        if isinstance(value, dict):
            raise ParameterError(
                f"catalogue file {str(path)!r}: [{key}] is a table; the catalogue is one flat "
                "list of key = value pairs"
            )
    return dict(data)
