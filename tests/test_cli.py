"""The command line: contracts, outputs, and one-line errors with exit code 2."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pneutrack._types import CHANNELS
from pneutrack.cli import main


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pneutrack", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


@pytest.mark.integration
def test_python_m_help_exits_0() -> None:
    r = _run("--help")
    assert r.returncode == 0 and "simulate" in r.stdout


def test_console_script_resolves() -> None:
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="console_scripts") if e.name == "pneutrack"]
    assert ep.load() is main
    assert shutil.which("pneutrack") is not None


@pytest.mark.integration
def test_child_processes_import_the_package_under_test() -> None:
    """The process tests run ``python -m pneutrack``: it must be this pneutrack, not the
    one an editable install elsewhere points at."""
    import pneutrack

    code = "import pneutrack; print(pneutrack.__file__)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).resolve() == Path(pneutrack.__file__).resolve()


@pytest.mark.integration
def test_import_does_not_load_matplotlib_or_control() -> None:
    code = "import sys, pneutrack; print('matplotlib' in sys.modules, 'control' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["False", "False"], r.stderr


def test_simulate_no_report_writes_the_run_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pneutrack.results import RUN_FILES

    out = tmp_path / "run"
    argv = ["simulate", "--scenario", "fig7a", "--duration", "0.2", "--no-report"]
    assert main([*argv, "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == set(RUN_FILES)
    assert capsys.readouterr().out == ""


def test_simulate_writes_log_and_manifest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    rc = main(["simulate", "--scenario", "fig7a", "--controller", "p", "--plant", "rig",
               "--seed", "5", "--duration", "0.5", "--out", str(out)])  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out  # the run's statistics, as 'report DIR' prints them
    assert "steady windows" in printed and "valve commands at the ±5 V limit" in printed
    with open(out / "log.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CHANNELS
    assert len(rows) == 1 + 500  # one row per control sample
    man = json.loads((out / "manifest.json").read_text())
    assert man["seed"] == 5 and man["plant"] == "rig" and man["controller"] == "p"
    assert man["command"][:2] == ["pneutrack", "simulate"]
    assert man["rig"]["paper"]["A1"] == 1.26e-3 and man["pneutrack_version"]
    assert {p.name for p in out.iterdir()} == {
        "log.csv",
        "manifest.json",
        "rig.toml",
        "scenario.toml",
        "controller.json",
        "metrics.json",
        "figure.png",
        "report.html",
    }


def test_linearize_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["linearize", "--plant", "rig", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plant"] == "rig" and set(d["k_q"]) == {"a1", "a2", "b1", "b2"}
    assert d["max_rel_diff"] > 0


def test_an_inconsistent_p20_is_warned_on_stderr_and_in_the_manifest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rig = tmp_path / "rig.toml"
    rig.write_text("[paper]\nP20 = 4.1e5\n")
    assert main(["linearize", "--plant", "rig", "--rig", str(rig)]) == 0
    cap = capsys.readouterr()
    (line,) = [ln for ln in cap.err.splitlines() if "warning" in ln]
    assert line.startswith("pneutrack: warning: [paper] P20 = 410000 Pa is +6.0 % from")
    assert "P_2 force-balanced [Pa]          3.8684e+05" in cap.out
    assert "3.5e+05        3.5e+05 3.5e+05" in cap.out  # the rig holds P10
    out = tmp_path / "run"
    rc = main(["simulate", "--scenario", "fig7a", "--plant", "rig", "--rig", str(rig),
               "--duration", "0.2", "--out", str(out)])  # fmt: skip
    assert rc == 0
    man = json.loads((out / "manifest.json").read_text())
    assert man["rig_warnings"] == [line.removeprefix("pneutrack: warning: ")]
    assert "[supply] P_s" in man["rig_derived"] and "[paper] P20" not in man["rig_derived"]
    assert "# derived: holds P10" in (out / "rig.toml").read_text()


def test_design_export_shape(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "d.json"
    assert main(["design", "--controller", "proposed", "--export", str(f)]) == 0
    assert "beta" in capsys.readouterr().out
    d = json.loads(f.read_text())
    assert d["inputs"] == ["F_ref", "x_ref", "F", "x"] and d["outputs"] == ["u_a", "u_b"]
    assert set(d["continuous"]) == {"A", "B", "C", "D"}
    assert set(d["discrete"]) >= {"Ts", "method", "A", "B", "C", "D"}
    assert set(d["derived"]) == {"eta", "K_E", "beta", "alpha", "h", "g"}


@pytest.mark.integration
@pytest.mark.parametrize(
    ("rig_text", "args", "needle"),
    [
        (None, ["--rig", "missing.toml"], "not found"),
        ("[paper\n", [], "not valid TOML"),
        ("[paper]\nbogus = 1\n", [], "unknown key [paper] bogus"),
        ("[paper]\nM = -1\n", [], "[paper] M = -1.0"),
        ("[paper]\nP10 = 9.5e5\nP20 = 1.05e6\n", [], "no supply up to 11 bar abs holds it"),
        ("[paper]\nx0 = 0.4\n", [], "[paper] x0 = 0.4: allowed in (0, L = 0.3) m"),
        ("[supply]\nP_s = nan\n", [], "[supply] P_s = nan: must be finite"),
        ("[paper]\nM = 1e300\n", [], "[paper] M = 1e+300: allowed |M| <= 1000 kg"),
        ("", ["--K-PX", "1e300"], "[design] K_PX = 1e+300: allowed |K_PX| <= 1e+06 V/m"),
        ("", ["--duration", "1e9"], "allowed up to 4000000 samples"),
        ("", ["--out", ""], "--out: an empty path: name the directory to write"),
        ("", ["--scenario", "fig99"], "unknown scenario 'fig99'"),
        ("", ["--duration", "0"], "--duration"),
        ("", ["--duration", "-3"], "--duration"),
        ("", ["--controller", "pid"], "--controller"),
        ("", ["--friction-comp"], "friction compensation is for the proposed controller"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, rig_text: str | None, args: list[str], needle: str
) -> None:
    base = ["simulate", "--scenario", "fig7a", "--out", str(tmp_path / "o")]
    if rig_text is not None:
        (tmp_path / "r.toml").write_text(rig_text)
        base += ["--rig", "r.toml"]
    # later options win in argparse, so the case's own --scenario/--rig override the base
    r = _run(*base, *args, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "o" / "log.csv").exists()


@pytest.mark.integration
def test_scenario_outside_the_stroke_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "far.toml"
    f.write_text('name = "far"\nduration = 1.0\n[x_ref]\nsteps = [{ t = 0.1, height = 0.2 }]\n')
    r = _run("simulate", "--scenario", str(f), "--out", str(tmp_path / "o"))
    assert (
        r.returncode == 2
        and "x_soft_min/max" in r.stderr
        and len(r.stderr.strip().splitlines()) == 1
    )


@pytest.mark.integration
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "--backend", "udp://127.0.0.1:99999"], "port must be an integer in 1..65535"),
        (
            ["run", "--backend", "udp://127.0.0.1:5000?connect_timeout=1e9"],
            "connect_timeout = 1000000000.0: allowed in (0, 60]",
        ),
        (["rig-server", "--port", "70000"], "--port: '70000': allowed 0..65535"),
        (["run", "--chunk", "1000000000"], "--chunk 1000000000: allowed 1..10000 rows"),
        (["rig-server", "--host", "0.0.0.0"], "binding beyond loopback needs a key"),
        (["rig-server", "--watchdog-ms", "1e9"], "--watchdog-ms: '1e9': allowed (0, 1000] ms"),
        (["rig-server", "--n-samples", "1e12"], "--n-samples: '1e12' is not an integer"),
        (["rig-server", "--n-samples", "10000000"], "allowed 0..3600000"),
    ],
)
def test_ports_and_timeouts_are_bounded(tmp_path: Path, args: list[str], needle: str) -> None:
    extra = ["--scenario", "fig8a", "--out", str(tmp_path / "o")] if args[0] == "run" else []
    r = _run(*args, *extra, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr


def test_a_sine_above_nyquist_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "ny.toml"
    f.write_text(
        'name = "ny"\nduration = 1.0\n'
        "[x_ref]\nsines = [{ t = 0.0, amplitude = 0.001, frequency = 600.0 }]\n"
    )
    assert main(["simulate", "--scenario", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "at or above the Nyquist frequency 500 Hz" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _free_udp_port() -> int:
    """A loopback UDP port nobody listens on (bound once by the OS, then released)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


