"""JSON form of the frozen records that flow after :mod:`pneutrack.metrics`.

:class:`Record` gives a frozen dataclass ``to_dict`` (its fields in order, JSON-ready:
tuples become lists, nested records dicts) and ``from_dict`` (the reverse, every value
checked against the field's annotation). Field names are the JSON keys, so the JSON form
is the dataclass itself; unknown keys are ignored (a run's ``metrics.json`` holds more than
:class:`~pneutrack.metrics.RunMetrics`), missing keys without a default and values of the
wrong type are a :class:`~pneutrack.errors.ParameterError` naming the key's path.

Annotations understood: ``float`` (a JSON integer is accepted), ``int``, ``bool``, ``str``,
``Literal[...]`` of strings, ``X | None``, ``tuple[X, ...]``, ``tuple[X, Y]``,
``Mapping[str, X]`` and nested :class:`Record` subclasses.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Self, TypeVar

from pneutrack._types import JSON, JSONObject
from pneutrack.errors import ParameterError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = ["Record", "to_json", "decode", "as_object"]


T = TypeVar("T", bound="DataclassInstance")


def _show(v: object) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def as_object(data: object, where: str) -> JSONObject:
    """``data`` as a JSON object, else a ParameterError naming ``where``."""
    if not isinstance(data, Mapping) or not all(isinstance(k, str) for k in data):
        raise ParameterError(f"{where}: expected a JSON object, got {_show(data)}")
    return data


def to_json(obj: object) -> JSON:
    """The JSON form of a record, a sequence, a mapping or a scalar (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        if isinstance(obj, Record):
            return obj.to_dict()
        return {f.name: to_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_json(v) for v in obj]
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    raise TypeError(f"{type(obj).__name__} has no JSON form")


def _value(tp: object, v: object, where: str) -> object:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ParameterError(f"{where} = {_show(v)}: expected a number")
        return float(v)
    if tp is int or tp is bool or tp is str:
        assert isinstance(tp, type)
        if not isinstance(v, tp) or (tp is int and isinstance(v, bool)):
            raise ParameterError(f"{where} = {_show(v)}: expected {tp.__name__}")
        return v
    if origin is typing.Literal:
        if v not in args:
            allowed = ", ".join(repr(a) for a in args)
            raise ParameterError(f"{where} = {_show(v)}: allowed {allowed}")
        return v
    if origin is types.UnionType or origin is typing.Union:
        if v is None and type(None) in args:
            return None
        rest = [a for a in args if a is not type(None)]
        if len(rest) != 1:
            raise TypeError(f"{where}: unsupported annotation {tp!r}")
        return _value(rest[0], v, where)
    if origin is tuple:
        if isinstance(v, str | bytes) or not isinstance(v, Sequence):
            raise ParameterError(f"{where} = {_show(v)}: expected a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_value(args[0], x, f"{where}[{i}]") for i, x in enumerate(v))
        if len(v) != len(args):
            raise ParameterError(f"{where} = {_show(v)}: expected a list of {len(args)}")
        return tuple(
            _value(a, x, f"{where}[{i}]") for i, (a, x) in enumerate(zip(args, v, strict=True))
        )
    if origin is Mapping or origin is dict:
        obj = as_object(v, where)
        return {k: _value(args[1], x, f"{where}.{k}") for k, x in obj.items()}
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return decode(tp, v, where)
    raise TypeError(f"{where}: unsupported annotation {tp!r}")


def decode(cls: type[T], data: object, where: str) -> T:
    """Build the dataclass ``cls`` from its JSON form (module docstring).

    Raises
    ------
    ParameterError
        ``data`` is not an object, a required key is missing or a value has the wrong type;
        the message names the key's path from ``where``.
    """
    obj = as_object(data, where)
    hints = typing.get_type_hints(cls)
    kw: dict[str, object] = {}
    for f in dataclasses.fields(cls):
        if f.name not in obj:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ParameterError(f"{where}: missing key {f.name!r}")
            continue
        kw[f.name] = _value(hints[f.name], obj[f.name], f"{where}.{f.name}")
    factory: Callable[..., T] = cls
    return factory(**kw)


class Record:
    """Mixin of a frozen dataclass whose JSON form is its fields (module docstring)."""

    def to_dict(self) -> dict[str, JSON]:
        """JSON-ready dict: the fields in order, tuples as lists, records as dicts."""
        assert dataclasses.is_dataclass(self)
        return {f.name: to_json(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, data: object, where: str = "") -> Self:
        """The record from its JSON form; ``where`` prefixes error messages."""
        assert dataclasses.is_dataclass(cls)
        out: Self = decode(cls, data, where or cls.__name__)
        return out
