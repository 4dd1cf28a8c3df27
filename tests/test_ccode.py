"""The exported C code computes what the Python controller computes, compiled by the system cc.

Per controller variant: ``simulate`` writes a run directory of fig7b; ``export --format c
--controller-file`` of its ``controller.json`` writes the C code (double, and ``--float``
except with friction compensation) and ``vectors.csv`` of fig8a; ``main.c`` compiled with
``cc -std=c99`` replays both ``vectors.csv`` and the run's whole ``log.csv`` (F_meas,
x_meas, F_ref, x_ref in), and its u_a, u_b out must equal the valve centre plus the logged
commands: to 1e-9 V in double, within :data:`pneutrack.ccode.FLOAT_BOUND_V` in float.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pneutrack.ccode import C_FILES, FLOAT_BOUND_V
from pneutrack.cli import main

CC = shutil.which("cc")
#: On the tests that start the system compiler (.ci/run installs gcc).
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler 'cc' (.ci/run installs gcc)")

#: (controller, options): every controller with and without anti-windup, shaping, and
#: friction compensation (double precision only).
VARIANTS = [
    ("p", []),
    ("p", ["--anti-windup"]),
    ("noninteracting", []),
    ("noninteracting", ["--anti-windup"]),
    ("proposed", []),
    ("proposed", ["--anti-windup"]),
    ("proposed", ["--anti-windup", "--shape-refs"]),
    ("proposed", ["--anti-windup", "--shape-refs", "--friction-comp"]),
]
CENTRE = 5.0  # [V] the valve centre of Table 1's D/A (0-10 V)


def _compile(d: Path) -> Path:
    exe = d / "replay"
    cmd = [str(CC), "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2",
           "-o", str(exe), str(d / "main.c"), str(d / "pneutrack_controller.c"), "-lm"]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def _replay(exe: Path, csv: Path) -> np.ndarray:
    out = subprocess.run([str(exe), str(csv)], check=True, capture_output=True, text=True)
    return np.loadtxt(out.stdout.splitlines(), delimiter=",", ndmin=2)


def _columns(csv: Path, names: tuple[str, ...]) -> np.ndarray:
    header = csv.read_text(encoding="utf-8").splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    return data[:, [header.index(n) for n in names]]


@pytest.mark.integration
@needs_cc
@pytest.mark.parametrize(("name", "opts"), VARIANTS, ids=[" ".join([n, *o]) for n, o in VARIANTS])
def test_the_c_code_replays_vectors_and_a_simulate_log_as_python(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, opts: list[str]
) -> None:
    run = tmp_path / "run"
    fc = "--friction-comp" in opts
    # friction compensation's pulses start 0.3 s after the position stands still (0.8 s)
    T = "2.5" if fc else "1.5"
    assert main(["simulate", "--scenario", "fig7b", "--duration", T, "--controller", name,
                 *opts, "--no-report", "--out", str(run)]) == 0  # fmt: skip
    worst: dict[str, float] = {}
    for single in (False,) if fc else (False, True):
        d = tmp_path / ("float" if single else "double")
        argv = ["export", "--format", "c", "--controller-file", str(run / "controller.json"),
                "--duration", T, "--out", str(d)]  # fmt: skip
        assert main(argv + (["--float"] if single else [])) == 0
        exe = _compile(d)
        for csv in (d / "vectors.csv", run / "log.csv"):
            got = _replay(exe, csv)
            want = CENTRE + _columns(csv, ("u_a", "u_b"))
            assert got.shape == want.shape == (round(float(T) * 1000), 2)
            if single:
                np.testing.assert_allclose(got, want, rtol=0, atol=FLOAT_BOUND_V)
            else:
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
            worst[f"{d.name} {csv.name}"] = float(np.max(np.abs(got - want)))
        # main.c's own comparison agrees, and fails above a tolerance it cannot meet
        tol = FLOAT_BOUND_V if single else 1e-9
        ok = subprocess.run([str(exe), str(d / "vectors.csv"), str(tol)], capture_output=True)
        assert ok.returncode == 0
        if worst[f"{d.name} vectors.csv"] > 0:
            small = worst[f"{d.name} vectors.csv"] / 2
            bad = subprocess.run(
                [str(exe), str(d / "vectors.csv"), repr(small)], capture_output=True
            )
            assert bad.returncode == 1
    capsys.readouterr()
    if fc:
        man = json.loads((run / "manifest.json").read_text(encoding="utf-8"))
        assert man["friction_comp"]["trials"] > 0  # the pulses were replayed
    # the log's commands saturate at some point, so the anti-windup path is exercised
    u = _columns(run / "log.csv", ("u_a", "u_b"))
    assert np.max(np.abs(u)) == 5.0 or "--shape-refs" in opts
    print(name, opts, {k: f"{v:.3g}" for k, v in worst.items()})


def test_the_code_is_c99_with_the_api_and_nothing_beyond_math_h(tmp_path: Path) -> None:
    assert main(["export", "--format", "c", "--controller", "proposed", "--duration", "0.1",
                 "--out", str(tmp_path)]) == 0  # fmt: skip
    h = (tmp_path / "pneutrack_controller.h").read_text(encoding="utf-8")
    c = (tmp_path / "pneutrack_controller.c").read_text(encoding="utf-8")
    assert "void ptc_init(ptc_state *s);" in h
    assert "void ptc_step(ptc_state *s, const double y[2], const double r[2], double u[2]);" in h
    assert re.findall(r"#include\s*(\S+)", h + c) == ["<math.h>", '"pneutrack_controller.h"']
    for word in ("malloc", "calloc", "free(", "static ptc_real", "printf"):
        assert word not in c  # no allocation, no mutable globals, no I/O
    assert {p.name for p in tmp_path.iterdir()} == {*C_FILES, "vectors.csv", "controller.json"}


def test_friction_compensation_in_float_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["export", "--format", "c", "--controller", "proposed", "--friction-comp",
            "--float", "--out", str(tmp_path / "c")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "friction compensation" in err and "double precision only" in err
    assert len(err.splitlines()) == 1 and not (tmp_path / "c").exists()
