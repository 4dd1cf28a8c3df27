"""What a scenario is in the paper: the figures that show its references, and with which
controllers (a scenario file's ``[paper]`` table).

One set of references is one experiment, run once per controller, however many of the
paper's figures show it. The paper's Fig. 7(a) shows the steps of +500 N and +0.05 m with
the P controller and Fig. 8(a) the same steps with the proposed controller, so the
scenario ``fig8a`` carries both::

    [paper]
    figure = "Fig. 8(a)"                  # the figure the scenario is named for
    controllers = ["proposed"]            # the controllers that figure shows
    also = [{ figure = "Fig. 7(a)", controllers = ["p"] }]   # further figures, same references

A scenario file may instead name another scenario with the same references in
``compare_with`` (how the paper's step figures were shipped before ``also``: fig7a and
fig8a as two files); the claims of :mod:`pneutrack.report.claims` read both forms.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from pneutrack._types import CONTROLLERS
from pneutrack.errors import ScenarioError

__all__ = ["PaperInfo", "check_keys", "figure_number", "parse_paper", "paper_toml", "toml_string"]

_PANEL = re.compile(r"\s*\([^()]*\)\s*$")
_TABLE_KEYS = {"figure", "controllers", "compare_with", "also"}


def figure_number(figure: str) -> tuple[int, str]:
    """Sort key of a figure in the paper's order: "Fig. 10" after "Fig. 9"."""
    digits = re.match(r"\D*(\d+)", figure)
    return (int(digits.group(1)) if digits else 0, figure)


def _group(figure: str) -> str:
    """The figure without its panel: "Fig. 7(a)" gives "Fig. 7"."""
    return _PANEL.sub("", figure)


@dataclass(frozen=True)
class PaperInfo:
    """What a scenario is in the paper (the ``[paper]`` table); empty for other scenarios.

    Attributes
    ----------
    figure : str
        The figure the scenario is named for, e.g. "Fig. 8(a)"; "" when none.
    controllers : tuple of str
        The controllers that figure shows (names of :data:`pneutrack._types.CONTROLLERS`).
    compare_with : str
        Name of another scenario with the same references that the paper shows with other
        controllers; "" when none (the builtin scenarios carry such figures in ``also``).
    also : tuple of (figure, controllers)
        Further figures that show these same references, each with its controllers
        ("Fig. 7(a)" with the P controller for fig8a).
    """

    figure: str = ""
    controllers: tuple[str, ...] = ()
    compare_with: str = ""
    also: tuple[tuple[str, tuple[str, ...]], ...] = ()

    @property
    def shown(self) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """Every (figure, controllers) that shows these references, the named figure first."""
        first = ((self.figure, self.controllers),) if self.figure else ()
        return first + self.also

    @property
    def figure_group(self) -> str:
        """The named figure without its panel: "Fig. 8(a)" gives "Fig. 8"."""
        return _group(self.figure)

    @property
    def figure_groups(self) -> tuple[str, ...]:
        """Every figure (without panel) that shows these references, in :attr:`shown`'s order."""
        return tuple(dict.fromkeys(_group(f) for f, _ in self.shown))

    @property
    def all_controllers(self) -> tuple[str, ...]:
        """Every controller shown on these references in some figure."""
        return tuple(dict.fromkeys(c for _, cs in self.shown for c in cs))

    def shows(self, group: str, controller: str | None = None) -> bool:
        """Whether figure ``group`` ("Fig. 7") shows these references (with ``controller``)."""
        return any(
            _group(f) == group and (controller is None or controller in cs) for f, cs in self.shown
        )

    def figure_for(self, controller: str) -> str:
        """The figure that shows ``controller`` on these references; for a controller no
        figure shows, every figure that shows them (:attr:`label`)."""
        return next((f for f, cs in self.shown if controller in cs), self.label)

    @property
    def label(self) -> str:
        """ "Fig. 8(a)", or "Figs. 8(a), 7(a)" when several figures show the references."""
        if len(self.shown) < 2:
            return self.figure
        return "Figs. " + ", ".join(f.removeprefix("Fig. ") for f, _ in self._in_order)

    @property
    def figures_text(self) -> str:
        """ "Fig. 8(a) (proposed), Fig. 7(a) (p)" when several figures show the references,
        else the named figure alone."""
        if len(self.shown) < 2:
            return self.figure
        return ", ".join(f"{f} ({', '.join(cs)})" for f, cs in self._in_order)

    @property
    def _in_order(self) -> list[tuple[str, tuple[str, ...]]]:
        """:attr:`shown` in the paper's order of figures (Fig. 7 before Fig. 8, 9 before 10)."""
        return sorted(self.shown, key=lambda fc: figure_number(fc[0]))


