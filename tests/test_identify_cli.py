"""``pneutrack identify``: the plan, a whole identification of the virtual rig from the
plan's logs, the same fit from a CSV of other software, and one-line refusals."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from offline_page import images_shown, needs_chromium, offline_dom  # the system Chromium

from pneutrack.cli import main
from pneutrack.discrete import build_controller
from pneutrack.experiments import IDENT_PLAN
from pneutrack.identify.fit import FitData, fit
from pneutrack.measured import parse_columns, read_measured, write_csv
from pneutrack.metrics import run_metrics
from pneutrack.params import RigParams, load_rig
from pneutrack.plant import make_plant
from pneutrack.scenarios import load_scenario
from pneutrack.sim import simulate

RIG = RigParams()


def test_the_plan_is_printed_one_experiment_per_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify", "--plan"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines == [f"{s} {c}" for s, c in IDENT_PLAN]


@pytest.fixture(scope="module")
def plan_logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """The plan's experiments run on the virtual rig (default rig file), as a user would."""
    root = tmp_path_factory.mktemp("logs")
    out = []
    for scenario, controller in IDENT_PLAN:
        d = root / scenario
        assert main(["simulate", "--scenario", scenario, "--controller", controller,
                     "--no-report", "--out", str(d)]) == 0  # fmt: skip
        out.append(d)
    return out


