"""Tests of the reproduction: the run tree, progress, rebuilding without re-running, the
commands, and one end-to-end run of the real command whose claim verdicts are pinned."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

import pneutrack.reproduce.execution
import pneutrack.reproduce.rebuilding
import pneutrack.results
import pneutrack.sim
from pneutrack import cli
from pneutrack.commands import report as report_cmd
from pneutrack.commands import reproduce as reproduce_cmd
from pneutrack.errors import ParameterError, ScenarioError
from pneutrack.report.claims import evaluate_claims
from pneutrack.report.summary import BEYOND, BEYOND_LABEL, ReproduceSummary
from pneutrack.reproduce import plan, rebuild, reproduce
from pneutrack.reproduce.output import foreign_files
from pneutrack.results import read_json
from pneutrack.scenarios import PaperInfo, load_scenario

RUN_FILES = (
    "rig.toml",
    "scenario.toml",
    "controller.json",
    "log.csv",
    "manifest.json",
    "metrics.json",
)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[int, int, str]]]:
    out = tmp_path_factory.mktemp("small")
    calls: list[tuple[int, int, str]] = []
    reproduce(
        out, scenarios=["fig8a", "fig8b"], controllers=["p", "proposed", BEYOND], duration=1.5,
        jobs=1, progress=lambda i, n, o: calls.append((i, n, o.spec.key)),
    )  # fmt: skip
    return out, calls


def test_plan_adds_interaction_and_diagnostic_runs(rig: Any) -> None:
    specs = plan(rig)
    keys = [s.key for s in specs]
    # Four rows (the paper's three and the one beyond it) on the six scenarios (Figs. 7 and 8
    # share fig8a/b) and the two interaction halves, and the two diagnostics.
    assert len(keys) == len(set(keys)) == 6 * 4 + 2 * 4 + 2
    assert "fig8a-F-only/p" in keys and "fig8a-viscous-friction/proposed" in keys
    assert "fig10b/proposed-beyond" in keys and "fig8a-x-only/proposed-beyond" in keys
    assert not any(k.startswith("fig7") for k in keys)
    beyond = next(s for s in specs if s.key == "fig10b/proposed-beyond")
    assert (beyond.controller, beyond.anti_windup, beyond.shaping) == ("proposed", True, True)
    aw = next(s for s in specs if s.key == "fig8a-anti-windup/proposed")
    assert (aw.anti_windup, aw.shaping) == (True, False)  # the diagnostic, as it was
    fo = next(s for s in specs if s.key == "fig8a-F-only/p").scenario
    assert {s.channel for s in fo.steps} == {"F"}


def test_plan_refuses_unknown_names(rig: Any) -> None:
    with pytest.raises(ScenarioError):
        plan(rig, scenarios=["fig99"])
    with pytest.raises(ParameterError):
        plan(rig, controllers=["pid"])


def test_plan_refuses_a_controller_given_twice(rig: Any) -> None:
    """`--controllers p,p` ran fig10b/p twice into one run directory and listed it twice."""
    with pytest.raises(ParameterError, match="controller 'p' is given twice"):
        plan(rig, scenarios=["fig10b"], controllers=["p", "proposed", "p"])


def test_plan_checks_a_scenario_as_cut_to_duration(rig: Any) -> None:
    """A --duration too long for memory was refused only when the first run started,
    after the announcement line (two lines on stderr for exit 2)."""
    with pytest.raises(ScenarioError, match="allowed up to 4000000 samples"):
        plan(rig, scenarios=["fig10b"], controllers=["p"], duration=1e9)


def test_tree_layout(small: tuple[Path, list[tuple[int, int, str]]]) -> None:
    out, _ = small
    runs = ["fig8a/p", "fig8a/proposed", "fig8b/p", "fig8b/proposed", "fig8a-F-only/p",
            "fig8a-x-only/proposed", "fig8a-anti-windup/proposed"]  # fmt: skip
    for key in runs:
        for f in RUN_FILES + ("figure.png",):
            assert (out / key / f).is_file(), f"{key}/{f}"
        assert not (out / key / "figure.svg").exists()  # SVG only with svg=True
    for f in (
        "metrics.json",
        "summary.md",
        "report.html",
        "fig8b/overlay.png",
        "figures/decoupling.png",
        "figures/robustness.png",
    ):
        assert (out / f).is_file(), f
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'alt="loops broken at the plant input"' in html
    summary = read_json(out / "metrics.json")
    assert {(m["scenario"], m["controller"]) for m in summary["runs"]} >= {
        ("fig8a", "p"),
        ("fig8b", "proposed"),
    }
    assert set(summary["interaction"]) == {"p", "proposed", BEYOND}
    m = read_json(out / "fig8a" / "p" / "metrics.json")
    assert m["scenario"] == "fig8a" and m["controller"] == "p" and m["plant"] == "rig"
    assert m["paper_figure"] == "Fig. 7(a)"  # Fig. 7(a) shows P on fig8a's references
    assert set(m["whole"]) == {"e_f", "e_x"} and set(m["steady"]) == {"e_f", "e_x"}
    man = read_json(out / "fig8a" / "p" / "manifest.json")
    assert man["scenario"] == "fig8a" and man["seed"] == 0


def test_the_row_beyond_the_paper_is_in_every_table_and_runs_with_its_options(
    small: tuple[Path, list[tuple[int, int, str]]],
) -> None:
    """proposed-beyond: its own runs (the proposed controller with anti-windup, shaping and
    friction compensation, as the manifest and controller.json say), its own rows in
    metrics.json, summary.md and report.html under its label, its own evidence lines, and
    no part in any verdict."""
    out, _ = small
    summary: Any = read_json(out / "metrics.json")
    rows = [m for m in summary["runs"] if m["controller"] == BEYOND]
    assert {m["scenario"] for m in rows} == {"fig8a", "fig8b", "fig8a-F-only", "fig8a-x-only"}
    assert all(m["variant"] == {"viscous_only": False, "anti_windup": True, "shaping": True,
                                "friction_comp": True}
               for m in rows)  # fmt: skip
    paper = [m for m in summary["runs"] if m["controller"] != BEYOND]
    # as written before the options existed
    assert all("shaping" not in m["variant"] and "friction_comp" not in m["variant"] for m in paper)
    assert BEYOND in summary["transient_invariance"] and BEYOND not in summary["linear"]
    for sc in ("fig8a", "fig8b", "fig8a-F-only"):
        man = read_json(out / sc / BEYOND / "manifest.json")
        assert man["controller"] == "proposed" and man["anti_windup"] is True
        assert man["shaping"]["rate_x"] > 0 and man["group"] in ("paper", "interaction")
        ctrl: Any = read_json(out / sc / BEYOND / "controller.json")
        dis = ctrl["discrete"]  # a controller file (docs/controller-file.md)
        assert dis["anti_windup"] is True and dis["shaping"]["tau_x"] > 0
        assert man["friction_comp"]["F_s"] > 0 and dis["friction_comp"]["F_s"] > 0
    plain = read_json(out / "fig8a" / "proposed" / "manifest.json")
    assert plain["anti_windup"] is False and plain["shaping"] is None
    assert plain["friction_comp"] is None
    md = (out / "summary.md").read_text(encoding="utf-8")
    assert f"| fig8a | {BEYOND_LABEL} |" in md and f"{BEYOND_LABEL}, not in the verdict" in md
    html = (out / "report.html").read_text(encoding="utf-8")
    assert f"<td>fig8a</td><td>{BEYOND_LABEL}</td>" in html and "not in the verdict" in html
    # The verdicts are those of the paper's controllers alone, value for value.
    rec = ReproduceSummary.from_dict(
        summary, lambda n: load_scenario(next((out / n).glob("*/scenario.toml")))
    )
    alone = replace(
        rec,
        runs=tuple(r for r in rec.runs if r.controller != BEYOND),
        interaction={c: v for c, v in rec.interaction.items() if c != BEYOND},
        transient_invariance={c: v for c, v in rec.transient_invariance.items() if c != BEYOND},
    )
    assert evaluate_claims(alone) == rec.claims
    assert all(BEYOND not in json.dumps(c) for c in summary["claims"])


def test_progress_counts_every_run(small: tuple[Path, list[tuple[int, int, str]]]) -> None:
    _, calls = small
    n = calls[0][1]
    assert [c[0] for c in calls] == list(range(1, n + 1)) and all(c[1] == n for c in calls)
    assert len({c[2] for c in calls}) == n == 6 + 6 + 2


def test_rebuild_does_not_simulate(
    small: tuple[Path, list[tuple[int, int, str]]], monkeypatch: pytest.MonkeyPatch
) -> None:
    out, _ = small
    before: Any = read_json(out / "metrics.json")  # a JSON tree, indexed freely below

    def boom(*a: Any, **k: Any) -> None:
        raise AssertionError("rebuild must not simulate")

    monkeypatch.setattr(pneutrack.sim, "simulate", boom)
    reads: list[Path] = []
    read_log = pneutrack.results.read_log_csv

    def counting(path: Any, **kw: Any) -> Any:
        reads.append(Path(path))
        return read_log(path, **kw)

    monkeypatch.setattr(pneutrack.reproduce.rebuilding, "read_log_csv", counting)
    (out / "report.html").unlink()
    (out / "fig8a" / "overlay.png").unlink()
    after: Any = rebuild(out, jobs=1, recompute=True).to_dict()  # a JSON tree
    assert (out / "report.html").is_file() and (out / "fig8a" / "overlay.png").is_file()
    # Each log is read once: metrics, run figure, overlay and step responses from one read.
    assert len(reads) == len(set(reads)) == len(after["runs"])
    # Metrics recomputed from log.csv (written with %.17g) equal those computed in the run.
    b = {(m["scenario"], m["controller"]): m for m in before["runs"]}
    for m in after["runs"]:
        ref = b[(m["scenario"], m["controller"])]
        for part in ("whole", "steady"):
            for key in ("e_f", "e_x"):
                for stat in ("mean", "std", "rms", "max_abs"):
                    got, want = m[part][key][stat], ref[part][key][stat]
                    if want is None:  # no steady window in these 1.5 s runs
                        assert got is None
                    else:
                        assert got == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert after["claims"] == before["claims"]


def test_rebuild_without_recompute_gives_the_same_summary(
    small: tuple[Path, list[tuple[int, int, str]]], tmp_path: Path
) -> None:
    """From each run's metrics.json and scenario.toml (RunRecord.from_dict), the rebuilt
    summary is the one the run wrote, number for number."""
    out, _ = small
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    before = read_json(copy / "metrics.json")
    assert rebuild(copy, jobs=1, figures=False).to_dict() == before
    assert read_json(copy / "metrics.json") == before


def test_rebuild_of_a_tree_written_before_scenario_metadata(
    small: tuple[Path, list[tuple[int, int, str]]], tmp_path: Path
) -> None:
    """Trees of earlier versions have scenario.toml files without [paper] compare_with and
    without derived_from (paper_figure and paper_controllers at the top level): rebuilt,
    they give the same claims."""
    out, _ = small
    old = tmp_path / "old"
    shutil.copytree(out, old)
    before = read_json(old / "metrics.json")
    for f in old.glob("*/*/scenario.toml"):
        sc = load_scenario(f)
        text = replace(sc, paper=PaperInfo(), derived_from="").to_toml()
        if sc.paper.figure:
            ctrls = ", ".join(f'"{c}"' for c in sc.paper.controllers)
            text = f'paper_figure = "{sc.paper.figure}"\npaper_controllers = [{ctrls}]\n' + text
        f.write_text(text, encoding="utf-8")
    after = rebuild(old, jobs=1, figures=False, recompute=True).to_dict()
    assert after["claims"] == before["claims"]


def test_reproduce_reads_nothing_back_from_disk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The runs' metrics, logs and step responses stay in memory: the summary, the
    interaction, the transient invariance and the overlays read no file back."""

    def boom(*a: Any, **k: Any) -> None:
        raise AssertionError(f"read back from disk: {a}")

    for name, mod in list(sys.modules.items()):
        for fn in ("read_log_csv", "read_json"):
            if name.startswith("pneutrack") and hasattr(mod, fn):
                monkeypatch.setattr(mod, fn, boom)
    summary = reproduce(
        tmp_path, scenarios=["fig8a", "fig8b"], controllers=["p", "proposed"], duration=1.0,
        jobs=1,
    )  # fmt: skip
    assert set(summary.interaction) == {"p", "proposed"}
    assert set(summary.transient_invariance) == {"p", "proposed"}
    assert (tmp_path / "fig8b" / "overlay.png").is_file()


