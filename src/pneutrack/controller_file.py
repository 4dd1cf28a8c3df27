"""The controller file: one JSON document that carries a sampled controller to another loop.

``pneutrack design --export FILE`` and every run directory (``controller.json`` of
``simulate``, ``run`` and ``reproduce``) write it (:func:`pneutrack.export.controller_document`);
:func:`pneutrack.discrete.load_controller` and ``pneutrack run --controller-file`` read it
back through :func:`read_controller_file`, and ``pneutrack export --format c`` turns it
into C (:mod:`pneutrack.ccode`). The schema, key by key, is ``docs/controller-file.md``.

What one sample of the controller does, from the measured SI values to the voltage handed
to the D/A (the loop of :mod:`pneutrack.sim` and :mod:`pneutrack.rig.loop`)::

    w = (F_ref - F0, x_ref - x0, F - F0, x - x0)          operating_point
    w[0:2] = shape(w[0:2])                                discrete.shaping (when not null)
    v = C xc + D w                                        discrete.C, D
    c = friction(v)                                       discrete.friction_comp (when not null)
    u = clip(c, -u_max, u_max)                            discrete.u_max
    xc <- A xc + B w + L (u - v)                          discrete.A, B, L
    volts = centre + u                                    converters.centre

No valve offset is added: the controller's integral action supplies the command that holds
the operating point (``operating_point.u_hold``, recorded for information). The D/A then
quantizes ``volts`` with ``converters.da_*``; the A/D readings become F and x with
``converters.F_*`` and ``x_*`` (:mod:`pneutrack.sensors`).

Only this module parses the file; every refusal is a :class:`~pneutrack.errors.ParameterError`
of one line naming the key (``discrete.B``) and what is wrong with its value.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from pneutrack._types import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, JSON, METHODS, Array, JsonDict
from pneutrack.errors import DesignError, ParameterError
from pneutrack.friction import FrictionCompensation
from pneutrack.params import RigParams, rig_to_toml
from pneutrack.results import read_json
from pneutrack.sensors import Calibration
from pneutrack.shaping import ReferenceShaping

__all__ = [
    "SCHEMA",
    "UNITS",
    "ControllerFile",
    "parse_controller_file",
    "read_controller_file",
    "rig_sha256",
]

#: The schema this version writes and reads (``"schema"`` of the file).
SCHEMA = "pneutrack-controller/1"
#: Units of the controller's inputs and outputs.
UNITS: dict[str, str] = {"F_ref": "N", "x_ref": "m", "F": "N", "x": "m", "u_a": "V", "u_b": "V"}
#: Methods a file may name: the discretizations, and 'static' for a controller without state.
_FILE_METHODS = (*METHODS, "static")
_Opt = TypeVar("_Opt", ReferenceShaping, FrictionCompensation)


def rig_sha256(rig: RigParams) -> str:
    """SHA-256 (hex) of the rig's canonical text, :func:`pneutrack.params.rig_to_toml`
    (what a run directory's ``rig.toml`` holds)."""
    return hashlib.sha256(rig_to_toml(rig).encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class ControllerFile:
    """A controller file, read and checked (module docstring; ``docs/controller-file.md``).

    Attributes
    ----------
    name : str
        The controller ('p', 'noninteracting', 'proposed', or a label).
    A, B, C, D, L : ndarray, shapes (n, n), (n, 4), (2, n), (2, 4), (n, 2)
        The discrete controller on the deviations w [N, m, N, m] to u [V about the centre];
        L is the anti-windup gain (zeros when off).
    Ts : float
        Sampling period [s].
    method : str
        'tustin', 'zoh' or 'static'.
    u_max : float
        Command limit [V about the centre].
    anti_windup : bool
    shaping : ReferenceShaping or None
    friction : FrictionCompensation or None
    F0, x0 : float
        Operating point [N, m]: the controller's inputs are deviations from it.
    calibration : Calibration
        The A/D and D/A scaling, and the valve centre [V].
    document : dict
        The file as read (JSON), to copy into a run directory unchanged.
    """

    name: str
    A: Array
    B: Array
    C: Array
    D: Array
    L: Array
    Ts: float
    method: str
    u_max: float
    anti_windup: bool
    shaping: ReferenceShaping | None
    friction: FrictionCompensation | None
    F0: float
    x0: float
    calibration: Calibration
    document: JsonDict

    @property
    def order(self) -> int:
        """Number of controller states n."""
        return int(self.A.shape[0])

    def check_rig(self, rig: RigParams) -> None:
        """Refuse a rig whose Ts, operating point, u_max or converters differ from the file's.

        The real-time loop takes these from the rig; a controller made for other values
        would run on wrong deviations, limits or scaling.

        Raises
        ------
        ParameterError
            Naming the first key that differs and both values.
        """
        cal = Calibration.from_rig(rig)
        pairs: list[tuple[str, object, str, object]] = [
            ("discrete.Ts", self.Ts, "[timing] Ts", rig.timing.Ts),
            ("operating_point.F0", self.F0, "[paper] F0", rig.paper.F0),
            ("operating_point.x0", self.x0, "[paper] x0", rig.paper.x0),
            ("discrete.u_max", self.u_max, "[valve] u_max", rig.valve.u_max),
        ]
        for f in dataclasses.fields(Calibration):
            pairs.append(
                (f"converters.{f.name}", getattr(self.calibration, f.name),
                 "[sensors] " + f.name, getattr(cal, f.name))
            )  # fmt: skip
        for key, mine, rig_key, theirs in pairs:
            if mine != theirs:
                raise ParameterError(
                    f"controller file {key} = {mine!r} differs from the rig's {rig_key} "
                    f"(gives {theirs!r}): give the --rig the controller was made for"
                )


def read_controller_file(path: str | Path) -> ControllerFile:
    """Read and check a controller file (:func:`parse_controller_file`).

    Raises
    ------
    ParameterError
        The file is missing or not JSON, or its content is refused.
    """
    data = read_json(path)
    return parse_controller_file(data, str(path))


def parse_controller_file(data: object, source: str = "controller file") -> ControllerFile:
    """Check a controller file's JSON and return its contents.

    Unknown keys are ignored (a ``design --json`` document has more); missing keys, values
    of the wrong type or shape, non-finite numbers and an unknown schema are refused.

    Raises
    ------
    ParameterError
        One line: ``source``, the key and what is wrong with its value.
    """
    r = _Reader(source)
    top = r.obj(data, "")
    schema = top.get("schema")
    if schema is None:
        raise ParameterError(
            f'{source}: missing key \'schema\' (a controller file has "schema": "{SCHEMA}"; '
            "a controller.json written before the schema existed has no operating point: "
            "export the controller again with 'pneutrack design --export')"
        )
    if schema != SCHEMA:
        raise ParameterError(
            f"{source}: schema = {_show(schema)} is not one this pneutrack reads (allowed "
            f"{SCHEMA!r})"
        )
    name = r.string(top, "controller")
    for key, expected in (("inputs", CONTROLLER_INPUTS), ("outputs", CONTROLLER_OUTPUTS)):
        got = r.get(top, key)
        if got != list(expected):
            raise ParameterError(f"{source}: {key} = {_show(got)}: expected {list(expected)}")
    dis = r.obj(r.get(top, "discrete"), "discrete")
    A = r.matrix(dis, "discrete.A", None, None)
    n = A.shape[0]
    if A.shape[1] != n:
        raise ParameterError(f"{source}: discrete.A has shape {A.shape}: it must be square")
    B = r.matrix(dis, "discrete.B", n, 4)
    C = r.matrix(dis, "discrete.C", 2, n)
    D = r.matrix(dis, "discrete.D", 2, 4)
    L = r.matrix(dis, "discrete.L", n, 2)
    cont = r.obj(r.get(top, "continuous"), "continuous")
    Ac = r.matrix(cont, "continuous.A", None, None)
    r.matrix(cont, "continuous.B", Ac.shape[0], 4)
    r.matrix(cont, "continuous.C", 2, Ac.shape[0])
    r.matrix(cont, "continuous.D", 2, 4)
    Ts = r.positive(dis, "discrete.Ts")
    u_max = r.positive(dis, "discrete.u_max")
    method = r.string(dis, "discrete.method")
    if method not in _FILE_METHODS:
        raise ParameterError(
            f"{source}: discrete.method = {method!r}: allowed {', '.join(_FILE_METHODS)}"
        )
    anti_windup = r.get(dis, "discrete.anti_windup")
    if not isinstance(anti_windup, bool):
        raise ParameterError(f"{source}: discrete.anti_windup = {_show(anti_windup)}: not a bool")
    shaping = r.option(dis, "discrete.shaping", ReferenceShaping)
    friction = r.option(dis, "discrete.friction_comp", FrictionCompensation)
    if not (anti_windup or friction is not None) and np.any(L):
        raise ParameterError(
            f"{source}: discrete.L is nonzero but discrete.anti_windup is false and "
            "friction_comp is null (the gain acts only with one of them)"
        )
    op = r.obj(r.get(top, "operating_point"), "operating_point")
    F0 = r.number(op, "operating_point.F0")
    x0 = r.number(op, "operating_point.x0")
    conv = r.obj(r.get(top, "converters"), "converters")
    cal_values: dict[str, float | int] = {}
    for f in dataclasses.fields(Calibration):
        key = f"converters.{f.name}"
        cal_values[f.name] = r.count(conv, key) if f.name.endswith("_top") else r.number(conv, key)
    cal = Calibration(**cal_values)  # type: ignore[arg-type]  # types checked just above
    for key in ("F_lsb", "x_lsb", "da_lsb"):
        if not cal_values[key] > 0:
            raise ParameterError(f"{source}: converters.{key} = {cal_values[key]!r}: must be > 0")
    r.obj(r.get(top, "provenance"), "provenance")
    return ControllerFile(
        name=name, A=A, B=B, C=C, D=D, L=L, Ts=Ts, method=method, u_max=u_max,
        anti_windup=anti_windup, shaping=shaping, friction=friction, F0=F0, x0=x0,
        calibration=cal, document=dict(top),
    )  # fmt: skip


def _show(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


class _Reader:
    """Typed look-ups in the file's JSON, each refusal one line naming its key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, msg: str) -> ParameterError:
        return ParameterError(f"{self.source}: {msg}")

    def obj(self, data: object, where: str) -> Mapping[str, JSON]:
        if not isinstance(data, Mapping) or not all(isinstance(k, str) for k in data):
            what = "the file" if not where else where
            raise self.fail(f"{what} must be a JSON object, got {_show(data)}")
        return data

    def get(self, obj: Mapping[str, JSON], key: str) -> JSON:
        last = key.rsplit(".", 1)[-1]
        if last not in obj:
            raise self.fail(f"missing key {key!r}")
        return obj[last]

    def string(self, obj: Mapping[str, JSON], key: str) -> str:
        v = self.get(obj, key)
        if not isinstance(v, str) or not v:
            raise self.fail(f"{key} = {_show(v)}: expected a non-empty string")
        return v

    def number(self, obj: Mapping[str, JSON], key: str) -> float:
        v = self.get(obj, key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(f"{key} = {_show(v)}: expected a finite number")
        return float(v)

    def positive(self, obj: Mapping[str, JSON], key: str) -> float:
        v = self.number(obj, key)
        if not v > 0:
            raise self.fail(f"{key} = {v!r}: must be > 0")
        return v

    def count(self, obj: Mapping[str, JSON], key: str) -> int:
        v = self.get(obj, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise self.fail(f"{key} = {_show(v)}: expected an integer >= 1")
        return v

    def matrix(
        self, obj: Mapping[str, JSON], key: str, rows: int | None, cols: int | None
    ) -> Array:
        """A matrix as a list of rows; ``None``: any size (then square or not is checked by
        the caller). An empty list is a matrix with no rows (a controller without state)."""
        v = self.get(obj, key)
        if not isinstance(v, Sequence) or isinstance(v, str):
            raise self.fail(f"{key} = {_show(v)}: expected a list of rows")
        n_rows = len(v)
        widths = set()
        for i, row in enumerate(v):
            if not isinstance(row, Sequence) or isinstance(row, str):
                raise self.fail(f"{key}[{i}] = {_show(row)}: expected a list of numbers")
            widths.add(len(row))
            for j, x in enumerate(row):
                if isinstance(x, bool) or not isinstance(x, int | float):
                    raise self.fail(f"{key}[{i}][{j}] = {_show(x)}: expected a number")
                if not math.isfinite(x):
                    raise self.fail(f"{key}[{i}][{j}] = {x!r}: the matrix must be finite")
        if len(widths) > 1:
            raise self.fail(f"{key} has rows of different lengths {sorted(widths)}")
        n_cols = widths.pop() if widths else (cols if cols is not None else n_rows)
        if (rows is not None and n_rows != rows) or (cols is not None and n_cols != cols):
            want = (n_rows if rows is None else rows, n_cols if cols is None else cols)
            raise self.fail(f"{key} has shape ({n_rows}, {n_cols}), expected {want}")
        return np.array(v, dtype=np.float64).reshape(n_rows, n_cols)

    def option(self, obj: Mapping[str, JSON], key: str, cls: type[_Opt]) -> _Opt | None:
        """An option's settings (a frozen dataclass that checks itself) or None (off)."""
        v = self.get(obj, key)
        if v is None:
            return None
        fields = {f.name: f for f in dataclasses.fields(cls)}
        o = self.obj(v, key)
        missing = [k for k in fields if k not in o and fields[k].default is dataclasses.MISSING]
        if missing:
            raise self.fail(f"missing key '{key}.{missing[0]}'")
        given: dict[str, Any] = {}
        for k, f in fields.items():
            if k not in o:
                continue
            v = o[k]
            ok = isinstance(v, int) if f.type == "int" else isinstance(v, int | float)
            if isinstance(v, bool) or not ok:
                kind = "an integer" if f.type == "int" else "a number"
                raise self.fail(f"{key}.{k} = {_show(v)}: expected {kind}")
            given[k] = v
        try:
            return cls(**given)
        except DesignError as exc:
            raise self.fail(f"{key}: {exc}") from None
