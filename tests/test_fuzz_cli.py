"""Fuzz: rig files, scenario files and flags for every command refused cleanly (issue 10).

Each example writes random (mostly malformed) input files into a fresh directory, runs
``pneutrack.cli.main(argv)`` in-process there and checks the CLI contract:

- no exception escapes ``main`` (a traceback); argparse's ``SystemExit`` is a return code;
- the exit code is 0 or 2;
- on exit 2 stderr has exactly one line besides ``pneutrack: warning: ...`` lines (the
  project's argparse errors are one line too, ``cli._Parser``);
- on exit 2 nothing is written, with one documented exception: a run that started and then
  ended badly (``simulate`` diverged, ``run`` tripped) keeps its run directory, whose
  manifest says how it ended; ``run`` then prints its summary line before the error line.

Derandomized and bounded (``max_examples`` per command), so it is a regression test.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pneutrack.catalogue.inputs import SPECS
from pneutrack.cli import main
from pneutrack.tables import TABLES

SETTINGS = settings(
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# ---------------------------------------------------------------------------------------
# TOML text of arbitrary values (tomli_w is not a dependency)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)  # pragma: no cover - the strategies make nothing else


def toml_document(doc: dict[str, Any]) -> str:
    """Top-level scalars first, then one ``[table]`` per dict value."""
    lines = [
        f"{json.dumps(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)
    ]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{json.dumps(k)}]")
            lines += [f"{json.dumps(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------
# Values

ODD_FLOATS = (
    0.0, -0.0, -1.0, 1.0, 1e300, -1e300, 1e-300, 5e-324, 1e9, -1e9, 1e-9,
    math.inf, -math.inf, math.nan,
)  # fmt: skip
PLAUSIBLE = (1.0, 0.9, 1.1, 0.5, 2.0)
FACTORS = (10.0, 0.1, 1e3, 1e-3, -1.0, 0.0, 1e6, 1e-6, 1e30)
ODD_TEXT = ("", "nan", "inf", "1e3", "abc", "eq6", "coupling", "0", "-1", " ", "é")

text_values = st.sampled_from(ODD_TEXT) | st.text(alphabet="ab1.-e ", max_size=6)
scalar_values = (
    st.sampled_from(ODD_FLOATS)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.integers(min_value=-(2**63), max_value=2**63 - 1)
    | st.sampled_from((0, 1, -1, 2, 24, 25, 1000, 10**9))
    | st.booleans()
    | text_values
)
any_values = st.recursive(
    scalar_values,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.sampled_from("ab"), inner, max_size=2)
    ),
    max_leaves=4,
)


def near(default: Any) -> st.SearchStrategy[Any]:
    """Mostly plausible values around a field's default, sometimes anything."""
    if isinstance(default, bool) or not isinstance(default, int | float):
        return st.just(default) | any_values
    kind = type(default)
    plausible = st.sampled_from(PLAUSIBLE).map(lambda f: kind(default * f))
    odd = st.sampled_from(FACTORS).map(lambda f: kind(default * f))
    return st.one_of(*[plausible] * 6, odd, st.sampled_from(ODD_FLOATS), scalar_values, any_values)


DEFAULTS = {name: {f.name: f.default for f in fields(cls)} for name, cls in TABLES.items()}  # type: ignore[arg-type]


@st.composite
def rig_tables(draw: st.DrawFn) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    for tname in draw(st.lists(st.sampled_from(sorted(TABLES)), max_size=3, unique=True)):
        keys = draw(st.lists(st.sampled_from(sorted(DEFAULTS[tname])), max_size=3, unique=True))
        doc[tname] = {k: draw(near(DEFAULTS[tname][k])) for k in keys}
        if draw(st.integers(0, 19)) == 0:
            doc[tname]["unknown_key"] = draw(scalar_values)
    roll = draw(st.integers(0, 14))
    if roll == 0:
        doc["nonsense"] = {"a": 1}
    elif roll == 1:
        doc[draw(st.sampled_from(sorted(TABLES)))] = draw(scalar_values)  # a table as a scalar
    return doc