def _parse(mod: Any, argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    args = p.parse_args(argv)
    args.argv = ["pneutrack", mod.NAME, *argv]
    args.command = mod.NAME
    return args


def test_commands_run_and_print_progress(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    argv = ["--out", str(out), "--scenarios", "fig10b", "--controllers", "p,proposed",
            "--duration", "1.0", "--jobs", "1"]  # fmt: skip
    args = _parse(reproduce_cmd, argv)
    assert reproduce_cmd.run(args) == 0
    cap = capsys.readouterr()
    assert "[1/2] fig10b/p" in cap.err and "[2/2] fig10b/proposed" in cap.err
    assert "RMS e_x [mm]" in cap.out
    assert report_cmd.run(_parse(report_cmd, [str(out), "--jobs", "1", "--no-figures"])) == 0


def test_report_command_on_an_empty_directory_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="no run directory"):
        report_cmd.run(_parse(report_cmd, [str(tmp_path)]))


def test_cli_bad_scenario_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["reproduce", "--out", str(tmp_path), "--scenarios", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown scenario" in err[0]


def test_end_to_end_reproduce_pins_the_verdicts(tmp_path: Path) -> None:
    """The real command, every scenario and controller on the virtual rig (about 25 s)."""
    out = tmp_path / "full"
    if "reproduce" in cli.COMMANDS:
        cmd = [sys.executable, "-m", "pneutrack", "reproduce", "--out", str(out)]
    else:  # the command module, until pneutrack.cli registers it
        code = (
            "import sys, argparse; from pneutrack.commands import reproduce as m; "
            "p = argparse.ArgumentParser(); m.add_arguments(p); a = p.parse_args(sys.argv[1:]); "
            "a.argv = ['pneutrack', 'reproduce', *sys.argv[1:]]; sys.exit(m.run(a))"
        )
        cmd = [sys.executable, "-c", code, "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "[34/34]" in res.stderr
    summary = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    v = {c["id"]: c for c in summary["claims"]}
    # What the virtual rig supports ...
    agree = ("p-interaction", "p-vibration", "p-transient-changes", "fig8-std-e_f",
             "smaller-sine-sine")  # fmt: skip
    for cid in agree:
        assert v[cid]["verdict"] == "agrees", cid
    # ... what it cannot tell: both means lie within two standard errors of the limit ...
    for cid in ("fig8-mean-e_x", "fig8-mean-e_f"):
        assert v[cid]["verdict"] == "indeterminate", cid
    # ... and what it does not, each with its measured reason.
    assert v["fig8-std-e_x"]["verdict"] == "disagrees"
    assert "limit cycle" in v["fig8-std-e_x"]["explanation"]
    assert v["proposed-transient-invariant"]["verdict"] == "disagrees"
    why = v["proposed-transient-invariant"]["explanation"]
    assert "limit" in why and "depends on the step's size" in why  # saturation, measured
    assert v["smaller-steps"]["verdict"] == "disagrees"
    assert "type 3" in v["smaller-steps"]["explanation"]
    assert all(m["status"] == "ok" for m in summary["runs"])
    # The baseline beside the ratios: the paper's own linear model misses 0.5 too.
    assert "out of reach of the paper's own model" in v["smaller-steps"]["explanation"]
    base = summary["baseline"]["fig8a"]
    ratio_F = base["proposed"]["rms_e_f"] / base["p"]["rms_e_f"]
    ratio_x = base["proposed"]["rms_e_x"] / base["p"]["rms_e_x"]
    assert 0.5 < ratio_F < 0.7 and 0.7 < ratio_x < 0.85, (ratio_F, ratio_x)
    assert any("paper plant, linear, unsaturated" in k for k, _ in v["smaller-steps"]["values"])
    # The friction study: 13 points, and it says why std e_f agrees.
    assert len(summary["friction_study"]) == 13
    assert "coincidence" in v["fig8-std-e_f"]["explanation"]
    assert (out / "figures" / "friction.png").is_file()
    # Every file it wrote is one a reproduction writes: the same command run again replaces
    # the tree (the friction figure was once missing from that list, and a second run of
    # the README's command was refused).
    assert foreign_files(out) == []
    html = (out / "report.html").read_text(encoding="utf-8")
    assert 'id="friction"' in html and "As explained under" in html
    # One run per experiment: no two runs of the same references, controller and options.
    seen: dict[tuple[str, ...], str] = {}
    for man_path in out.glob("*/*/manifest.json"):
        man = json.loads(man_path.read_text(encoding="utf-8"))
        sc = load_scenario(man_path.parent / "scenario.toml")
        refs = repr((sorted(sc.components, key=repr), sc.duration, sc.steady))
        what = (
            refs,
            *(
                json.dumps(man.get(k), sort_keys=True)
                for k in (
                    "controller",
                    "plant",
                    "viscous_only",
                    "anti_windup",
                    "shaping",
                    "friction_comp",
                )
            ),
        )
        assert what not in seen, (man_path.parent, seen.get(what))
        seen[what] = str(man_path.parent)
    assert len(seen) == 34


def _tree(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*")}


@pytest.mark.parametrize("kind", ["relative", "absolute"])
def test_a_scenario_name_that_is_a_path_is_refused_and_nothing_escapes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    """A name such as ``../escape`` or an absolute path would put the run directory outside
    ``--out`` (OUT/<name>/<controller>)."""
    work = tmp_path / "work"
    out = work / "a" / "out"
    out.mkdir(parents=True)
    name = "../escape" if kind == "relative" else str(work / "abs")
    f = work / "s.toml"
    f.write_text(f"name = {json.dumps(name)}\nduration = 0.2\n")
    before = _tree(work)
    argv = ["reproduce", "--out", str(out), "--scenarios", str(f), "--controllers", "p",
            "--jobs", "1"]  # fmt: skip
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"name = {name!r}: allowed letters, digits" in err[0], err
    assert _tree(work) == before


def test_two_scenarios_with_one_name_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = []
    for i, sign in enumerate((1, -1)):
        f = tmp_path / f"s{i}.toml"
        f.write_text(f'name = "twin"\nduration = 0.2\n[x_ref]\nsteps = [{{ t = 0.1, height = '
                     f'{sign * 0.001} }}]\n')  # fmt: skip
        files.append(str(f))
    out = tmp_path / "out"
    argv = ["reproduce", "--out", str(out), "--scenarios", ",".join(files), "--controllers", "p",
            "--jobs", "1"]  # fmt: skip
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "scenario name 'twin' is given twice" in err[0], err
    assert files[0] in err[0] and files[1] in err[0]
    assert not out.exists()


def test_a_file_named_like_a_builtin_is_refused_beside_it(rig: Any, tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(load_scenario("fig8a").to_toml())
    with pytest.raises(ScenarioError, match="'fig8a' is given twice"):
        plan(rig, scenarios=["fig8a", str(f)], controllers=["p"])


def test_one_experiment_runs_once(rig: Any, tmp_path: Path) -> None:
    """fig7a and fig8a name one scenario (Figs. 7(a) and 8(a) show the same steps): given
    both, it runs once per controller; a file of its references under another name is
    refused with one line naming both; the default plan has no two runs of the same
    references, controller and options."""
    specs = plan(rig, scenarios=["fig7a", "fig8a"], controllers=["p", "proposed"], extras=False)
    assert [s.key for s in specs] == ["fig8a/p", "fig8a/proposed"]
    f = tmp_path / "mine.toml"
    f.write_text(replace(load_scenario("fig8a"), name="mine", paper=PaperInfo()).to_toml())
    with pytest.raises(ScenarioError, match="scenario 'mine' .* has the references, duration "
                       "and steady windows of 'fig8a'"):  # fmt: skip
        plan(rig, scenarios=["fig8a", str(f)], controllers=["p"])
    seen = set()
    for s in plan(rig):
        sc = s.scenario
        what = (repr(sorted(sc.components, key=repr)), sc.duration, s.controller, s.plant,
                s.viscous_only, s.anti_windup, s.shaping, s.friction_comp)  # fmt: skip
        assert what not in seen, s.key
        seen.add(what)


# --- The overwrite rule of --out (docs/reproduce.md) -------------------------------------

TINY = ["--scenarios", "fig10b", "--duration", "0.05", "--jobs", "1"]
"""The smallest reproduction: one scenario, 50 samples, in this process."""


@pytest.fixture
def fast_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    """Figures built as usual but not rasterized (most of a tiny reproduction's time)."""
    from pneutrack.report import figures

    def render(fig: Any, formats: Any = ("png", "svg")) -> dict[str, bytes]:
        return {f: b"not rendered" for f in formats}

    monkeypatch.setattr(figures, "render", render)


def _bytes(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root``: a file's bytes, None for a directory."""
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _tiny(out: Path, *extra: str) -> tuple[int, list[str]]:
    argv = ["reproduce", "--out", str(out), *TINY, *extra]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(argv)
    return code, err.getvalue().strip().splitlines()


@pytest.mark.usefixtures("fast_figures")
def test_reproduce_twice_in_a_row_replaces_the_previous_tree(tmp_path: Path) -> None:
    """The README's command run again replaces its tree as a whole: nothing of the first
    run is left (its second controller), no staging directory is left beside it."""
    out = tmp_path / "pneutrack-out"
    assert _tiny(out, "--controllers", "p,proposed")[0] == 0
    assert (out / "fig10b" / "proposed" / "log.csv").is_file()
    # what `pneutrack report` writes into a run directory is a reproduction's file too
    assert cli.main(["report", str(out / "fig10b" / "p"), "--no-figures"]) == 0
    assert (out / "fig10b" / "p" / "report.html").is_file()
    code, err = _tiny(out, "--controllers", "p", "--seed", "3")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pneutrack-out"]
    assert not (out / "fig10b" / "proposed").exists()
    assert read_json(out / "fig10b" / "p" / "manifest.json")["seed"] == 3
    assert [r["controller"] for r in read_json(out / "metrics.json")["runs"]] == ["p"]


def _not_ours(out: Path, kind: str) -> None:
    """An --out the reproduction may not replace."""
    if kind == "file":
        out.write_text("a file\n")
        return
    out.mkdir()
    if kind == "foreign-dir":
        (out / "thesis.tex").write_text("mine\n")
    elif kind == "foreign-metrics":  # a metrics.json, but not a reproduction's summary
        (out / "metrics.json").write_text("{}\n")
    else:  # a previous reproduction with a file of the user's in it
        (out / "fig10b" / "p").mkdir(parents=True)
        (out / "metrics.json").write_text('{"runs": [], "claims": []}\n')
        (out / "fig10b" / "p" / "notes.txt").write_text("mine\n")


@pytest.mark.parametrize(
    ("kind", "needle"),
    [
        ("file", "is not a directory: allowed a new path, an empty directory, or a previous"),
        ("foreign-dir", "is a non-empty directory that holds no previous reproduction"),
        ("foreign-metrics", "is a non-empty directory that holds no previous reproduction"),
        ("reproduction-with-notes", "(fig10b/p/notes.txt): replacing it would delete them"),
    ],
)
def test_an_out_that_is_not_ours_is_refused_and_nothing_written(
    tmp_path: Path, kind: str, needle: str
) -> None:
    out = tmp_path / "o"
    _not_ours(out, kind)
    before = _bytes(tmp_path)
    code, err = _tiny(out, "--controllers", "p")
    assert code == 2 and len(err) == 1, err
    assert str(out) in err[0] and needle in err[0], err
    assert _bytes(tmp_path) == before


@pytest.mark.usefixtures("fast_figures")
@pytest.mark.parametrize(
    ("exc", "code"),
    [(KeyboardInterrupt(), 130), (OSError(28, "No space left on device"), 2)],
    ids=["ctrl-c", "disk-full"],
)
def test_a_failure_mid_run_leaves_the_previous_tree_byte_identical(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exc: BaseException, code: int
) -> None:
    """Ctrl-C or a full disk in the second run: the first run's files were written in the
    staging directory, which is removed; --out is the previous reproduction, unchanged."""
    out = tmp_path / "o"
    assert _tiny(out, "--controllers", "p")[0] == 0
    before = _bytes(tmp_path)
    real = pneutrack.reproduce.execution.execute
    calls: list[str] = []

    def failing(spec: Any, *a: Any) -> Any:
        calls.append(spec.key)
        if len(calls) == 2:
            raise exc
        return real(spec, *a)

    monkeypatch.setattr(pneutrack.reproduce.execution, "execute", failing)
    got, err = _tiny(out, "--controllers", "p,proposed")
    assert got == code and len(calls) == 2, err
    assert _bytes(tmp_path) == before


@pytest.mark.usefixtures("fast_figures")
def test_a_failed_first_reproduction_leaves_no_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def failing(*a: Any) -> Any:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pneutrack.reproduce.execution, "execute", failing)
    code, err = _tiny(tmp_path / "new" / "o", "--controllers", "p")
    assert code == 2 and "No space left on device" in err[-1]
    assert list(tmp_path.iterdir()) == []  # neither the staging directory nor its parent


@pytest.mark.usefixtures("fast_figures")
def test_an_out_changed_during_the_run_is_not_replaced(tmp_path: Path) -> None:
    """A file put into --out while the reproduction runs is not deleted by the swap: the
    error names the staging directory, which holds the new, complete tree."""
    out = tmp_path / "o"
    out.mkdir()

    def meddle(*a: Any) -> None:
        (out / "notes.txt").write_text("written meanwhile\n")

    with pytest.raises(ParameterError, match="the new reproduction is complete in") as info:
        reproduce(out, scenarios=["fig10b"], controllers=["p"], duration=0.05, jobs=1,
                  progress=meddle)  # fmt: skip
    assert _bytes(out) == {"notes.txt": b"written meanwhile\n"}
    (stage,) = [p for p in tmp_path.iterdir() if p != out]
    assert stage.name.startswith("o.staging-") and str(stage) in str(info.value)
    assert (stage / "metrics.json").is_file() and (stage / "fig10b" / "p" / "log.csv").is_file()


def _drop_column(log: Path, column: str) -> None:
    rows = [line.split(",") for line in log.read_text().splitlines()]
    j = rows[0].index(column)
    log.write_text("".join(",".join(r[:j] + r[j + 1 :]) + "\n" for r in rows))


@pytest.mark.parametrize(
    ("flags", "run", "column"),
    [(["--recompute"], "fig8b/p", "u_a"), ([], "fig8a/proposed", "x")],
    ids=["metrics-recomputed", "step-responses"],
)
def test_rebuild_from_a_log_without_a_column_is_one_line(
    small: tuple[Path, list[tuple[int, int, str]]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    flags: list[str],
    run: str,
    column: str,
) -> None:
    """As for a single run's report: the file and the missing column, not a KeyError
    (recomputing the metrics reads u_a; the transient invariance reads x)."""
    copy = tmp_path / "copy"
    shutil.copytree(small[0], copy)
    log = copy / run / "log.csv"
    _drop_column(log, column)
    assert cli.main(["report", str(copy), "--no-figures", "--jobs", "1", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"log {str(log)!r}: header has no {column!r} column" in err[0], err


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--K-PF", "1", "--K-PX", "200"], "departs from the continuous loop"),
        (["--duration", "1e9"], "allowed up to 4000000 samples"),
        (["--controllers", "p,p"], "controller 'p' is given twice"),
    ],
    ids=["design", "duration", "controller-twice"],
)
def test_a_reproduction_that_cannot_run_is_refused_before_it_is_announced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], needle: str
) -> None:
    """Found by tests/test_fuzz_cli.py: a design the sampling period cannot hold and a
    duration too long for memory were refused only once the runs had started, after the
    'N runs' line, so exit 2 came with two lines on stderr."""
    argv = ["reproduce", "--out", str(tmp_path / "o"), "--scenarios", "fig10b",
            "--controllers", "p", "--jobs", "1", "--duration", "0.02", *extra]  # fmt: skip
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.usefixtures("fast_figures")
def test_the_row_beyond_the_paper_is_in_by_default_and_left_out_on_request(
    tmp_path: Path,
) -> None:
    """Without --controllers the reproduction has the four rows; --no-beyond, or a
    --controllers list without proposed-beyond, leaves that row out."""
    ctrls: dict[str, list[str]] = {}
    for name, extra in (("default", ()), ("no-beyond", ("--no-beyond",)),
                        ("list", ("--controllers", "p,proposed")),
                        ("only", ("--controllers", BEYOND))):  # fmt: skip
        out = tmp_path / name
        assert _tiny(out, *extra)[0] == 0
        ctrls[name] = [r["controller"] for r in read_json(out / "metrics.json")["runs"]]
    assert ctrls["default"] == ["p", "noninteracting", "proposed", BEYOND]
    assert ctrls["no-beyond"] == ["p", "noninteracting", "proposed"]
    assert ctrls["list"] == ["p", "proposed"]
    assert ctrls["only"] == [BEYOND]  # the design figures then show its feedback, proposed's
    # `pneutrack report` on the row's own run directory keeps the row's name (and label), so
    # the tree's report afterwards is the one the reproduction wrote.
    out = tmp_path / "default"
    before = read_json(out / "metrics.json")
    assert cli.main(["report", str(out / "fig10b" / BEYOND), "--no-figures"]) == 0
    assert read_json(out / "fig10b" / BEYOND / "metrics.json")["controller"] == BEYOND
    assert BEYOND_LABEL in (out / "fig10b" / BEYOND / "report.html").read_text(encoding="utf-8")
    assert rebuild(out, jobs=1, figures=False).to_dict() == before


def test_rows_are_named_by_what_ran() -> None:
    """The row beyond the paper needs all three options; the proposed controller with
    shaping but not all of them (an earlier release's row) is named by its options and
    never passes for the paper's controller or for this release's row."""
    from pneutrack.report.summary import BEYOND_VARIANT, Variant, row_of

    assert row_of("proposed", BEYOND_VARIANT) == BEYOND
    assert row_of("proposed", Variant(anti_windup=True, shaping=True)) == "proposed-aw-shape"
    assert row_of("proposed", Variant(friction_comp=True)) == "proposed-fc"
    assert row_of("proposed", Variant(anti_windup=True)) == "proposed"  # the diagnostic run
    assert row_of("p", Variant()) == "p"
    assert Variant(anti_windup=True).to_dict() == {"viscous_only": False, "anti_windup": True}
    from pneutrack.report.summary import is_beyond, row_base, row_label

    assert row_base("proposed-aw-shape") == "proposed" and is_beyond("proposed-aw-shape")
    assert row_label("proposed-aw-shape") == "proposed + anti-windup + shaping (beyond the paper)"
    assert row_label(BEYOND) == BEYOND_LABEL and row_base(BEYOND) == "proposed"
    assert row_base("fig8a-x-only") == "fig8a-x-only" and not is_beyond("proposed")