RUN = ["run", "--scenario", "fig8a", "--controller", "p", "--duration", "0.2"]


@pytest.fixture(scope="module")
def previous_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A completed ``run --fast`` on the sim back-end, to be copied and not touched."""
    out = tmp_path_factory.mktemp("previous") / "run"
    assert main([*RUN, "--fast", "--out", str(out)]) == 0
    return out


def _copy(previous: Path, tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    out = tmp_path / "run"
    shutil.copytree(previous, out)
    before = _files(out)
    assert {"log.csv", "manifest.json"} <= set(before)
    return out, before


def _start_that_fails(cause: str) -> list[str]:
    if cause == "udp nobody listening":
        return ["--backend", f"udp://127.0.0.1:{_free_udp_port()}?connect_timeout=0.2", "--fast"]
    if cause == "nidaqmx missing":
        import importlib.util

        if importlib.util.find_spec("nidaqmx") is not None:
            pytest.skip("the nidaqmx package is installed here")
        return ["--backend", "nidaqmx"]
    assert cause == "bad --rt-priority"
    return ["--fast", "--rt-priority", "100"]


CAUSES = ["udp nobody listening", "nidaqmx missing", "bad --rt-priority"]


@pytest.mark.parametrize("cause", CAUSES)
def test_a_failed_run_start_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], cause: str
) -> None:
    out = tmp_path / "new"
    assert main([*RUN, *_start_that_fails(cause), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pneutrack run: error: "), err
    assert not out.exists()


@pytest.mark.parametrize("cause", CAUSES)
def test_a_failed_forced_run_start_leaves_the_previous_run_byte_identical(
    previous_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], cause: str
) -> None:
    out, before = _copy(previous_run, tmp_path)
    argv = [*RUN, *_start_that_fails(cause), "--force", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pneutrack run: error: "), err
    assert _files(out) == before


@pytest.mark.parametrize("command", ["run", "simulate"])
def test_a_previous_run_is_not_overwritten_without_force(
    previous_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    out, before = _copy(previous_run, tmp_path)
    argv = [*RUN, "--fast"] if command == "run" else ["simulate", *RUN[1:]]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"--out {str(out)!r} holds a previous run (manifest.json, log.csv)" in err[0]
    assert "--force" in err[0]
    assert _files(out) == before
    capsys.readouterr()
    assert main([*argv, "--force", "--out", str(out)]) == 0
    after = _files(out)
    assert after["manifest.json"] != before["manifest.json"]
    assert json.loads(after["manifest.json"])["command"][1] == command


def test_a_directory_without_a_run_is_written_without_force(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    assert main(["simulate", *RUN[1:], "--out", str(out)]) == 0
    assert (out / "notes.txt").read_text() == "mine\n" and (out / "log.csv").is_file()


def test_scenarios_lists_every_builtin_one_line_each(capsys: pytest.CaptureFixture[str]) -> None:
    from pneutrack.scenarios import ALIASES, BUILTIN, load_scenario

    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == [*BUILTIN, *ALIASES]
    assert max(map(len, lines)) <= 100
    for ln, name in zip(lines, BUILTIN, strict=False):
        assert ln.endswith(load_scenario(name).description)
    assert lines[-2].split()[:3] == ["fig7a", "=", "fig8a:"]
    assert main(["scenarios", "--names"]) == 0
    assert capsys.readouterr().out.split() == list(BUILTIN)
