"""Scenarios: builtin files, references, round trip, refusal of bad files."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pneutrack.errors import ScenarioError
from pneutrack.params import RigParams
from pneutrack.scenarios import ALIASES, SCENARIOS, PaperInfo, load_scenario, parse_scenario


@pytest.mark.parametrize("name", SCENARIOS)
def test_builtin_scenarios_load_check_and_round_trip(name: str, rig: RigParams) -> None:
    sc = load_scenario(name, rig)
    assert sc.name == name and sc.steady and sc.paper.figure and sc.paper.controllers
    again = parse_scenario(tomllib.loads(sc.to_toml()), sc.source)
    assert again == sc
    r = sc.references(rig)
    assert r.shape == (round(sc.duration / rig.timing.Ts), 2)
    np.testing.assert_array_equal(r[0], [rig.paper.F0, rig.paper.x0])


def test_builtin_paper_metadata_is_consistent() -> None:
    """Every figure of the paper's Section 5 is shown by exactly one builtin scenario per
    controller; Figs. 7 and 8 share fig8a/b (one experiment each), the names fig7a/b load
    them, and no two builtins have the same references (each experiment runs once)."""
    by = {n: load_scenario(n) for n in SCENARIOS}
    shown = {f: n for n, sc in by.items() for f, _ in sc.paper.shown}
    assert shown == {
        "Fig. 7(a)": "fig8a", "Fig. 7(b)": "fig8b", "Fig. 8(a)": "fig8a", "Fig. 8(b)": "fig8b",
        "Fig. 9(a)": "fig9a", "Fig. 9(b)": "fig9b", "Fig. 10(a)": "fig10a", "Fig. 10(b)": "fig10b",
    }  # fmt: skip
    assert by["fig8a"].paper.shows("Fig. 7", "p") and by["fig8a"].paper.shows("Fig. 8", "proposed")
    assert not by["fig8a"].paper.shows("Fig. 7", "proposed")
    assert by["fig8a"].paper.figure_for("p") == "Fig. 7(a)"
    assert by["fig8a"].paper.figure_for("noninteracting") == "Figs. 7(a), 8(a)"
    assert by["fig8a"].paper.figure_groups == ("Fig. 8", "Fig. 7")
    for alias, name in ALIASES.items():
        assert load_scenario(alias) == by[name]
    refs = [(sc.duration, sc.components, sc.steady) for sc in by.values()]
    assert len(set(map(repr, refs))) == len(refs)
    assert not any(sc.paper.compare_with for sc in by.values())
    assert by["fig10b"].paper.figure_group == "Fig. 10"
    kinds = {n: sc.reference_kind for n, sc in by.items()}
    assert kinds == {
        "fig8a": "steps", "fig8b": "steps",
        "fig9a": "step/sine", "fig9b": "step/sine", "fig10a": "sine/sine", "fig10b": "sine/sine",
    }  # fmt: skip
    assert by["fig8b"].step_heights("F") == (-500.0,)


def test_metadata_round_trips_and_legacy_files_are_read() -> None:
    sc = parse_scenario(
        tomllib.loads(
            'name = "a-x"\nduration = 2.0\nderived_from = "a"\n'
            '[paper]\nfigure = "Fig. 7(c)"\ncontrollers = ["p"]\ncompare_with = "b"\n'
        )
    )
    assert sc.paper == PaperInfo("Fig. 7(c)", ("p",), "b") and sc.derived_from == "a"
    assert parse_scenario(tomllib.loads(sc.to_toml())) == sc
    old = parse_scenario(
        tomllib.loads('name = "a"\nduration = 1\npaper_figure = "Fig. 8(a)"\n'
                      'paper_controllers = ["proposed"]\n')
    )  # fmt: skip
    assert old.paper == PaperInfo("Fig. 8(a)", ("proposed",))
    assert old.paper_figure == "Fig. 8(a)" and old.paper_controllers == ("proposed",)
    both = parse_scenario(
        tomllib.loads('name = "s"\nduration = 1\n[paper]\nfigure = "Fig. 8(a)"\n'
                      'controllers = ["proposed"]\n'
                      'also = [{ figure = "Fig. 7(a)", controllers = ["p", "noninteracting"] }]\n')
    )  # fmt: skip
    assert both.paper.also == (("Fig. 7(a)", ("p", "noninteracting")),)
    assert parse_scenario(tomllib.loads(both.to_toml())) == both
    assert both.paper.all_controllers == ("proposed", "p", "noninteracting")
    assert both.paper.figures_text == "Fig. 7(a) (p, noninteracting), Fig. 8(a) (proposed)"


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            '[paper]\nfigur = "Fig. 1"\n',
            "[paper]: unknown key 'figur', allowed also, compare_with, controllers, figure",
        ),
        (
            '[paper]\ncontrollers = ["pid"]\n',
            "[paper]: controllers has 'pid', allowed p, noninteracting, proposed",
        ),
        ('[paper]\ncontrollers = "p"\n', "[paper]: controllers = 'p' must be a list of strings"),
        ("[paper]\nfigure = 7\n", "[paper]: figure = 7 must be a string"),
        ('[paper]\ncompare_with = "a"\n', "compare_with = 'a' must be the name of another"),
        ("paper = 1\n", "[paper] must be a table"),
        ('[paper]\nfigure = "Fig. 1"\nalso = 1\n', "also = 1 must be an array of tables"),
        ('[paper]\nfigure = "Fig. 1"\nalso = [1]\n', "[paper] also[0] must be a table"),
        (
            '[paper]\nfigure = "Fig. 1"\nalso = [{ figure = "Fig. 2" }]\n',
            "also[0]: give a figure and a non-empty list of controllers",
        ),
        (
            '[paper]\nfigure = "F"\nalso = [{ figure = "G", controllers = ["q"] }]\n',
            "also[0]: controllers has 'q', allowed",
        ),
        (
            '[paper]\nalso = [{ figure = "G", controllers = ["p"] }]\n',
            "also needs the figure the scenario is named for",
        ),
        ('derived_from = "a"\n', "derived_from = 'a' must be the name of another scenario"),
        (
            'paper_figure = "Fig. 1"\n[paper]\nfigure = "Fig. 1"\n',
            "'paper_figure' and a [paper] table",
        ),
    ],
)
def test_bad_paper_metadata_is_refused(tmp_path: Path, text: str, needle: str) -> None:
    f = tmp_path / "s.toml"
    f.write_text('name = "a"\nduration = 1\n' + text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f)
    assert needle in str(exc.value)
    assert "scenario 'a'" in str(exc.value)


def test_fig7a_references(rig: RigParams) -> None:
    r = load_scenario("fig7a").references(rig)
    k = round(0.5 / rig.timing.Ts)
    np.testing.assert_array_equal(r[k - 1], [0.0, 0.143])
    np.testing.assert_allclose(r[k], [500.0, 0.193], rtol=1e-15, atol=0)


def test_sine_starts_at_zero_and_has_its_amplitude(rig: RigParams) -> None:
    sc = load_scenario("fig10b")
    t = np.arange(0, 8, 1e-3)
    d = sc.deviations(t)
    assert not d[t < 0.5].any()  # nothing before the start
    np.testing.assert_allclose(np.abs(d[:, 0]).max(), 300.0, rtol=1e-6, atol=0)
    np.testing.assert_allclose(np.abs(d[:, 1]).max(), 0.04, rtol=1e-6, atol=0)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('name = "a"\n', "missing key 'duration'"),
        ('name = "a"\nduration = -1\n', "duration = -1 must be > 0"),
        ('name = "a"\nduration = 1\nfoo = 2\n', "unknown key 'foo'"),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = [{ t = 0.1 }]\n', "missing key 'height'"),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = [{ t = 2.0, height = 1 }]\n', "after the end"),
        (
            'name = "a"\nduration = 1\n[x_ref]\nsines = [{ amplitude = 0.01, frequency = 0 }]\n',
            "frequency = 0",
        ),
        (
            'name = "a"\nduration = 1\n[metrics]\nsteady = [[0.5, 2.0]]\n',
            "need t0 < t1 <= duration",
        ),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = [{ t = 0.1, height = 5000.0 }]\n', "F_limit"),
        (
            'name = "a"\nduration = 1\n[x_ref]\nsteps = [{ t = 0.1, height = -0.14 }]\n',
            "soft limits",
        ),
        ("name = [\n", "not valid TOML"),
        # Found by tests/test_fuzz_cli.py: a TypeError traceback ('int' is not iterable).
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = 5\n', "steps = 5 must be an array"),
        ('name = "a"\nduration = 1\n[x_ref]\nsines = 0.5\n', "sines = 0.5 must be an array"),
        ('name = "a"\nduration = 1\n[metrics]\nsteady = 1\n', "steady = 1 must be an array"),
        ('name = "a"\nduration = 1\n[F_ref]\nsteps = { t = 0 }\n', "must be an array"),
    ],
)
def test_malformed_or_out_of_range_files_are_refused(
    tmp_path: Path, rig: RigParams, text: str, needle: str
) -> None:
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f, rig)
    assert needle in str(exc.value)


def test_unknown_name() -> None:
    with pytest.raises(ScenarioError, match="allowed fig7a"):
        load_scenario("fig11")


@pytest.mark.parametrize(
    "name", ["..", ".", "../escape", "/tmp/abs", "a/b", "a\\b", "-x", ".hidden", "a b", "x" * 65,
             "a\n", "fig7a\x00"],
)  # fmt: skip
def test_names_that_are_not_names_are_refused(name: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({"name": name, "duration": 1.0}, "s.toml")
    msg = str(exc.value)
    assert "\n" not in msg
    assert f"name = {name!r}: allowed letters, digits" in msg


@pytest.mark.parametrize("name", [*SCENARIOS, "my_run.2", "A-b_c.d", "x" * 64, "7"])
def test_names_that_are_names_are_kept(name: str) -> None:
    assert parse_scenario({"name": name, "duration": 1.0}).name == name


def test_a_cut_scenario_reads_back(rig: RigParams) -> None:
    """Found by tests/test_fuzz_cli.py: 'simulate --duration 0.05' wrote a scenario.toml with
    fig7a's step at 0.5 s, after the end, which parse_scenario refuses ('report' then failed)."""
    cut = load_scenario("fig7a").with_duration(0.05)
    back = parse_scenario(tomllib.loads(cut.to_toml()))
    assert back.duration == 0.05
    assert all(s.t <= 0.05 for s in back.steps)
    np.testing.assert_array_equal(back.references(rig), cut.references(rig))
    np.testing.assert_array_equal(
        cut.references(rig), load_scenario("fig7a").references(rig)[: len(cut.references(rig))]
    )