@st.composite
def rig_file_text(draw: st.DrawFn) -> bytes:
    roll = draw(st.integers(0, 19))
    if roll == 0:
        return draw(st.sampled_from((b"", b"[paper\n", b"\xff\xfe[paper]\n", b"paper = [1,\n")))
    return toml_document(draw(rig_tables())).encode()


def reference_table(draw: st.DrawFn, scale: float) -> Any:
    roll = draw(st.integers(0, 11))
    if roll == 0:
        return draw(scalar_values)  # e.g. F_ref = 5
    tab: dict[str, Any] = {}
    if draw(st.booleans()):
        if draw(st.integers(0, 4)) == 0:
            tab["steps"] = draw(any_values)  # e.g. steps = 5
        else:
            steps = []
            for _ in range(draw(st.integers(0, 2))):
                step: dict[str, Any] = {
                    "t": draw(st.sampled_from((0.0, 0.01, 0.05, 0.5, -1.0)) | scalar_values),
                    "height": draw(near(scale)),
                }
                if draw(st.integers(0, 9)) == 0:
                    step.pop(draw(st.sampled_from(("t", "height"))))
                steps.append(step if draw(st.integers(0, 11)) else draw(scalar_values))
            tab["steps"] = steps
    if draw(st.booleans()):
        if draw(st.integers(0, 4)) == 0:
            tab["sines"] = draw(any_values)
        else:
            tab["sines"] = [
                {
                    "amplitude": draw(near(scale)),
                    "frequency": draw(near(2.0)),
                    **({"t": draw(near(0.01))} if draw(st.booleans()) else {}),
                    **({"phase": draw(near(1.0))} if draw(st.booleans()) else {}),
                }
                for _ in range(draw(st.integers(0, 2)))
            ]
    if draw(st.integers(0, 3)) == 0:
        kind = draw(st.sampled_from(sorted(COMPONENT_KEYS)))
        items = []
        for _ in range(draw(st.integers(0, 2))):
            item = {k: draw(v(scale)) for k, v in COMPONENT_KEYS[kind].items()}
            if draw(st.integers(0, 7)) == 0:
                item.pop(draw(st.sampled_from(sorted(item))))
            items.append(item if draw(st.integers(0, 11)) else draw(scalar_values))
        tab[kind] = items if draw(st.integers(0, 9)) else draw(any_values)
    return tab


# The other kinds of reference, mostly plausible for a run of 0.02-1 s; csv files are
# missing, a directory, or the scenario file itself read as CSV.
COMPONENT_KEYS: dict[str, dict[str, Callable[[float], st.SearchStrategy[Any]]]] = {
    "ramps": {"t": lambda s: near(0.01), "rate": lambda s: near(10 * s),
              "duration": lambda s: near(0.02)},
    "chirps": {"t": lambda s: near(0.01), "amplitude": near, "f0": lambda s: near(1.0),
               "f1": lambda s: near(20.0), "duration": lambda s: near(0.02),
               "sweep": lambda s: st.sampled_from(("log", "linear", "cubic"))},
    "prbs": {"t": lambda s: near(0.01), "amplitude": near, "clock": lambda s: near(0.005),
             "duration": lambda s: near(0.02), "seed": lambda s: near(3)},
    "csv": {"file": lambda s: st.sampled_from(("sc.toml", "missing.csv", ".", "")),
            "column": lambda s: st.sampled_from(("t", "name", "F")),
            "time_column": lambda s: st.sampled_from(("t", '"name" = "fz"')),
            "scale": near},
}  # fmt: skip


