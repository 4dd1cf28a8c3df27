"""pneutrack sweep: the spec and its refusals, draws independent of batching, statuses, the
Parquet rows, resuming, and Dask: a local cluster, a real scheduler with worker processes,
a worker killed mid-sweep, Ctrl-C."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from offline_page import images_shown, needs_chromium, offline_dom

import pneutrack.sim
from pneutrack.cli import main
from pneutrack.errors import ParameterError, SimulationDiverged
from pneutrack.params import RigParams
from pneutrack.sweep import load_spec, parse_spec, run_sweep
from pneutrack.sweep.run import METRICS, run_batch
from pneutrack.sweep.spec import draw
from pneutrack.sweep.summary import rank_correlation

SPEC = """
[sweep]
n = {n}
seed = 3
scenarios = ["fig8a"]
controllers = ["p", "proposed"]
batch = {batch}
traces = 2
[vary]
"paper.k_qa" = {{ dist = "uniform", rel = 0.1 }}
"paper.B" = {{ dist = "normal", rel = 0.15 }}
"friction.F_s" = {{ dist = "loguniform", low = 30.0, high = 90.0 }}
"design.K_PX" = {{ dist = "grid", values = [150.0, 200.0, 250.0] }}
"""


def _spec_file(tmp: Path, n: int = 6, batch: int = 2, duration: float | None = 1.5) -> Path:
    text = SPEC.format(n=n, batch=batch)
    if duration is not None:  # a short copy of fig8a, next to the spec
        from pneutrack.scenarios import load_scenario

        sc = load_scenario("fig8a").with_duration(duration)
        (tmp / "short.toml").write_text(sc.to_toml().replace('name = "fig8a"', 'name = "short"'))
        text = text.replace('scenarios = ["fig8a"]', 'scenarios = ["short.toml"]')
    f = tmp / "spec.toml"
    f.write_text(text)
    return f


def _rows(d: Path) -> list[dict[str, Any]]:
    return list(pq.read_table(d / "samples.parquet").to_pylist())


def _same(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    def eq(x: object, y: object) -> bool:
        return x == y or (
            isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
        )

    return len(a) == len(b) and all(
        all(eq(r[k], s[k]) for k in r) for r, s in zip(a, b, strict=True)
    )


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reference: the sweep in this process."""
    tmp = tmp_path_factory.mktemp("local")
    out = tmp / "out"
    assert main(["sweep", str(_spec_file(tmp)), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    return out


def test_rows_statuses_and_files(local_run: Path) -> None:
    rows = _rows(local_run)
    assert len(rows) == 6 * 2
    assert [(r["sample"], r["controller"]) for r in rows] == [
        (i, c) for i in range(6) for c in ("p", "proposed")
    ]
    assert all(r["status"] == "completed" and r["message"] == "" for r in rows)
    assert {r["design.K_PX"] for r in rows} == {150.0, 200.0, 250.0}  # the grid, i % 3
    k = RigParams().paper.k_qa
    assert all(0.9 * k <= r["paper.k_qa"] <= 1.1 * k for r in rows)
    assert all(30.0 <= r["friction.F_s"] <= 90.0 for r in rows)
    assert all(set(METRICS) <= set(r) for r in rows)
    assert all(r["linear_stable"] == 1.0 for r in rows)
    summary = json.loads((local_run / "summary.json").read_text())
    g = {(x["controller"], x["scenario"]): x for x in summary["groups"]}
    assert g[("proposed", "short")]["statuses"] == {"completed": 6, "diverged": 0, "error": 0}
    lo, mid, hi = g[("p", "short")]["percentiles"]["rms_e_x"]
    vals = sorted(r["rms_e_x"] for r in rows if r["controller"] == "p")
    assert lo <= mid <= hi and mid == pytest.approx(float(np.median(vals)))
    html = (local_run / "report.html").read_text()
    assert "Headline" in html and "What drives each metric" in html and html.count("<img ") == 2


def test_a_sample_does_not_depend_on_its_batch(tmp_path: Path) -> None:
    rig = RigParams()
    spec = load_spec(_spec_file(tmp_path, duration=0.3), rig)
    a = run_batch(spec, rig, [0, 1, 2, 3]).rows
    b = run_batch(spec, rig, [3, 2]).rows
    by_a = {(r["sample"], r["controller"]): r for r in a}
    assert _same([by_a[(r["sample"], r["controller"])] for r in b], b)
    assert draw(spec, 2) == draw(spec, 2) and draw(spec, 2) != draw(spec, 3)


def test_resuming_skips_the_finished_batches_and_gives_the_same_rows(
    tmp_path: Path, local_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    spec = _spec_file(tmp_path)
    rig = RigParams()
    s = load_spec(spec, rig)
    # Two of the three batches, as a sweep interrupted after them leaves its directory.
    run_sweep(s, rig, out, jobs=1)
    for p in sorted((out / "parts").glob("rows-*"))[2:]:
        p.unlink()
    (out / "samples.parquet").unlink()
    assert main(["sweep", str(spec), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    assert "2 samples run, 4 done before" in capsys.readouterr().err
    assert _same(_rows(out), _rows(local_run))


def test_a_directory_of_another_sweep_is_refused(
    tmp_path: Path, local_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = _spec_file(tmp_path, n=7)
    before = sorted(p.name for p in local_run.rglob("*"))
    assert main(["sweep", str(spec), "--out", str(local_run), "--jobs", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds another sweep" in err[0]
    assert sorted(p.name for p in local_run.rglob("*")) == before


def test_diverged_and_failed_samples_are_recorded_and_the_sweep_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run the simulator stops is 'diverged' with its message; a per-sample design that
    fails its check is 'error'; the others complete."""
    real = pneutrack.sim.simulate

    def odd_diverges(plant: Any, ctrl: Any, refs: Any, **kw: Any) -> Any:
        res = real(plant, ctrl, refs, **kw)
        if kw["seed"] % 2:
            raise SimulationDiverged("simulation diverged at t = 0.1 s: test", partial=res)
        return res

    monkeypatch.setattr(pneutrack.sim, "simulate", odd_diverges)
    rig = RigParams()
    data = {
        "sweep": {"n": 8, "seed": 1, "scenarios": ["fig8a"], "controllers": ["proposed"],
                  "design": "per-sample"},
        "vary": {"design.K_PX": {"dist": "grid", "values": [200.0, 5e5]}},
    }  # fmt: skip
    spec = parse_spec(data, rig)
    spec = type(spec)(**{**spec.__dict__, "scenarios": (spec.scenarios[0].with_duration(0.3),)})
    run_sweep(spec, rig, tmp_path / "o", jobs=1)
    rows = _rows(tmp_path / "o")
    assert len(rows) == 8
    for r in rows:
        if r["design.K_PX"] == 5e5:
            assert r["status"] == "error" and "departs from the continuous loop" in r["message"]
            assert math.isnan(r["rms_e_x"])
        elif r["noise_seed"] % 2:
            assert r["status"] == "diverged" and "test" in r["message"]
            assert math.isfinite(r["rms_e_x"])  # the partial log is measured
        else:
            assert r["status"] == "completed"
    statuses = {r["status"] for r in rows}
    assert statuses == {"error", "diverged", "completed"}


@pytest.mark.parametrize(
    ("vary", "needle"),
    [
        (
            '"paper.k_qa" = { dist = "uniform", low = -1.0, high = 1.0 }',
            "where the rig is not valid",
        ),
        ('"paper.nope" = { dist = "uniform", rel = 0.1 }', "unknown key 'nope'"),
        ('"pape.k_qa" = { dist = "uniform", rel = 0.1 }', "unknown rig table 'pape'"),
        ('"paper.k_qa" = { dist = "beta", rel = 0.1 }', "dist = 'beta', allowed uniform"),
        ('"paper.k_qa" = { dist = "uniform", rel = 0.1, sigma = 1 }', "unknown key 'sigma'"),
        ('"paper.k_qa" = { dist = "uniform" }', "uniform needs low and high, or rel"),
        ('"paper.k_qa" = { dist = "normal", rel = -0.1 }', "rel = -0.1 must be > 0"),
        (
            '"paper.k_qa" = { dist = "loguniform", low = 0.0, high = 1.0 }',
            "loguniform needs low > 0",
        ),
        ('"k_qa" = { dist = "uniform", rel = 0.1 }', 'give the key as "table.key"'),
        ('"paper.k_qa" = { dist = "grid", values = [] }', "values must be a non-empty list"),
    ],
)
def test_bad_vary_entries_are_one_line_and_start_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], vary: str, needle: str
) -> None:
    _refused(tmp_path, capsys, f"[sweep]\nn = 4\n[vary]\n{vary}\n", needle)


def _refused(tmp: Path, capsys: pytest.CaptureFixture[str], spec: str, needle: str) -> None:
    """``spec`` is refused in one line naming ``needle``, exit 2, nothing written."""
    f = tmp / "s.toml"
    f.write_text(spec)
    out = tmp / "out"
    assert main(["sweep", str(f), "--out", str(out), "--jobs", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


@pytest.mark.parametrize(
    ("sweep", "needle"),
    [
        ("n = 0", "n = 0 must be an integer in [1,"),
        ("n = 2.5", "n = 2.5 must be an integer"),
        ('n = 2\ncontrollers = ["pid"]', "controllers has 'pid', allowed p"),
        ('n = 2\ndesign = "best"', "design = 'best', allowed nominal, per-sample"),
        ("n = 2\nsamples = 3", "unknown key 'samples'"),
        ('n = 2\nscenarios = ["fig99"]', "unknown scenario 'fig99'"),
    ],
)
def test_bad_sweep_tables_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sweep: str, needle: str
) -> None:
    vary = '[vary]\n"paper.B" = { dist = "uniform", rel = 0.1 }\n'
    _refused(tmp_path, capsys, f"[sweep]\n{sweep}\n{vary}", needle)


def test_the_spec_file_itself(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="not found"):
        load_spec(tmp_path / "none.toml", RigParams())
    (tmp_path / "bad.toml").write_text("[sweep\n")
    with pytest.raises(ParameterError, match="is not valid TOML"):
        load_spec(tmp_path / "bad.toml", RigParams())
    (tmp_path / "novary.toml").write_text("[sweep]\nn = 2\n")
    with pytest.raises(ParameterError, match=r"\[vary\]: give at least one key"):
        load_spec(tmp_path / "novary.toml", RigParams())


def test_spearman_against_a_hand_case() -> None:
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert rank_correlation(a, a**3) == pytest.approx(1.0)
    assert rank_correlation(a, -a) == pytest.approx(-1.0)
    # ranks (1, 2, 3, 4, 5) against (2, 1, 4, 3, 5): rho = 1 - 6 * 4 / (5 * 24) = 0.8
    assert rank_correlation(a, np.array([2.0, 1.0, 4.0, 3.0, 5.0])) == pytest.approx(0.8)
    assert rank_correlation(a, np.ones(5)) is None
    assert rank_correlation(a[:2], a[:2]) is None


def _wait_for_a_batch(out: Path, run: subprocess.Popen[str]) -> None:
    """Until the sweep running in ``run`` has written its first batch."""
    deadline = time.monotonic() + 120
    while not list(out.glob("parts/rows-*")):
        assert time.monotonic() < deadline and run.poll() is None, "no batch written"
        time.sleep(0.02)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask(*args: str) -> subprocess.Popen[bytes]:
    exe = Path(sys.executable).parent / "dask"
    return subprocess.Popen([str(exe), *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip


@pytest.fixture
def cluster() -> Any:
    """A real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1."""
    from distributed import Client

    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port),
                   "--dashboard-address", ":0", "--no-show")]  # fmt: skip
    deadline = time.monotonic() + 60
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    for _ in range(2):
        procs.append(
            _dask("worker", addr, "--nthreads", "1", "--no-nanny", "--host", "127.0.0.1",
                  "--dashboard-address", ":0")
        )  # fmt: skip
    with Client(addr, timeout="30s") as c:
        c.wait_for_workers(2, timeout=60)
    yield addr, procs
    for p in reversed(procs):  # the workers, then the scheduler
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=20)


@pytest.mark.integration
def test_a_real_scheduler_gives_the_local_rows(
    tmp_path: Path, local_run: Path, cluster: Any
) -> None:
    addr, _ = cluster
    out = tmp_path / "out"
    spec = _spec_file(tmp_path)
    assert main(["sweep", str(spec), "--out", str(out), "--scheduler", addr, "--quiet"]) == 0
    assert _same(_rows(out), _rows(local_run))


@pytest.mark.integration
def test_a_local_dask_cluster_gives_the_local_rows(tmp_path: Path, local_run: Path) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(_spec_file(tmp_path)), "--out", str(out), "--jobs", "2",
                 "--quiet"]) == 0  # fmt: skip
    assert _same(_rows(out), _rows(local_run))


@pytest.mark.integration
def test_a_worker_killed_mid_sweep_loses_no_sample(tmp_path: Path, cluster: Any) -> None:
    addr, procs = cluster
    out = tmp_path / "out"
    spec = _spec_file(tmp_path, n=24, batch=2, duration=3.0)
    run = subprocess.Popen([sys.executable, "-m", "pneutrack", "sweep", str(spec), "--out",
                            str(out), "--scheduler", addr, "--quiet"],
                           stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for_a_batch(out, run)
    os.killpg(procs[1].pid, signal.SIGKILL)  # a worker dies with tasks on it
    _, err = run.communicate(timeout=300)
    assert run.returncode == 0, err
    rows = _rows(out)
    keys = [(r["sample"], r["controller"]) for r in rows]
    assert len(keys) == len(set(keys)) == 24 * 2


@pytest.mark.integration
def test_ctrl_c_leaves_a_resumable_directory(tmp_path: Path, local_run: Path) -> None:
    out = tmp_path / "out"
    spec = _spec_file(tmp_path)
    run = subprocess.Popen([sys.executable, "-m", "pneutrack", "sweep", str(spec), "--out",
                            str(out), "--jobs", "1", "--quiet"],
                           stderr=subprocess.PIPE, text=True)  # fmt: skip
    _wait_for_a_batch(out, run)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130 and "run the same command again to resume" in err, err
    assert not (out / "samples.parquet").exists()
    done = len(list((out / "parts").glob("rows-*")))
    assert 1 <= done < 3
    cmd = [sys.executable, "-m", "pneutrack", "sweep", str(spec), "--out", str(out), "--jobs", "1"]
    res = subprocess.run([*cmd, "--quiet"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert f"{2 * done} done before" in res.stderr
    assert _same(_rows(out), _rows(local_run))


def test_an_unreachable_scheduler_is_one_line_and_starts_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    addr = f"tcp://127.0.0.1:{_free_port()}"
    assert main(["sweep", str(_spec_file(tmp_path)), "--out", str(out), "--scheduler", addr]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the Dask scheduler" in err[0]
    assert not out.exists()


@needs_chromium
@pytest.mark.integration
def test_the_report_shows_its_figures_in_chromium(local_run: Path, tmp_path: Path) -> None:
    html = local_run / "report.html"
    dom = offline_dom(html, tmp_path / "profile")
    assert images_shown(dom) == (2, 2)
