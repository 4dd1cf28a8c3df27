"""Which column of a file holds which measured quantity, and in which unit.

The ``--columns`` syntax is comma-separated ``key=column[:unit]`` items::

    t=time:ms,x_meas=pos:mm,F_meas=force:kN,u_a=ua:V,u_b=ub:mV,P_a1=p1:bar_g

A key left out is looked for under its own name in SI units (:data:`KEYS`). The unit is
what follows the last ``:``; a column's name cannot hold a comma.

Conversions to SI (``value`` as written in the file)::

    SI = value / d          d = 1000 (ms, mm, mV), 1e6 (us, um), 100 (cm)
    SI = value * m          m = 1000 (kN, kPa), 1e5 (bar), 1e6 (MPa), 6894.757293168361 (psi)
    SI = value * m + p_atm  a gauge pressure (unit name + "_g": bar_g, kPa_g, psi_g, ...)

A divisor or factor that is an integer is applied as one division or multiplication, so
the result is the correctly rounded SI value (143 mm is exactly ``float("0.143")`` m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pneutrack._types import Array
from pneutrack.errors import ParameterError

__all__ = [
    "KEYS",
    "REQUIRED",
    "PRESSURES",
    "REFERENCES",
    "QUANTITY",
    "SI_UNIT",
    "UNITS",
    "PSI",
    "Unit",
    "unit",
    "Column",
    "ColumnMap",
    "parse_columns",
]

KEYS: tuple[str, ...] = (
    "t", "u_a", "u_b", "x_meas", "F_meas", "P_a1", "P_a2", "P_b1", "P_b2", "F_ref", "x_ref",
)  # fmt: skip
"""The quantities a measured log may hold, under the names of a pneutrack log."""
REQUIRED: tuple[str, ...] = ("t", "u_a", "u_b", "x_meas", "F_meas")
"""The quantities every measured log must hold."""
PRESSURES: tuple[str, ...] = ("P_a1", "P_a2", "P_b1", "P_b2")
"""The four chamber pressures (absolute), read only on request and only all four."""
REFERENCES: tuple[str, ...] = ("F_ref", "x_ref")
"""The references, for overlays only."""

QUANTITY: dict[str, str] = {
    "t": "time", "u_a": "voltage", "u_b": "voltage", "x_meas": "position", "F_meas": "force",
    **{k: "pressure" for k in PRESSURES}, "F_ref": "force", "x_ref": "position",
}  # fmt: skip
"""The physical quantity of each key."""

SI_UNIT: dict[str, str] = {
    "time": "s", "position": "m", "force": "N", "voltage": "V", "pressure": "Pa",
}  # fmt: skip
"""The SI unit of each quantity: the unit of a column given without one."""

PSI = 6894.757293168361
"""One pound-force per square inch [Pa]: 0.45359237 kg * 9.80665 m/s^2 / (0.0254 m)^2."""

UNITS: dict[str, dict[str, tuple[float, float]]] = {
    "time": {"s": (1.0, 1.0), "ms": (1.0, 1e3), "us": (1.0, 1e6)},
    "position": {"m": (1.0, 1.0), "mm": (1.0, 1e3), "cm": (1.0, 1e2), "um": (1.0, 1e6)},
    "force": {"N": (1.0, 1.0), "kN": (1e3, 1.0)},
    "voltage": {"V": (1.0, 1.0), "mV": (1.0, 1e3)},
    "pressure": {
        "Pa": (1.0, 1.0), "kPa": (1e3, 1.0), "bar": (1e5, 1.0), "MPa": (1e6, 1.0),
        "psi": (PSI, 1.0),
    },
}  # fmt: skip
"""Units per quantity: name -> (m, d), SI = value * m / d. Pressures are absolute; each
pressure unit with ``_g`` appended is the same unit as a gauge pressure."""

_GAUGE = "_g"


@dataclass(frozen=True)
class Unit:
    """One unit of one quantity: ``SI = value * mul / div`` (``+ p_atm`` when ``gauge``)."""

    name: str
    quantity: str
    mul: float
    div: float
    gauge: bool = False

    def to_si(self, value: Array, p_atm: float) -> Array:
        """``value`` in this unit -> SI (absolute pressure for a gauge unit, ``p_atm`` [Pa])."""
        out = value
        if self.div != 1.0:
            out = out / self.div
        if self.mul != 1.0:
            out = out * self.mul
        if self.gauge:
            out = out + p_atm
        return out

    def from_si(self, value: Array, p_atm: float) -> Array:
        """SI ``value`` -> this unit (the inverse of :meth:`to_si`)."""
        out = value - p_atm if self.gauge else value
        if self.mul != 1.0:
            out = out / self.mul
        if self.div != 1.0:
            out = out * self.div
        return out


def _names(quantity: str) -> list[str]:
    names = list(UNITS[quantity])
    if quantity == "pressure":
        names += [n + _GAUGE for n in UNITS[quantity]]
    return names


def unit(key: str, name: str) -> Unit:
    """The unit ``name`` of the quantity of ``key`` (an empty name: the SI unit).

    Raises
    ------
    ParameterError
        ``key`` is not one of :data:`KEYS`, or ``name`` is no unit of its quantity (the
        message lists the units that are, and says when ``name`` is a unit of another
        quantity or differs from one only in case).
    """
    if key not in QUANTITY:
        raise ParameterError(f"unknown key {key!r}: keys are {', '.join(KEYS)}")
    q = QUANTITY[key]
    if not name:
        name = SI_UNIT[q]
    base, gauge = (name[: -len(_GAUGE)], True) if name.endswith(_GAUGE) else (name, False)
    if gauge and q != "pressure":
        base = ""  # only a pressure has a gauge form
    if base in UNITS[q]:
        mul, div = UNITS[q][base]
        return Unit(name, q, mul, div, gauge)
    allowed = ", ".join(_names(q))
    other = [o for o in UNITS if o != q and name in _names(o)]
    if other:
        raise ParameterError(f"unit {name!r} is a {other[0]} unit: {key} is a {q}, in {allowed}")
    near = [n for n in _names(q) if n.lower() == name.lower()]
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    raise ParameterError(f"unit {name!r} of {key} is not known{hint}: a {q} is in {allowed}")


@dataclass(frozen=True)
class Column:
    """Where the file holds one quantity.

    Attributes
    ----------
    key : str
        One of :data:`KEYS`.
    name : str
        The column's name in the file's header.
    unit : str
        The unit of its numbers (one of :data:`UNITS` for the key's quantity, or a gauge
        pressure unit); an empty string is the SI unit.
    """

    key: str
    name: str
    unit: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "unit", unit(self.key, self.unit).name)  # "" -> SI
        if not self.name or self.name != self.name.strip() or "\n" in self.name:
            raise ParameterError(
                f"column name {self.name!r} of {self.key}: must be non-empty, without "
                "surrounding blanks or a line break"
            )

    @property
    def si(self) -> Unit:
        """The :class:`Unit` of this column."""
        return unit(self.key, self.unit)

    def item(self) -> str:
        """This column in the ``--columns`` syntax, ``key=name:unit``."""
        return f"{self.key}={self.name}:{self.unit}"


@dataclass(frozen=True)
class ColumnMap:
    """The columns of a file, by key; a key not given is its own name in SI units.

    Built by :func:`parse_columns` from the ``--columns`` syntax or directly from
    :class:`Column` s; ``ColumnMap()`` is the pneutrack log's own naming.

    Raises
    ------
    ParameterError
        A key given twice, or one column given for two keys.
    """

    columns: tuple[Column, ...] = ()
    _by_key: dict[str, Column] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        by_key: dict[str, Column] = {}
        for c in self.columns:
            if c.key in by_key:
                raise ParameterError(f"key {c.key!r} given twice")
            by_key[c.key] = c
        object.__setattr__(self, "_by_key", by_key)
        seen: dict[str, str] = {}
        for key in KEYS:
            name = self[key].name
            if name in seen:
                raise ParameterError(f"column {name!r} given for both {seen[name]} and {key}")
            seen[name] = key

    def given(self, key: str) -> bool:
        """Whether ``key`` was given (not left to its own name in SI units)."""
        return key in self._by_key

    def __getitem__(self, key: str) -> Column:
        """The column of ``key``: as given, or the key's own name in SI units."""
        c = self._by_key.get(key)
        if c is not None:
            return c
        if key not in QUANTITY:
            raise ParameterError(f"unknown key {key!r}: keys are {', '.join(KEYS)}")
        return Column(key, key, SI_UNIT[QUANTITY[key]])

    def spec(self) -> str:
        """The ``--columns`` text of the columns given (:func:`parse_columns` reads it back)."""
        return ",".join(c.item() for c in self.columns)


