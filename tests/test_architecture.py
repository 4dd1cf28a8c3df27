"""The architecture as a test: which module may import which, and how large a module may be.

The import graph is read from the source (every ``import`` and ``from ... import``, also
inside functions and under ``TYPE_CHECKING``), so an arrow the layering forbids fails here
before it reaches a review. The allowed order is the picture of ``docs/architecture.md``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import pneutrack

PACKAGE = Path(pneutrack.__file__).parent

# Layers from the bottom up. A module may import from any lower layer and from its own
# sub-package (``rig`` from ``rig``, ``report`` from ``report``, ``plant`` from ``plant``).
# Modules in one layer do not import each other: ``sim`` and ``rig`` stand beside each
# other on the plant, the converters, the controller and the results.
LAYERS: tuple[tuple[str, frozenset[str]], ...] = (
    ("foundation", frozenset({"errors", "_types", "_jitcache", "_signals", "_process"})),
    ("records", frozenset({"codec"})),
    ("gas laws", frozenset({"iso6358"})),
    ("parameter tables", frozenset({"tables"})),
    ("parameters", frozenset({"params"})),
    ("package", frozenset({"__init__"})),
    ("rig files from catalogue data", frozenset({"catalogue"})),
    ("reference waveforms", frozenset({"waveforms"})),
    ("figures of the paper", frozenset({"paperinfo"})),
    ("shared", frozenset({"lti", "sensors", "results", "scenarios"})),
    ("experiment plans", frozenset({"experiments"})),
    ("measured data", frozenset({"measured"})),
    ("plant", frozenset({"plant"})),
    ("linear model and sampled plant", frozenset({"linear", "sampled"})),
    ("identification", frozenset({"identify"})),
    ("design", frozenset({"design"})),
    ("closed loops", frozenset({"loops"})),
    ("robustness", frozenset({"robustness"})),
    ("robustness curves", frozenset({"robustness_curves"})),
    (
        "reference shaping, friction compensation, anti-windup gain",
        frozenset({"shaping", "friction", "antiwindup"}),
    ),
    ("controller file", frozenset({"controller_file"})),
    ("discrete controller", frozenset({"discrete"})),
    ("controller as data", frozenset({"export"})),
    ("C code", frozenset({"ccode"})),
    ("running a loop", frozenset({"sim", "rig"})),
    ("metrics", frozenset({"metrics"})),
    ("report", frozenset({"report"})),
    ("orchestration", frozenset({"reproduce"})),
    ("sweeps", frozenset({"sweep"})),
    ("tuning", frozenset({"tune"})),
    ("command line", frozenset({"commands", "cli"})),
    ("entry point", frozenset({"__main__"})),
)

# Arrows the layer order alone would allow but the architecture forbids: the analysis of a
# run reads results, never the machinery that produced them.
MACHINERY = (
    "plant", "linear", "sampled", "design", "loops", "robustness", "robustness_curves",
    "shaping", "friction", "antiwindup", "controller_file", "discrete", "ccode",
)  # fmt: skip
FORBIDDEN: frozenset[tuple[str, str]] = frozenset(
    {("metrics", m) for m in MACHINERY}
    | {("metrics", m) for m in ("sim", "rig")}
    | {("report", m) for m in MACHINERY}
    | {("report", m) for m in ("sim", "rig")}
)

MAX_LINES = 600


def _layer_of(unit: str) -> int:
    for i, (_, units) in enumerate(LAYERS):
        if unit in units:
            return i
    raise AssertionError(f"module unit {unit!r} is in no layer of tests/test_architecture.py")


def _unit(parts: tuple[str, ...]) -> str:
    """The layering unit of a module path inside the package: its first component."""
    first = parts[0]
    return first[:-3] if first.endswith(".py") else first


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _imports(text: str, rel: Path) -> list[tuple[int, str]]:
    """(line, imported pneutrack unit) for every import in the source ``text`` of ``rel``.

    ``rel`` is the module's path inside the package (it resolves relative imports).
    """
    tree = ast.parse(text)
    here = rel.parts[:-1]
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            if node.level:  # relative import: resolve against this module's package
                base = here[: len(here) - (node.level - 1)]
                mod = ".".join(("pneutrack", *base, *([node.module] if node.module else [])))
            else:
                mod = node.module or ""
            names = [mod]
            if mod == "pneutrack":  # ``from pneutrack import x``: x may be a module
                names = [f"pneutrack.{a.name}" for a in node.names]
        for name in names:
            if not name.startswith("pneutrack."):
                continue
            unit = name.split(".")[1]
            if not (PACKAGE / unit).is_dir() and not (PACKAGE / f"{unit}.py").exists():
                unit = "__init__"  # an attribute of the package, e.g. __version__
            found.append((node.lineno, unit))
    return found


def _violations(text: str, rel: Path) -> list[str]:
    unit = _unit(rel.parts)
    mine = _layer_of(unit)
    bad = []
    for line, target in _imports(text, rel):
        if target == unit:
            continue  # inside its own sub-package, or the module itself
        theirs = _layer_of(target)
        if theirs >= mine or (unit, target) in FORBIDDEN:
            bad.append(f"{rel}:{line} imports {target} ({LAYERS[theirs][0]})")
    return bad


def test_every_module_is_in_a_layer() -> None:
    for path in _modules():
        _layer_of(_unit(path.relative_to(PACKAGE).parts))


def test_no_import_goes_up_or_sideways() -> None:
    bad = []
    for path in _modules():
        bad += _violations(path.read_text(encoding="utf-8"), path.relative_to(PACKAGE))
    assert not bad, "forbidden imports:\n" + "\n".join(bad)


def test_the_layer_test_sees_every_kind_of_import() -> None:
    """An import inside a function, a relative one and a plain one: all three are caught."""
    text = (
        "def f():\n    from pneutrack.sim import simulate\n"
        "from .design import design\nimport pneutrack.rig.loop\n"
        "from pneutrack import loops\n"
    )
    bad = _violations(text, Path("metrics.py"))
    assert sorted(b.split(" imports ")[1].split()[0] for b in bad) == [
        "design", "loops", "rig", "sim",
    ]  # fmt: skip
    assert _violations("from pneutrack.results import SimResult\n", Path("metrics.py")) == []
    assert _violations("from pneutrack.sim import simulate\n", Path("rig/loop.py")) != []


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_module_size(path: Path) -> None:
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"{path.relative_to(PACKAGE)} has {n} lines (at most {MAX_LINES})"


UNTYPED = "dict[str, Any]"
MAX_UNTYPED = 14
"""At most this many ``dict[str, Any]`` in the package: TOML tables as read, keyword
arguments built for a constructor, free-form metadata. What flows after the metrics is
typed (frozen dataclasses with ``to_dict``, ``JsonDict`` for JSON)."""
TYPED_FLOW = ("metrics", "report", "reproduce")
"""Where no ``dict[str, Any]`` may appear: from the metrics through the claims to the
reports."""


def test_untyped_dicts_stay_few_and_out_of_the_typed_flow() -> None:
    counts = {
        p: p.read_text(encoding="utf-8").count(UNTYPED) for p in sorted(PACKAGE.rglob("*.py"))
    }
    total = sum(counts.values())
    assert total <= MAX_UNTYPED, {str(p.relative_to(PACKAGE)): n for p, n in counts.items() if n}
    flow = [p for p, n in counts.items() if n and p.relative_to(PACKAGE).parts[0] in TYPED_FLOW]
    assert flow == [], flow