@pytest.mark.integration
def test_identify_the_virtual_rig_from_the_plans_logs(
    plan_logs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """From a base file 25-100 % off, the default virtual rig's values come back: flow gains
    within 5 %, B 15 %, F_c 20 %, F_s 25 %, k_p0 30 % (measured: +0.0/+0.1, -0.5, +0.4,
    +0.1, -0.8 %), and the design reads the identified file."""
    base = tmp_path / "base.toml"
    base.write_text(
        "[paper]\nk_qa = 0.002535\nk_qb = 0.00108\nk_p0 = 6.18e-9\nB = 150.0\nF_c = 15.0\n"
        "[friction]\nF_s = 25.0\nv_s = 0.02\n"
    )
    out = tmp_path / "id"
    argv = ["identify", *map(str, plan_logs), "--rig", str(base), "--out", str(out)]
    assert main(argv) == 0
    table = capsys.readouterr().out
    assert "k_qa" in table and "residual RMS ident-ramps" in table
    rig = load_rig(out / "rig.toml")
    p, f = rig.paper, rig.friction
    assert p.k_qa == pytest.approx(RIG.paper.k_qa, rel=0.05)
    assert p.k_qb == pytest.approx(RIG.paper.k_qb, rel=0.05)
    assert p.B == pytest.approx(RIG.paper.B, rel=0.15)
    assert p.F_c == pytest.approx(RIG.paper.F_c, rel=0.20)
    assert f.F_s == pytest.approx(RIG.friction.F_s, rel=0.25)
    assert p.k_p0 == pytest.approx(RIG.paper.k_p0, rel=0.30)
    fj = json.loads((out / "fit.json").read_text())
    assert all(fj["parameters"][k]["identified"] for k in ("k_qa", "k_qb", "B", "F_c"))
    assert set(fj["residual_rms"]) == {s for s, _ in IDENT_PLAN}
    assert fj["model"] == "rig"
    # The page: self-contained, one figure per experiment and the correlation matrix.
    page = (out / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(IDENT_PLAN) + 1
    assert "http://" not in page and "https://" not in page
    assert all((out / f"fit-{s}.png").stat().st_size > 10_000 for s, _ in IDENT_PLAN)
    assert main(["design", "--rig", str(out / "rig.toml")]) == 0
    # The proposed controller designed from the identified file, run on the true rig,
    # holds fig8a and fig10a as the one designed from the true values does (within 20 %).
    plant = make_plant(RIG, "rig")
    for name in ("fig8a", "fig10a"):
        sc = load_scenario(name)
        stats = []
        for r in (RIG, rig):
            res = simulate(plant, build_controller(r, "proposed"), sc.references(RIG))
            m = run_metrics(res, steps=sc.steps, steady=sc.steady, scenario=name,
                            controller="proposed", plant="rig", u_max=RIG.valve.u_max)  # fmt: skip
            stats.append((m.steady.e_x.std, m.steady.e_f.std))
        (tx, tf), (ix, i_f) = stats
        assert ix == pytest.approx(tx, rel=0.2) and i_f == pytest.approx(tf, rel=0.2), name
    # An earlier identification is kept unless --force.
    assert main(argv) == 2
    assert "earlier identification" in capsys.readouterr().err


@pytest.mark.integration
@needs_chromium
def test_the_identification_page_displays_every_figure_offline_in_chromium(
    plan_logs: list[Path], tmp_path: Path
) -> None:
    out = tmp_path / "id"
    assert main(["identify", *map(str, plan_logs[:2]), "--out", str(out)]) == 0
    dom = offline_dom(out / "report.html", tmp_path / "profile")
    assert images_shown(dom) == (3, 3)  # two experiments and the correlation matrix


def test_a_csv_of_other_software_fits_as_its_run_directory(
    plan_logs: list[Path], tmp_path: Path
) -> None:
    spec = "t=time:ms,u_a=ua:V,u_b=ub:mV,x_meas=pos:mm,F_meas=force:kN"
    run = read_measured(plan_logs[0])
    csv = tmp_path / "other.csv"
    write_csv(run, csv, parse_columns(spec))
    other = read_measured(csv, parse_columns(spec))

    np.testing.assert_allclose(other.x, run.x, rtol=1e-12)  # the data, to round-off
    np.testing.assert_allclose(other.F, run.F, rtol=1e-12)
    a = fit(RIG, [FitData.from_measured("x", run, RIG.timing.Ts)], max_nfev=4)
    b = fit(RIG, [FitData.from_measured("x", other, RIG.timing.Ts)], max_nfev=4)
    # The same fit: the round-off of the units moves the optimizer's path by far less than
    # the standard errors (measured: at most 1.5e-4 of a value, 0.01 of its error).
    np.testing.assert_allclose(a.estimate, b.estimate, rtol=1e-3, atol=1e-12)
    assert np.all(np.abs(a.estimate - b.estimate) < 0.1 * a.stderr)


def _csv(rows: Sequence[tuple[float, ...]]) -> str:
    return "t,u_a,u_b,x_meas,F_meas\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([], "give the logs of the experiments"),
        (["LOG"], "--out DIR is required"),
        (["LOG", "--out", "FILE"], "is a file"),
        (["LOG", "--out", "OTHER"], "holds other files"),
        (["missing-dir", "--out", "NEW"], "missing-dir"),
        (["LOG", "--out", "NEW", "--columns", "x_meas=pos:kN"], "x_meas"),
        (["CONST", "--out", "NEW"], "no excitation"),
        (["BACKWARDS", "--out", "NEW"], "row"),
        (["NANROW", "--out", "NEW"], "row"),
        (["LOG", "--out", "NEW", "--rig", "FILE"], "FILE"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    plan_logs: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    args: list[str], needle: str,
) -> None:  # fmt: skip
    (tmp_path / "FILE").write_text("x")
    rows = [(k * 1e-3, 0.0, 0.0, 0.143, 0.0) for k in range(3000)]
    (tmp_path / "CONST").write_text(_csv(rows))
    rows = [(k * 1e-3, 0.1 * (k % 7 == 0), 0.0, 0.143 + 1e-4 * (k % 5), float(k % 3))
            for k in range(3000)]  # fmt: skip
    back = list(rows)
    back[1500] = (back[1400][0], *back[1500][1:])
    (tmp_path / "BACKWARDS").write_text(_csv(back))
    nan = list(rows)
    nan[2000] = (nan[2000][0], float("nan"), *nan[2000][2:])
    (tmp_path / "NANROW").write_text(_csv(nan))
    (tmp_path / "OTHER").mkdir()
    (tmp_path / "OTHER" / "notes.txt").write_text("mine")
    subst = {"LOG": str(plan_logs[0]), "FILE": str(tmp_path / "FILE"),
             **{k: str(tmp_path / k) for k in ("CONST", "BACKWARDS", "NANROW")},
             "OTHER": str(tmp_path / "OTHER"), "NEW": str(tmp_path / "NEW"),
             "missing-dir": str(tmp_path / "missing-dir")}  # fmt: skip
    assert main(["identify", *(subst.get(a, a) for a in args)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]
    assert not (tmp_path / "NEW").exists()
    assert (tmp_path / "OTHER" / "notes.txt").read_text() == "mine"