@st.composite
def scenario_doc(draw: st.DrawFn) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    if draw(st.integers(0, 9)):
        good_name = st.sampled_from(("fz", "fz-1", "fig7a"))
        odd_name = st.sampled_from(("", "../up", "a b", "/abs", "x" * 65)) | scalar_values
        doc["name"] = draw(st.one_of(good_name, good_name, good_name, odd_name))
    if draw(st.integers(0, 9)):
        good = st.sampled_from((0.02, 0.05, 0.1, 1))
        doc["duration"] = draw(
            st.one_of(good, good, good, st.sampled_from(ODD_FLOATS), scalar_values)
        )
    for ch, scale in (("F_ref", 50.0), ("x_ref", 0.01)):
        if draw(st.booleans()):
            doc[ch] = reference_table(draw, scale)
    roll = draw(st.integers(0, 11))
    if roll == 0:
        doc["metrics"] = {"steady": draw(any_values)}
    elif roll == 1:
        doc["metrics"] = {"steady": [[0.0, draw(near(0.05))]]}
    elif roll == 2:
        doc["paper"] = {"figure": draw(scalar_values), "controllers": draw(any_values)}
    elif roll == 3:
        doc["description"] = draw(scalar_values)
    elif roll == 4:
        doc["extra"] = 1
    return doc


@st.composite
def scenario_file_text(draw: st.DrawFn) -> bytes:
    if draw(st.integers(0, 19)) == 0:
        return draw(st.sampled_from((b"", b"name = \n", b"\xff name = 'x'\n")))
    return toml_document(draw(scenario_doc())).encode()


NUMBERS = ("1", "0", "-1", "1e300", "1e-300", "nan", "inf", "-inf", "abc", "", "0.05", "1e9")
numbers = st.sampled_from(NUMBERS)


def flag(draw: st.DrawFn, name: str, values: st.SearchStrategy[str], p: int = 3) -> list[str]:
    """``--name=VALUE`` with probability 1/p."""
    return [f"{name}={draw(values)}"] if draw(st.integers(0, p - 1)) == 0 else []


def number(*good: str) -> st.SearchStrategy[str]:
    """Mostly one of ``good``, sometimes an odd number or not a number."""
    g = st.sampled_from(good)
    return st.one_of(*[g] * 5, numbers)


def switch(draw: st.DrawFn, name: str, p: int = 3) -> list[str]:
    return [name] if draw(st.integers(0, p - 1)) == 0 else []


# ---------------------------------------------------------------------------------------
# The contract