# ---------------------------------------------------------------- the other kinds of reference

EVERY_KIND = """
name = "every-kind"
description = "one of each kind"
duration = 4.0

[F_ref]
steps = [{ t = 0.5, height = 20.0 }]
sines = [{ t = 0.5, amplitude = 10.0, frequency = 1.0 }]
ramps = [{ t = 1.0, rate = 50.0, duration = 0.5 }, { t = 2.0, rate = -50.0, duration = 0.5 }]
chirps = [{ t = 0.2, amplitude = 30.0, f0 = 0.5, f1 = 8.0, duration = 3.0, sweep = "linear" }]
prbs = [{ t = 0.1, amplitude = 15.0, clock = 0.05, duration = 3.5, seed = 7 }]
csv = [{ file = "ref.csv", column = "F", scale = 2.0 }]

[x_ref]
chirps = [{ t = 0.5, amplitude = 0.005, f0 = 4.0, f1 = 0.5, duration = 2.0 }]
prbs = [{ t = 0.0, amplitude = 0.002, clock = 0.1, duration = 4.0, seed = 0 }]
csv = [{ file = "ref.csv", column = "x", t = 1.0, time_column = "time", scale = 0.5 }]
ramps = [{ t = 3.0, rate = 0.01, duration = 1.0 }]

[metrics]
steady = [[3.0, 4.0]]
"""
REF_CSV = "time,F,x,t\n0.0,0.0,0.0,0.0\n1.0,10.0,0.004,1.0\n2.0,-5.0,-0.002,2.0\n"