def parse_columns(spec: str) -> ColumnMap:
    """Read the ``--columns`` syntax: comma-separated ``key=column[:unit]`` items.

    Parameters
    ----------
    spec : str
        E.g. ``"t=time:ms,x_meas=pos:mm,F_meas=force:kN,u_a=ua,u_b=ub:mV,P_a1=p1:bar"``.
        Keys are :data:`KEYS`; units are those of :data:`UNITS` for the key's quantity
        (a pressure unit with ``_g`` appended is a gauge pressure); without a unit, SI.
        Blanks around keys, names and units are ignored.

    Returns
    -------
    ColumnMap
        The columns given; keys left out keep their own names, SI.

    Raises
    ------
    ParameterError
        One line naming the item: not ``key=column[:unit]``, an unknown key, an unknown
        unit or one of another quantity (``x_meas=pos:kN``), a key given twice, one
        column given for two keys, an empty spec or item.
    """
    if not spec.strip():
        raise ParameterError("--columns is empty: give key=column[:unit] items, e.g. t=time:ms")
    columns: list[Column] = []
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            raise ParameterError(f"--columns {spec!r}: an empty item (two commas in a row?)")
        key, eq, rest = (s.strip() for s in item.partition("="))
        if not eq or not key:
            raise ParameterError(f"--columns item {item!r}: not key=column[:unit]")
        name, colon, unit_name = (s.strip() for s in rest.rpartition(":"))
        if not colon:
            name, unit_name = unit_name, ""
        if not name:
            raise ParameterError(f"--columns item {item!r}: no column name after '='")
        if colon and not unit_name:
            raise ParameterError(f"--columns item {item!r}: no unit after ':'")
        if any(c.key == key for c in columns):
            raise ParameterError(f"--columns item {item!r}: key {key!r} given twice")
        try:
            columns.append(Column(key, name, unit(key, unit_name).name))
        except ParameterError as exc:
            raise ParameterError(f"--columns item {item!r}: {exc}") from None
    try:
        return ColumnMap(tuple(columns))
    except ParameterError as exc:
        raise ParameterError(f"--columns {spec!r}: {exc}") from None