def _listing(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


def call(argv: Sequence[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(list(argv))
        except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
            code = exc.code if isinstance(exc.code, int) else 2
    return code, err.getvalue()


def check_contract(
    files: dict[str, bytes],
    argv: list[str],
    setup: Callable[[Path], None] | None = None,
    expect: int | None = None,
) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for name, data in files.items():
            (root / name).write_bytes(data)
        if setup is not None:
            setup(root)
        before = _listing(root)
        with contextlib.chdir(root):
            code, err = call(argv)
        after = _listing(root)
        lines = [ln for ln in err.splitlines() if not ln.startswith("pneutrack: warning: ")]
        context = f"argv={argv}\nfiles={files}\nstderr={err!r}"
        # run: 3 an interlock trip, 4 a rig fault, 5 a log failure (run --help)
        assert code in (0, 2) or (argv[0] == "run" and code in (3, 4, 5)), context
        assert expect is None or code == expect, context
        if code == 0:
            # reproduce swaps its staging directory in: none is left beside --out
            assert not [k for k in after if ".staging-" in k or ".old-" in k], context
            return
        new = sorted(set(after) - set(before))
        changed = sorted(k for k in before if k in after and after[k] != before[k])
        if not new and not changed:
            assert len(lines) == 1 and code == 2, context
            return
        # Written on exit 2 to 5: only a run that ended badly, recorded as such in its manifest.
        assert argv[0] in ("simulate", "run"), f"{context}\nwritten: {new + changed}"
        manifest = json.loads((root / "out" / "manifest.json").read_text())
        ended = str(manifest.get("ended", manifest.get("status", "")))
        assert ended and ended != "completed", context
        assert lines and lines[-1].startswith(f"pneutrack {argv[0]}: error: "), context
        assert len(lines) <= 2, context


@st.composite
def plausible_rig(draw: st.DrawFn) -> bytes:
    """A rig file of well-typed values near Table 1's, to reach past the parser."""
    doc: dict[str, Any] = {}
    for tname in draw(st.lists(st.sampled_from(sorted(TABLES)), max_size=3, unique=True)):
        table = {}
        for k in draw(st.lists(st.sampled_from(sorted(DEFAULTS[tname])), max_size=3, unique=True)):
            d = DEFAULTS[tname][k]
            if isinstance(d, int | float) and not isinstance(d, bool):
                table[k] = type(d)(d * draw(st.sampled_from(PLAUSIBLE)))
        doc[tname] = table
    return toml_document(doc).encode()


def rig_option(draw: st.DrawFn, files: dict[str, bytes]) -> list[str]:
    """``--rig`` of a command that takes one: a plausible rig file (2 in 10), any rig file
    (1 in 10), a missing one (1 in 10), or none; the file goes into ``files``."""
    roll = draw(st.integers(0, 9))
    if roll == 3:
        return ["--rig=missing.toml"]
    if roll > 3:
        return []
    files["rig.toml"] = draw(plausible_rig() if roll < 2 else rig_file_text())
    return ["--rig=rig.toml"]


def rig_and_scenario(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    files: dict[str, bytes] = {}
    argv: list[str] = []
    roll = draw(st.integers(0, 11))
    if roll == 0:  # RK4 at 0.5 ms is unstable with this valve: the run diverges at ~0.55 s
        files["rig.toml"] = b"[valve]\nbandwidth_hz = 1000.0\n"
        return files, ["--rig=rig.toml", "--scenario=fig8a"]
    if roll < 4:
        files["rig.toml"] = draw(plausible_rig())
        argv.append("--rig=rig.toml")
    elif draw(st.booleans()):
        files["rig.toml"] = draw(rig_file_text())
        argv.append("--rig=rig.toml")
    elif draw(st.integers(0, 5)) == 0:
        argv.append("--rig=missing.toml")
    if draw(st.integers(0, 4)):
        files["sc.toml"] = draw(scenario_file_text())
        argv.append("--scenario=sc.toml")
    else:
        argv.append(
            f"--scenario={draw(st.sampled_from(('fig7a', 'fig8b', 'fig9a', 'nope', 'x.toml')))}"
        )
    return files, argv


def design_flags(draw: st.DrawFn) -> list[str]:
    return [
        *flag(draw, "--K-PF", number("0.0125", "0.006", "0.02", "1e-9"), 4),
        *flag(draw, "--K-PX", number("200", "100", "400", "1e5"), 4),
        *flag(draw, "--omega-f", number("40", "20", "80", "9e4"), 4),
    ]


controllers = st.sampled_from(("p", "proposed") * 4 + ("none",))
methods = st.sampled_from(("tustin",) * 4 + ("zoh", "euler"))
short_durations = number("0.02", "0.05", "0.1", "0.6")


@st.composite
def simulate_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    files, argv = rig_and_scenario(draw)
    argv = ["simulate", *argv, *design_flags(draw)]
    argv += flag(draw, "--controller", controllers, 2) + flag(
        draw, "--plant", st.sampled_from(("rig", "paper", "x")), 2
    )
    argv += flag(draw, "--seed", number("0", "7", "4294967296"), 4) + switch(
        draw, "--anti-windup", 4
    )
    argv += flag(draw, "--method", methods, 4)
    argv += [f"--duration={draw(short_durations)}", "--out=out"] + switch(draw, "--force", 5)
    return files, argv


@st.composite
def run_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    files, argv = rig_and_scenario(draw)
    argv = ["run", "--backend=sim", "--fast", *argv, *design_flags(draw)]
    argv += flag(draw, "--controller", controllers, 2) + flag(
        draw, "--seed", number("0", "7", "4294967296"), 4
    )
    argv += flag(draw, "--overrun", st.sampled_from(("skip", "catch-up", "x")), 5)
    argv += flag(draw, "--chunk", number("1", "10", "0", "1000000"), 4) + flag(
        draw, "--rt-priority", st.sampled_from(("0", "100", "-1", "x")), 6
    )
    argv += [f"--duration={draw(short_durations)}", "--out=out"]
    return files, argv


@st.composite
def linearize_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    files, argv = rig_and_scenario(draw)
    argv = ["linearize", *[a for a in argv if a.startswith("--rig")]]
    argv += flag(draw, "--plant", st.sampled_from(("rig", "paper", "x")), 2) + switch(
        draw, "--json", 2
    )
    return files, argv


@st.composite
def design_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    files, argv = rig_and_scenario(draw)
    argv = ["design", *[a for a in argv if a.startswith("--rig")], *design_flags(draw)]
    argv += flag(draw, "--controller", controllers, 2) + switch(draw, "--anti-windup", 4)
    argv += flag(draw, "--method", methods, 4)
    argv += flag(draw, "--export", st.sampled_from(("out.json", "nodir/out.json", "")), 2)
    return files, argv


CATALOGUE_VALUES = (
    "40 mm", "16mm", "200 mm", "50 cm^3", "1 kg", "700", "6 bar", "0", "-5mm", "1e300",
    "nan", "inf", "abc", "", "12", "0.3", "4 furlongs", "1e-300 m",
)  # fmt: skip
GOOD_CATALOGUE = (
    "--bore=40mm", "--rod=16mm", "--stroke=300mm", "--dead-volume=50cm^3", "--mass=1kg",
    "--flow-a=700", "--flow-b=700", "--supply=5bar",
)  # fmt: skip


@st.composite
def rig_new_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    argv = ["rig", "new", "--out=out.toml"]
    drop = draw(st.lists(st.sampled_from(GOOD_CATALOGUE), max_size=2, unique=True))
    base = [a for a in GOOD_CATALOGUE if a not in drop]
    opts = {a.split("=")[0]: a for a in base}
    for spec in draw(st.lists(st.sampled_from(SPECS), max_size=4)):
        opts[spec.option] = f"{spec.option}={draw(st.sampled_from(CATALOGUE_VALUES))}"
    argv += list(opts.values())
    files: dict[str, bytes] = {}
    if draw(st.integers(0, 4)) == 0:
        cat = {
            s.name: draw(st.sampled_from(CATALOGUE_VALUES) | scalar_values)
            for s in draw(st.lists(st.sampled_from(SPECS), max_size=3))
        }
        if draw(st.booleans()):
            cat["unknown"] = 1
        files["cat.toml"] = toml_document(cat).encode()
        argv.append("--catalogue=cat.toml")
    argv += flag(draw, "--gains", st.sampled_from(("scaled", "paper", "x")), 3) + switch(
        draw, "--force", 5
    )
    return files, argv


def _run_dir(root: Path) -> None:
    code, err = call(["simulate", "--scenario=fig7a", "--duration=0.05", f"--out={root / 'out'}"])
    assert code == 0, err


@st.composite
def report_case(
    draw: st.DrawFn,
) -> tuple[dict[str, bytes], list[str], Callable[[Path], None], int | None]:
    """A run directory of ``simulate`` with one of its files mangled, or a stray directory."""
    target = draw(
        st.sampled_from(
            ("log.csv", "manifest.json", "scenario.toml", "rig.toml", "controller.json")
        )
    )
    mangle = draw(
        st.sampled_from(
            ("delete", "empty", "binary", "truncate", "list", "t-only", "bad-row") + ("keep",) * 4
        )
    )

    def setup(root: Path) -> None:
        _run_dir(root)
        p = root / "out" / target
        if mangle == "delete":
            p.unlink()
        elif mangle == "empty":
            p.write_bytes(b"")
        elif mangle == "binary":
            p.write_bytes(b"\xff\xfe\x00garbage\n")
        elif mangle == "truncate":
            p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])
        elif mangle == "list":
            p.write_text("[1, 2]\n" if p.suffix == ".json" else "a = [1,\n")
        elif mangle == "t-only":
            p.write_text("t\n0.0\n0.001\n")
        elif mangle == "bad-row":
            rows = p.read_text().splitlines()
            rows.insert(min(3, len(rows)), "1,2,x")
            p.write_text("\n".join(rows) + "\n")

    where = draw(st.sampled_from(("out",) * 6 + ("nowhere", "out/log.csv", ".")))
    argv = ["report", where] + switch(draw, "--no-figures", 1 if where != "out" else 3)
    jobs = flag(draw, "--jobs", st.sampled_from(("1", "0", "x")), 5)
    argv += switch(draw, "--recompute", 3) + jobs
    # An untouched run directory of 'simulate' must rebuild.
    expect = 0 if (where == "out" and mangle == "keep" and not jobs) else None
    return {}, argv, setup, expect


@settings(SETTINGS, max_examples=300)
@given(simulate_case())
def test_fuzz_simulate(case: tuple[dict[str, bytes], list[str]]) -> None:
    check_contract(*case)


@st.composite
def scenario_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str]]:
    """Only the scenario file varies: reaches every branch of parse_scenario."""
    cmd = draw(st.sampled_from((["simulate"], ["run", "--backend=sim", "--fast"])))
    argv = [*cmd, "--scenario=sc.toml", "--out=out"] + flag(draw, "--duration", st.just("0.05"), 2)
    return {"sc.toml": draw(scenario_file_text())}, argv