def _controllers(where: str, key: str, pc: object) -> tuple[str, ...]:
    if not (isinstance(pc, list) and all(isinstance(c, str) for c in pc)):
        raise ScenarioError(f"{where}: {key} = {pc!r} must be a list of strings")
    for c in pc:
        if c not in CONTROLLERS:
            raise ScenarioError(f"{where}: {key} has {c!r}, allowed {', '.join(CONTROLLERS)}")
    return tuple(pc)


def _figure(where: str, key: str, fig: object) -> str:
    if not isinstance(fig, str):
        raise ScenarioError(f"{where}: {key} = {fig!r} must be a string")
    return fig


def check_keys(
    where: str, table: Mapping[str, Any], allowed: set[str], required: Collection[str] = ()
) -> None:
    """Refuse a key of ``table`` outside ``allowed`` and a missing ``required`` one, in one
    line each (scenario files and their ``[paper]`` table)."""
    for k in table:
        if k not in allowed:
            raise ScenarioError(f"{where}: unknown key {k!r}, allowed {', '.join(sorted(allowed))}")
    for k in required:
        if k not in table:
            raise ScenarioError(f"{where}: missing key {k!r}")


def parse_paper(where: str, name: str, data: Mapping[str, Any]) -> PaperInfo:
    """The ``[paper]`` table of the scenario ``name`` read from ``data`` (the whole file), or
    the top-level ``paper_figure`` / ``paper_controllers`` of files written before the table
    existed.

    Raises
    ------
    ScenarioError
        A wrong type, an unknown key or controller, both forms in one file, ``compare_with``
        naming the scenario itself, or an ``also`` entry without a figure or controllers.
    """
    legacy = [k for k in ("paper_figure", "paper_controllers") if k in data]
    if "paper" in data and legacy:
        raise ScenarioError(
            f"{where}: {legacy[0]!r} and a [paper] table: give the figure and the controllers "
            "in [paper] only (figure, controllers, compare_with, also)"
        )
    if legacy:
        fig = _figure(where, "paper_figure", data.get("paper_figure", ""))
        pc = _controllers(where, "paper_controllers", data.get("paper_controllers", []))
        return PaperInfo(fig, pc)
    tab = data.get("paper", {})
    tw = f"{where} [paper]"
    if not isinstance(tab, Mapping):
        raise ScenarioError(f"{tw} must be a table")
    check_keys(tw, tab, _TABLE_KEYS)
    fig = _figure(tw, "figure", tab.get("figure", ""))
    pc = _controllers(tw, "controllers", tab.get("controllers", []))
    cw = tab.get("compare_with", "")
    if not isinstance(cw, str) or cw == name:
        raise ScenarioError(
            f"{tw}: compare_with = {cw!r} must be the name of another scenario (the same "
            "references shown with other controllers)"
        )
    also_raw = tab.get("also", [])
    if not isinstance(also_raw, list):
        raise ScenarioError(f"{tw}: also = {also_raw!r} must be an array of tables")
    also = []
    for i, item in enumerate(also_raw):
        aw = f"{tw} also[{i}]"
        if not isinstance(item, Mapping):
            raise ScenarioError(f"{aw} must be a table {{ figure, controllers }}")
        check_keys(aw, item, {"figure", "controllers"})
        if not item.get("figure") or not item.get("controllers"):
            raise ScenarioError(f"{aw}: give a figure and a non-empty list of controllers")
        also.append(
            (
                _figure(aw, "figure", item["figure"]),
                _controllers(aw, "controllers", item["controllers"]),
            )
        )
    if also and not fig:
        raise ScenarioError(f"{tw}: also needs the figure the scenario is named for (figure)")
    return PaperInfo(fig, pc, cw, tuple(also))


def toml_string(s: str) -> str:
    """A TOML basic string."""
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _list(cs: tuple[str, ...]) -> str:
    return "[" + ", ".join(toml_string(c) for c in cs) + "]"


def paper_toml(pp: PaperInfo) -> list[str]:
    """The ``[paper]`` table's lines that :func:`parse_paper` reads back to ``pp``; none for
    an empty one."""
    if pp == PaperInfo():
        return []
    lines = ["\n[paper]"]
    if pp.figure:
        lines.append(f"figure = {toml_string(pp.figure)}")
    if pp.controllers:
        lines.append(f"controllers = {_list(pp.controllers)}")
    if pp.compare_with:
        lines.append(f"compare_with = {toml_string(pp.compare_with)}")
    if pp.also:
        items = (f"{{ figure = {toml_string(f)}, controllers = {_list(cs)} }}" for f, cs in pp.also)
        lines.append("also = [" + ", ".join(items) + "]")
    return lines
