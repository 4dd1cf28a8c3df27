"""Golden runs: the simulator's numbers frozen before the architecture refactor.

Every ``tests/golden/*.npz`` (written by ``python tests/golden/regenerate.py``, provenance
in ``tests/golden/README.json``) is re-simulated through the same function that wrote it
(``run_case`` in ``tests/golden/cases.py``) and compared channel by channel: the stored
every-10th rows, the full-length final row, the run's length and status, and the RMS of
e_f and e_x. A failure names the scenario, controller, plant, channel and the first time
at which the channel differs. If a change of numbers is intended, regenerate, and review
the failures and the diff before committing the new files.

``cases.py`` is loaded from its path: the tests directory is not a package and the tests
do not edit ``sys.path``.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

GOLDEN = Path(__file__).resolve().parent / "golden"


def _load_cases() -> ModuleType:
    name = "pneutrack_golden_cases"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, GOLDEN / "cases.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up in sys.modules
    spec.loader.exec_module(mod)
    return mod


cases = _load_cases()

# Tolerances: |now - golden| <= ATOL_FRACTION * SCALE[channel] + RTOL * |golden|
# (np.testing.assert_allclose's criterion), per channel.
#
# Today repeated runs are bit-identical. Measured on this commit, over all 26 cases:
# * round-off in calibration (the plant's parameter vector scaled by 1 + 1e-13, or the
#   equilibrium pressures by 1 + 1e-13) moves any channel by <= 4e-12 of its SCALE;
# * round-off in the controller realization (its matrix scaled elementwise by
#   1 + 1e-13 N(0, 1)) is amplified by the controller's integrators and moves the
#   controller-side channels by <= 5e-8 of SCALE, as long as no threshold decision flips;
# * a real change, 0.1 % on one friction value (F_s, F_c, B or v_s), moves every rig run
#   by >= 1.4e-3 of SCALE from the first step at t ~ 0.5 s on (F_c on the paper
#   plant: >= 2e-4);
# * one A/D count is 2.4e-4 (x) and 4.9e-4 (F) of SCALE, one D/A count 4.9e-4 (u).
# ATOL_FRACTION = 1e-6 sits between: 20x above the largest round-off drift seen, 200x
# below one converter count and 200x-1000x below the effect of a 0.1 % friction change.
# RTOL = 1e-7 adds little (|golden| <= SCALE) but keeps large values honest.
#
# So any flipped 12-bit A/D or D/A count or stick-slip decision fails, on purpose: it is
# a change of the numbers. Known fragile spot: fig10b / proposed has a D/A decision at
# t = 7.337 s with u_a within ~2e-10 V of a count boundary; a 1e-13 round-off change in
# the controller matrix flipped it in 3 of 5 trials (u and P then differ by up to 0.6 %
# of SCALE from t = 7.337 s on). A refactor that reorders the controller's arithmetic may
# trip that case alone, late in the run: inspect, and regenerate if it is only that.
RTOL = 1e-7
ATOL_FRACTION = 1e-6
SCALE = {
    "t": 10.0,  # s: the longest scenario is 8 s
    "F_ref": 1000.0,  # N: force sensor range +-1000 N ([sensors] F_min/F_max)
    "F": 1000.0,
    "F_meas": 1000.0,
    "x_ref": 0.3,  # m: the stroke and the potentiometer range
    "x": 0.3,
    "x_meas": 0.3,
    "u_a": 5.0,  # V: the command limit u_max
    "u_b": 5.0,
    "P_a1": 1.0e6,  # Pa: 10 bar; the runs stay in 3-6 bar absolute
    "P_a2": 1.0e6,
    "P_b1": 1.0e6,
    "P_b2": 1.0e6,
}
SUMMARY_SCALE = {"rms_e_f": SCALE["F"], "rms_e_x": SCALE["x"]}

GOLDEN_FILES = sorted(GOLDEN.glob("*.npz"))


def _atol(channel: str) -> float:
    assert channel in SCALE, f"channel {channel!r} has no tolerance scale in test_golden.SCALE"
    return ATOL_FRACTION * SCALE[channel]


def _compare_rows(
    where: str, channels: list[str], t: np.ndarray, now: np.ndarray, golden: np.ndarray
) -> list[tuple[float, str]]:
    """(first differing time, message) for every channel of ``now`` that differs."""
    out = []
    for j, ch in enumerate(channels):
        a, d = now[:, j], golden[:, j]
        atol = _atol(ch)
        bad = ~np.isclose(a, d, rtol=RTOL, atol=atol, equal_nan=True)
        if not bad.any():
            continue
        k = int(np.flatnonzero(bad)[0])
        head = (
            f"{where}: channel {ch!r} first differs at t = {t[k]:.3f} s "
            f"(golden {float(d[k])!r}, now {float(a[k])!r}; atol {atol:.3g}, rtol {RTOL:g})"
        )
        try:
            np.testing.assert_allclose(a, d, rtol=RTOL, atol=atol)
        except AssertionError as exc:
            out.append((float(t[k]), f"{head}\n{str(exc).strip()}"))
        else:  # pragma: no cover - isclose and assert_allclose share one criterion
            out.append((float(t[k]), head))
    return out


@pytest.mark.parametrize("path", GOLDEN_FILES, ids=[p.stem for p in GOLDEN_FILES])
def test_golden_run(path: Path) -> None:
    with np.load(path, allow_pickle=False) as f:
        g = {k: f[k] for k in f.files}
    case = cases.Case(str(g["scenario"]), str(g["controller"]), str(g["plant"]))
    assert case.stem == path.stem, f"{path.name} holds the case {case.stem}"
    assert int(g["decimation"]) == cases.DECIMATION and int(g["seed"]) == cases.SEED
    run = cases.run_case(case)
    rec = run.record()
    channels = [str(c) for c in g["channels"]]
    assert channels == [str(c) for c in rec["channels"]], (
        f"{case.label}: channels changed: golden {channels}, now {list(rec['channels'])}"
    )
    where = f"{case.scenario} / {case.controller} ({case.plant} plant)"
    problems: list[tuple[float, str]] = []
    n_gold, n_now = int(g["n_rows"]), int(rec["n_rows"])
    ti = channels.index("t")
    if str(g["status"]) != run.status or n_gold != n_now:
        t_end = float(min(g["final_row"][ti], rec["final_row"][ti]))
        problems.append(
            (
                t_end,
                f"{where}: run ended differently at t = {t_end:.3f} s: golden "
                f"{n_gold} rows, status {str(g['status'])!r}; now {n_now} rows, "
                f"status {run.status!r}",
            )
        )
    m = min(len(g["data"]), len(rec["data"]))
    problems += _compare_rows(
        f"{where}, every {cases.DECIMATION}th row",
        channels,
        g["data"][:m, ti],
        rec["data"][:m],
        g["data"][:m],
    )
    if n_gold == n_now:
        problems += _compare_rows(
            f"{where}, final row",
            channels,
            g["final_row"][None, ti],
            rec["final_row"][None, :],
            g["final_row"][None, :],
        )
        for key, scale in SUMMARY_SCALE.items():
            a, d = float(rec[key]), float(g[key])
            if not np.isclose(a, d, rtol=RTOL, atol=ATOL_FRACTION * scale):
                problems.append((np.inf, f"{where}: {key} golden {d!r}, now {a!r}"))
    if problems:
        problems.sort(key=lambda p: p[0])
        pytest.fail(
            f"{where}: {len(problems)} difference(s) from {path.name}, earliest first "
            f"(regenerate with `python tests/golden/regenerate.py` only if intended):\n\n"
            + "\n\n".join(msg for _, msg in problems),
            pytrace=False,
        )


def test_golden_files_cover_every_case() -> None:
    """One stored file per case (a missing file would silently drop a case)."""
    want = sorted(c.path.name for c in cases.all_cases())
    have = sorted(p.name for p in GOLDEN_FILES)
    assert have == want, (
        f"missing {sorted(set(want) - set(have))}, extra {sorted(set(have) - set(want))}; "
        "run python tests/golden/regenerate.py"
    )


def test_golden_readme_records_provenance() -> None:
    info = json.loads(cases.README.read_text(encoding="utf-8"))
    assert info["command"] == "python tests/golden/regenerate.py"
    assert len(info["git_commit"]) == 40
    assert {"pneutrack", "numpy", "numba"} <= set(info["versions"])
    assert sorted(c["file"] for c in info["cases"]) == sorted(p.name for p in GOLDEN_FILES)
    for c in info["cases"]:
        with np.load(GOLDEN / c["file"], allow_pickle=False) as f:
            assert str(f["status"]) == c["status"], c["file"]
    assert info["diverged"] == [c["file"] for c in info["cases"] if c["status"] != "ok"]