@settings(SETTINGS, max_examples=300)
@given(scenario_case())
def test_fuzz_scenario_files(case: tuple[dict[str, bytes], list[str]]) -> None:
    check_contract(*case)


@settings(SETTINGS, max_examples=150)
@given(run_case())
def test_fuzz_run_sim_fast(case: tuple[dict[str, bytes], list[str]]) -> None:
    check_contract(*case)


@settings(SETTINGS, max_examples=200)
@given(linearize_case())
def test_fuzz_linearize(case: tuple[dict[str, bytes], list[str]]) -> None:
    check_contract(*case)


@settings(SETTINGS, max_examples=200)
@given(design_case())
def test_fuzz_design(case: tuple[dict[str, bytes], list[str]]) -> None:
    check_contract(*case)


@settings(SETTINGS, max_examples=300)
@given(rig_new_case())
def test_fuzz_rig_new(case: tuple[dict[str, bytes], list[str]]) -> None:
    check_contract(*case)


@settings(SETTINGS, max_examples=80)
@given(report_case())
def test_fuzz_report(
    case: tuple[dict[str, bytes], list[str], Callable[[Path], None], int | None],
) -> None:
    check_contract(*case)


@pytest.mark.parametrize(
    "argv",
    [
        ["reproduce", "--help"],
        ["--help"],
        ["reproduce", "--jobs=x"],
        ["reproduce", "--bogus"],
        ["nocommand"],
        [],
        ["rig"],
        ["run", "--help"],
    ],
)
def test_help_and_usage_errors(argv: list[str]) -> None:
    check_contract({}, argv)