def _every_kind(tmp_path: Path) -> Path:
    (tmp_path / "ref.csv").write_text(REF_CSV)
    f = tmp_path / "every.toml"
    f.write_text(EVERY_KIND)
    return f


def test_every_kind_parses_sums_and_round_trips(
    tmp_path: Path, rig: RigParams, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(Path("/"))  # the csv path is relative to the scenario file, not here
    sc = load_scenario(_every_kind(tmp_path), rig)
    assert [len(getattr(sc, k)) for k in ("steps", "sines", "ramps", "chirps", "prbs", "csv")] \
        == [1, 1, 3, 2, 2, 2]  # fmt: skip
    assert sc.reference_kind == "steps+sines+ramps+chirps+prbs+csv"
    assert sc.csv[0].file == str((tmp_path / "ref.csv").resolve())
    assert sc.chirps[1].sweep == "log" and sc.csv[0].time_column == "t"
    # parse(to_toml) is equal, from any directory (to_toml writes the csv's absolute path).
    monkeypatch.chdir(tmp_path / "..")
    again = parse_scenario(tomllib.loads(sc.to_toml()), sc.source)
    assert again == sc
    np.testing.assert_array_equal(again.references(rig), sc.references(rig))
    # The deviations are the sum of the components, each by its own generator.
    t = np.arange(0, 4.0, 1e-3)
    d = sc.deviations(t)
    for ch, col in (("F", 0), ("x", 1)):
        parts = sum((c.at(t) for c in sc.components if c.channel == ch), np.zeros_like(t))
        np.testing.assert_array_equal(d[:, col], parts)
    # The csv replay on x: 0.5 * x(t - 1), linear between rows, the last value held.
    cx = sc.csv[1].at(np.array([0.5, 1.5, 2.0, 3.5]))
    np.testing.assert_allclose(cx, [0.0, 0.001, 0.002, -0.001], rtol=1e-12, atol=1e-18)


def test_ident_like_shapes_keep_their_kind_names() -> None:
    base = 'name = "a"\nduration = 2.0\n'
    kinds = {
        "[x_ref]\nramps = [{ t = 0, rate = 0.01, duration = 1 }]\n": "ramps",
        "[x_ref]\nprbs = [{ t = 0, amplitude = 0.01, clock = 0.1, duration = 1, seed = 1 }]\n":
            "prbs",
        "[F_ref]\nsteps = [{ t = 0, height = 1 }]\n[x_ref]\nramps = "
        "[{ t = 0, rate = 0.01, duration = 1 }]\n": "steps+ramps",
        "[F_ref]\nchirps = [{ t = 0, amplitude = 1, f0 = 1, f1 = 2, duration = 1 }]\n": "chirps",
    }  # fmt: skip
    for text, kind in kinds.items():
        assert parse_scenario(tomllib.loads(base + text)).reference_kind == kind


def test_a_cut_scenario_drops_components_after_its_end_and_reads_back(
    tmp_path: Path, rig: RigParams
) -> None:
    sc = load_scenario(_every_kind(tmp_path), rig)
    cut = sc.with_duration(0.3)
    assert not cut.steps and not cut.ramps and len(cut.chirps) == 1 and len(cut.prbs) == 2
    assert [c.channel for c in cut.csv] == ["F"]  # the x replay starts at 1 s
    assert cut.sines == sc.sines  # sines are kept, as they always were
    back = parse_scenario(tomllib.loads(cut.to_toml()), cut.source)
    assert back == cut
    np.testing.assert_array_equal(
        cut.references(rig), sc.references(rig)[: len(cut.references(rig))]
    )


def _kind_case(table: str, body: str) -> str:
    return f'name = "a"\nduration = 2.0\n[{table}]\n{body}\n'


BAD_KINDS = [
    ("F_ref", "ramps = [{ t = 0.1, rate = 1.0 }]", "[F_ref] ramps[0]: missing key 'duration'"),
    ("F_ref", "ramps = [{ t = 0.1, rate = 1.0, duration = 0 }]", "duration = 0 must be > 0"),
    ("F_ref", "ramps = [{ t = 0.1, rate = nan, duration = 1 }]", "rate = nan must be a finite"),
    ("F_ref", "ramps = [{ t = 3, rate = 1, duration = 1 }]", "t = 3.0 s is after the end"),
    ("F_ref", "ramps = [{ t = -1, rate = 1, duration = 1 }]", "t = -1 must be >= 0"),
    ("x_ref", "ramps = [{ t = 0, rate = 1, duration = 1, v = 2 }]",
     "ramps[0]: unknown key 'v', allowed duration, rate, t"),
    ("x_ref", "ramps = 3", "ramps = 3 must be an array of tables { t, rate, duration }"),
    ("x_ref", "ramps = [3]", "ramps[0] must be a table { t, rate, duration }"),
    ("x_ref", "chirps = [{ t = 0, amplitude = 0.01, f0 = 0, f1 = 2, duration = 1 }]",
     "chirps[0]: f0 = 0 must be > 0"),
    ("x_ref", "chirps = [{ t = 0, amplitude = 0.01, f0 = 1, f1 = -2, duration = 1 }]",
     "f1 = -2 must be > 0"),
    ("x_ref", 'chirps = [{ t = 0, amplitude = 0.01, f0 = 1, f1 = 2, duration = 1, '
     'sweep = "exp" }]', "sweep = 'exp', allowed log, linear"),
    ("x_ref", "chirps = [{ t = 0, amplitude = inf, f0 = 1, f1 = 2, duration = 1 }]",
     "amplitude = inf must be a finite number"),
    ("F_ref", "prbs = [{ t = 0, amplitude = 1, clock = 0.1, duration = 1 }]",
     "prbs[0]: missing key 'seed'"),
    ("F_ref", "prbs = [{ t = 0, amplitude = 1, clock = 0.1, duration = 1, seed = 1.5 }]",
     "seed = 1.5 must be an integer >= 0"),
    ("F_ref", "prbs = [{ t = 0, amplitude = 1, clock = 0.1, duration = 1, seed = -1 }]",
     "seed = -1 must be an integer >= 0"),
    ("F_ref", "prbs = [{ t = 0, amplitude = 1, clock = 0, duration = 1, seed = 1 }]",
     "clock = 0 must be > 0"),
    ("F_ref", "prbs = [{ t = 0, amplitude = 1, clock = 1e-12, duration = 1, seed = 1 }]",
     "prbs[0]: a PRBS of duration / clock = 1e+12 clock periods: allowed up to 16777215"),
    ("F_ref", 'csv = [{ column = "F" }]', "csv[0]: missing key 'file'"),
    ("F_ref", 'csv = [{ file = "gone.csv", column = "F" }]', "gone.csv' not found"),
    ("F_ref", 'csv = [{ file = "r.csv", column = "G" }]', "no column 'G' in the header"),
    ("F_ref", 'csv = [{ file = "r.csv", column = "F", time_column = "s" }]',
     "no column 's' in the header, allowed 't', 'F', 'N'"),
    ("F_ref", 'csv = [{ file = "r.csv", column = "N" }]', "line 3: N = 'nan' must be a finite"),
    ("F_ref", 'csv = [{ file = "back.csv", column = "F" }]',
     "t must strictly increase: line 3 has 0.5 after 1.0"),
    ("F_ref", 'csv = [{ file = "", column = "F" }]', "file = '' must be a non-empty string"),
    ("F_ref", 'csv = [{ file = "r.csv", column = 3 }]', "column = 3 must be a non-empty string"),
    ("F_ref", 'csv = [{ file = "r.csv", column = "F", scale = "big" }]',
     "scale = 'big' must be a finite number"),
    ("F_ref", "prbs = [{ t = 0.1, amplitude = 1000.0, clock = 0.1, duration = 1, seed = 3 }]",
     "|F_ref| reaches 1000 N, above [safety] F_limit = 900 N"),
    ("x_ref", "ramps = [{ t = 0.1, rate = 0.2, duration = 1 }]", "x_soft_min/max"),
    ("x_ref", "chirps = [{ t = 0, amplitude = 0.01, f0 = 1, f1 = 500, duration = 1 }]",
     "a chirp on x_ref at 500.0 Hz is at or above the Nyquist frequency 500 Hz"),
    ("x_ref", "chirps = [{ t = 0, amplitude = 0.01, f0 = 600, f1 = 1, duration = 1 }]",
     "a chirp on x_ref at 600.0 Hz is at or above the Nyquist"),
    ("F_ref", "prbs = [{ t = 0, amplitude = 1, clock = 0.0005, duration = 1, seed = 1 }]",
     "a PRBS on F_ref has clock = 0.0005 s, allowed >= Ts = 0.001 s"),
]  # fmt: skip


def _bad_files(tmp_path: Path) -> None:
    (tmp_path / "r.csv").write_text("t,F,N\n0,1,1\n1,2,nan\n")
    (tmp_path / "back.csv").write_text("t,F\n1.0,1\n0.5,2\n")


@pytest.mark.parametrize(("table", "body", "needle"), BAD_KINDS)
def test_bad_components_are_refused_in_one_line_naming_the_key(
    tmp_path: Path, rig: RigParams, table: str, body: str, needle: str
) -> None:
    _bad_files(tmp_path)
    f = tmp_path / "s.toml"
    f.write_text(_kind_case(table, body))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(f, rig)
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg and msg.startswith("scenario 'a'"), msg


@pytest.mark.parametrize(("table", "body", "needle"), BAD_KINDS[::3])
def test_simulate_refuses_a_bad_component_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, body: str, needle: str
) -> None:
    from pneutrack.cli import main

    _bad_files(tmp_path)
    f = tmp_path / "bad.toml"
    f.write_text(_kind_case(table, body))
    assert main(["simulate", "--scenario", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("pneutrack: warning")]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_a_csv_reference_runs_through_simulate(tmp_path: Path) -> None:
    """A replayed reference is what the run's log records as F_ref (plus F0 = 0)."""
    from pneutrack.cli import main
    from pneutrack.results import read_log_csv

    (tmp_path / "ref.csv").write_text("t,F\n0,0\n0.1,50\n0.2,50\n")
    f = tmp_path / "replay.toml"
    f.write_text('name = "replay"\nduration = 0.2\n[F_ref]\ncsv = [{ file = "ref.csv", '
                 'column = "F" }]\n')  # fmt: skip
    assert main(["simulate", "--scenario", str(f), "--controller", "p",
                 "--out", str(tmp_path / "o")]) == 0  # fmt: skip
    log = read_log_csv(tmp_path / "o" / "log.csv")
    t, F_ref = log.data[:, 0], log.data[:, log.channels.index("F_ref")]
    np.testing.assert_allclose(F_ref, np.interp(t, [0, 0.1, 0.2], [0, 50, 50]), rtol=1e-12,
                               atol=1e-9)  # fmt: skip
    # The run directory's scenario reads back on its own (the csv by its absolute path).
    assert load_scenario(tmp_path / "o" / "scenario.toml").csv[0].file == str(
        (tmp_path / "ref.csv").resolve()
    )


# ---------------------------------------------------------------- the identification experiments


def test_ident_scenarios_are_builtin_but_not_the_papers(rig: RigParams) -> None:
    from pneutrack.scenarios import BUILTIN, IDENT_SCENARIOS

    assert IDENT_SCENARIOS == ("ident-hold", "ident-prbs", "ident-chirp", "ident-ramps")
    assert not set(IDENT_SCENARIOS) & set(SCENARIOS) and BUILTIN == SCENARIOS + IDENT_SCENARIOS
    kinds = {}
    for name in IDENT_SCENARIOS:
        sc = load_scenario(name, rig)
        assert sc.name == name and sc.source == f"builtin:{name}"
        assert sc.paper == PaperInfo() and sc.steady and sc.description
        assert parse_scenario(tomllib.loads(sc.to_toml()), sc.source) == sc
        # Safe on Table 1's rig: x within +-0.05 m of x0, |F| <= 400 N.
        r = sc.references(rig)
        assert np.abs(r[:, 1] - rig.paper.x0).max() <= 0.05 and np.abs(r[:, 0]).max() <= 400
        kinds[name] = sc.reference_kind
    assert kinds == {"ident-hold": "steps", "ident-prbs": "prbs", "ident-chirp": "chirps",
                     "ident-ramps": "ramps"}  # fmt: skip


def test_ident_references_are_what_their_files_say(rig: RigParams) -> None:
    hold = load_scenario("ident-hold").references(rig)
    k = [round(t / rig.timing.Ts) for t in (0.9, 2.0, 4.0, 7.0, 10.0)]
    np.testing.assert_array_equal(hold[k, 0], [0.0, 300.0, 0.0, -300.0, 0.0])
    assert np.all(hold[:, 1] == rig.paper.x0)
    ramps = load_scenario("ident-ramps")
    t = np.arange(0, ramps.duration, rig.timing.Ts)
    x = ramps.deviations(t)[:, 1]
    speeds = np.unique(np.round(np.abs(np.diff(x)) / rig.timing.Ts, 6))
    np.testing.assert_allclose(speeds, [0.0, 0.005, 0.01, 0.02, 0.05], rtol=0, atol=1e-6)
    np.testing.assert_allclose([x.min(), x.max()], [-0.03, 0.03], rtol=0, atol=1e-12)
    assert abs(x[-1]) < 1e-15 and not ramps.deviations(t)[:, 0].any()  # back at x0, F held
    prbs = load_scenario("ident-prbs").deviations(t[:20_000])
    assert set(np.unique(prbs[:, 0])) == {-150.0, 0.0, 150.0}
    assert set(np.unique(prbs[:, 1])) == {-0.01, 0.0, 0.01}


@pytest.mark.parametrize("name", ["ident-hold", "ident-prbs", "ident-chirp", "ident-ramps"])
def test_ident_scenarios_run_safely_under_p_on_the_virtual_rig(
    name: str, rig: RigParams, rig_plant: Any
) -> None:
    """The P controller on the virtual rig: no divergence (simulate raises), the measured
    position inside the soft limits and within 0.05 m of x0, |F| below the force limit."""
    from pneutrack.discrete import build_controller
    from pneutrack.sim import simulate

    sc = load_scenario(name, rig)
    res = simulate(rig_plant, build_controller(rig, "p"), sc.references(rig), seed=0)
    assert len(res) == sc.n_samples(rig)
    x, F = res.data[:, res.channels.index("x")], res.data[:, res.channels.index("F")]
    s = rig.safety
    assert np.all(np.isfinite(res.data))
    assert s.x_soft_min < x.min() and x.max() < s.x_soft_max
    assert np.abs(x - rig.paper.x0).max() < 0.05
    assert np.abs(F).max() < s.F_limit / 2  # far below: 360 N at most on the virtual rig


def test_the_ident_plan(rig: RigParams) -> None:
    from pneutrack.experiments import IDENT_PLAN, plan_scenarios
    from pneutrack.scenarios import IDENT_SCENARIOS

    assert IDENT_PLAN == tuple((n, "p") for n in IDENT_SCENARIOS)
    runs = plan_scenarios(rig=rig)
    assert [(sc.name, c) for sc, c in runs] == list(IDENT_PLAN)
    with pytest.raises(ScenarioError, match="plan: scenario 'fig99', allowed fig8a"):
        plan_scenarios((("fig99", "p"),))
    with pytest.raises(ScenarioError, match="controller 'pid', allowed p, noninteracting"):
        plan_scenarios((("ident-hold", "pid"),))


@pytest.mark.parametrize("name", ["ident-hold", "ident-prbs", "ident-chirp", "ident-ramps"])
def test_ident_scenarios_complete_in_the_real_time_loop_without_a_trip(
    name: str, tmp_path: Path
) -> None:
    """``run --backend sim --fast``: the interlocks of docs/safety.md (soft limits, force
    limit, frozen and stuck sensors) see the whole run and none trips."""
    import json

    from pneutrack.cli import main

    out = tmp_path / name
    assert main(["run", "--backend", "sim", "--scenario", name, "--controller", "p",
                 "--fast", "--out", str(out)]) == 0  # fmt: skip
    man = json.loads((out / "manifest.json").read_text())
    assert man["ended"] == "completed" and man["samples"] == man["samples_planned"]
    assert man["interlocks"]["trips"] == []


def test_a_csv_path_that_is_no_path_is_refused_in_one_line(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    head = 'name = "a"\nduration = 1\n[F_ref]\n'
    f.write_text(head + 'csv = [{ file = "a\\u0000b", column = "F" }]\n')
    with pytest.raises(ScenarioError, match=r"csv\[0\]: file = 'a\\x00b' is not a usable path"):
        load_scenario(f)
    (tmp_path / "d.csv").mkdir()
    f.write_text(head + 'csv = [{ file = "d.csv", column = "F" }]\n')
    with pytest.raises(ScenarioError, match="d.csv' cannot be read"):
        load_scenario(f)


def test_a_duration_that_overflows_in_samples_is_refused(rig: RigParams) -> None:
    """Found by tests/test_fuzz_cli.py: duration = 1.7e308 s gave duration / Ts = inf and
    an OverflowError traceback in n_samples."""
    sc = parse_scenario({"name": "a", "duration": 1.7976931348623157e308})
    assert sc.n_samples(rig) == 2**63
    with pytest.raises(ScenarioError, match="allowed up to 4000000 samples"):
        sc.check(rig)