def test_listing_sees_writes() -> None:
    """The 'nothing written' check notices a new file (the helper itself can fail)."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        before = _listing(root)
        (root / "x").write_text("1")
        assert _listing(root) != before


# ---------------------------------------------------------------------------------------
# reproduce: its flags and what --out may be (docs/reproduce.md)


def _stub_save(fig: Any, stem: str | Path, *, svg: bool = False) -> dict[str, Path]:
    from pneutrack.results import atomic_write_bytes

    stem = Path(stem)
    fmts = ("png", "svg") if svg else ("png",)
    return {f: atomic_write_bytes(stem.with_suffix(f".{f}"), b"not drawn") for f in fmts}


def _without_drawing(mp: pytest.MonkeyPatch) -> None:
    """Figures neither built nor drawn (most of a tiny reproduction's time), files written:
    the flags reach the figures only through the logs, which the figure tests cover."""
    from pneutrack.report import figures

    for name in ("run_figure", "overlay_figure", "controller_figure", "decoupling_figure"):
        mp.setattr(figures, name, lambda *a, **k: None)
    mp.setattr(figures, "save", _stub_save)


OUT_KINDS = ("new",) * 6 + ("empty", "previous", "file", "foreign", "cwd", "parent", "blank")


def _out_setup(kind: str) -> Callable[[Path], None]:
    def setup(root: Path) -> None:
        out = root / "out"
        if kind == "file":
            out.write_text("mine\n")
        elif kind == "empty":
            out.mkdir()
        elif kind == "foreign":
            out.mkdir()
            (out / "thesis.tex").write_text("mine\n")
        elif kind == "previous":  # what an earlier reproduction left (summary, a run)
            (out / "fig9a" / "p").mkdir(parents=True)
            (out / "metrics.json").write_text('{"runs": [], "claims": []}\n')
            (out / "fig9a" / "p" / "log.csv").write_text("t\n0.0\n")

    return setup


reproduce_scenarios = st.sampled_from(
    ("fig10b",) * 10 + ("fig9a", "fig9a,fig10b", "fig10b,fig10b", "nope", ",", "sc.toml")
)
reproduce_controllers = st.sampled_from(
    ("p",) * 10 + ("proposed", "noninteracting", "p,proposed", "p,p", "pid", ",")
)


@st.composite
def reproduce_case(
    draw: st.DrawFn,
) -> tuple[dict[str, bytes], list[str], Callable[[Path], None], int | None]:
    files: dict[str, bytes] = {}
    argv = ["reproduce", *rig_option(draw, files)]
    scenarios = draw(reproduce_scenarios)
    if "sc.toml" in scenarios:
        files["sc.toml"] = draw(scenario_file_text())
    argv += [f"--scenarios={scenarios}", f"--controllers={draw(reproduce_controllers)}"]
    argv += design_flags(draw) + flag(draw, "--plant", st.sampled_from(("rig", "paper", "x")), 3)
    argv += flag(draw, "--seed", number("0", "7", "4294967296"), 4)
    argv += flag(draw, "--jobs", st.sampled_from(("1",) * 4 + ("0", "-1", "x", "")), 4) or [
        "--jobs=1"  # no worker processes forked from the test process
    ]
    argv += [f"--duration={draw(number('0.02', '0.05'))}"] + switch(draw, "--svg", 4)
    kind = draw(st.sampled_from(OUT_KINDS))
    out = {"cwd": ".", "parent": "..", "blank": ""}.get(kind, "out")
    argv.append(f"--out={out}")
    return files, argv, _out_setup(kind), None


@settings(SETTINGS, max_examples=80)
@given(reproduce_case())
def test_fuzz_reproduce(
    case: tuple[dict[str, bytes], list[str], Callable[[Path], None], int | None],
) -> None:
    with pytest.MonkeyPatch.context() as mp:
        _without_drawing(mp)
        check_contract(*case)


@st.composite
def reproduce_out_case(
    draw: st.DrawFn,
) -> tuple[dict[str, bytes], list[str], Callable[[Path], None], int | None]:
    """Only --out varies, the rest is a valid tiny reproduction: every kind of --out is
    reached, and whether it is refused is known."""
    kind = draw(st.sampled_from(sorted(set(OUT_KINDS))))
    out = {"cwd": ".", "parent": "..", "blank": ""}.get(kind, "out")
    argv = ["reproduce", "--scenarios=fig10b", "--controllers=p", "--duration=0.02", "--jobs=1"]
    argv += switch(draw, "--svg", 2) + [f"--out={out}"]
    return {}, argv, _out_setup(kind), 0 if kind in ("new", "empty", "previous") else 2


@settings(SETTINGS, max_examples=20)
@given(reproduce_out_case())
def test_fuzz_reproduce_out(
    case: tuple[dict[str, bytes], list[str], Callable[[Path], None], int | None],
) -> None:
    with pytest.MonkeyPatch.context() as mp:
        _without_drawing(mp)
        check_contract(*case)


# ---------------------------------------------------------------------------------------
# rig-server: argument parsing and validation, never left serving

GOOD_KEY = b"00112233445566778899aabbccddeeff\n"
KEY_FILES = {
    "good": (GOOD_KEY, 0o600),
    "readable": (GOOD_KEY, 0o644),
    "short": (b"0011223344\n", 0o600),
    "not-hex": (b"zz" * 20 + b"\n", 0o600),
    "binary": (b"\xff\xfe" * 20, 0o600),
}


@st.composite
def rig_server_case(draw: st.DrawFn) -> tuple[dict[str, bytes], list[str], Callable[[Path], None]]:
    files: dict[str, bytes] = {}
    argv = ["rig-server", *rig_option(draw, files)]
    # IP literals and /etc/hosts names only: no name is sent to a resolver
    hosts = ("127.0.0.1",) * 4 + ("localhost", "::1", "0.0.0.0", "192.0.2.1", "")
    argv += flag(draw, "--host", st.sampled_from(hosts), 2)
    key = draw(st.sampled_from((None,) * 3 + (*sorted(KEY_FILES), "missing", "dir")))
    if key is not None:
        argv.append(
            {"missing": "--key-file=nokey", "dir": "--key-file=."}.get(key, "--key-file=key")
        )
    argv += flag(draw, "--port", st.sampled_from(("0",) * 4 + ("65536", "-1", "x", "")), 3)
    argv += flag(draw, "--seed", number("0", "7", "4294967296"), 4)
    argv += flag(draw, "--watchdog-ms", number("20", "5", "1000", "1000.5"), 3)
    argv += flag(draw, "--n-samples", number("2", "10", "1000", "3600001"), 2)
    argv += flag(draw, "--rt-priority", st.sampled_from(("0", "5", "99", "100", "-1", "x")), 3)
    argv += switch(draw, "--no-truth", 4)

    def setup(root: Path) -> None:
        if key in KEY_FILES:
            data, mode = KEY_FILES[key]
            (root / "key").write_bytes(data)
            (root / "key").chmod(mode)

    return files, argv, setup


def _serve_once(self: Any, on_ready: Callable[[tuple[str, int]], None] | None = None) -> None:
    if on_ready is not None:
        on_ready(self.address)


@contextlib.contextmanager
def _rig_server_in_process() -> Any:
    """``rig-server`` run by ``main``: serve_forever returns once ready; SCHED_FIFO is
    recorded, never asked for the test process; $PNEUTRACK_RIG_KEY is unset; the SIGTERM
    handler the command installs is put back. Yields the priorities asked for."""
    import signal

    from pneutrack.rig import clock, udp_server
    from pneutrack.rig.protocol import KEY_ENV

    asked: list[int] = []

    def priority(n: int) -> str:
        asked.append(n)
        return f"SCHED_FIFO {n} (not asked: test)"

    term = signal.getsignal(signal.SIGTERM)
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.delenv(KEY_ENV, raising=False)
            mp.setattr(udp_server.RigServer, "serve_forever", _serve_once)
            mp.setattr(clock, "request_realtime_priority", priority)
            yield asked
    finally:
        signal.signal(signal.SIGTERM, term)


@settings(SETTINGS, max_examples=80)
@given(rig_server_case())
def test_fuzz_rig_server(case: tuple[dict[str, bytes], list[str], Callable[[Path], None]]) -> None:
    """A valid command line binds, says it listens and stops at once; never left serving."""
    with _rig_server_in_process():
        check_contract(*case)


@pytest.mark.parametrize(
    ("argv", "key", "needle"),
    [
        (["--rt-priority=5", "--key-file=nokey"], None, "--key-file nokey: No such file"),
        (["--rt-priority=5", "--rig=nope.toml"], None, "rig file 'nope.toml' not found"),
        (
            ["--host=192.0.2.1", "--key-file=key"],
            GOOD_KEY,
            "--host 192.0.2.1 --port 0: cannot bind",
        ),
        (["--host=::1"], None, "--host ::1 --port 0: cannot bind"),
    ],
    ids=["priority-then-key", "priority-then-rig", "warning-then-bind", "ipv6"],
)
def test_rig_server_refuses_before_any_notice(
    tmp_path: Path, argv: list[str], key: bytes | None, needle: str
) -> None:
    """Found by test_fuzz_rig_server: SCHED_FIFO was asked for and announced, and the
    beyond-loopback WARNING printed, before the key, the rig and the bind were checked, so
    exit 2 came with two lines on stderr; a failed bind left its socket open and did not
    name --host."""
    if key is not None:
        (tmp_path / "key").write_bytes(key)
        (tmp_path / "key").chmod(0o600)
    with _rig_server_in_process() as asked, contextlib.chdir(tmp_path):
        code, err = call(["rig-server", *argv])
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and needle in lines[0], err
    assert asked == []
