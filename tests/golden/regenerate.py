"""Regenerate the golden runs in ``tests/golden/`` (checked by ``tests/test_golden.py``).

The golden runs freeze the simulator's numbers so that any later change of them is a
visible, reviewed change: for every builtin scenario (``pneutrack.scenarios.SCENARIOS``)
and every controller (``pneutrack._types.CONTROLLERS``) on the virtual rig, plus fig8a on
the paper plant with the proposed and the P controller, this script simulates the run
(seed 0, exactly as ``pneutrack simulate`` does with its defaults; see ``cases.py``) and
stores ``tests/golden/<scenario>__<controller>[__paper].npz`` with the channel names,
every 10th row of all channels, the full-length final row and the RMS of e_f and e_x.
A run that raises ``SimulationDiverged`` is stored with its partial result and its
status ``'diverged: ...'`` (in its file and in README.json); nothing is skipped.
``tests/golden/README.json`` records the command, the git commit, whether ``src/`` had
uncommitted changes, and the pneutrack, numpy, numba, scipy, control and Python versions.

Run it from the repository root::

    python tests/golden/regenerate.py

with this checkout's ``src/`` providing ``pneutrack`` (if the environment's editable
install points at another checkout, put this one first: ``PYTHONPATH=src``). The script
refuses to run when ``pneutrack`` is imported from anywhere else, since the recorded
commit would not be the one that produced the numbers. Files whose stored arrays are
unchanged are left untouched (their bytes would differ only by zip timestamps), so
``git status`` after a regeneration lists exactly the cases whose numbers moved.
Regenerating is a deliberate act: review the diff of README.json and the test's failure
messages before committing new numbers.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, cast

import cases  # tests/golden/cases.py: this script's directory is sys.path[0]
import numpy as np

COMMAND = "python tests/golden/regenerate.py"
REPO_ROOT = cases.GOLDEN_DIR.parent.parent


def _git(*args: str) -> str:
    try:
        out = subprocess.run(
            ["git", *args], cwd=REPO_ROOT, capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


def _version(dist: str) -> str:
    try:
        return version(dist)
    except PackageNotFoundError:
        return "not installed"


def _same_record(path: Path, record: dict[str, np.ndarray]) -> bool:
    """True if ``path`` holds exactly ``record`` (same keys, dtypes and values)."""
    if not path.exists():
        return False
    try:
        with np.load(path, allow_pickle=False) as old:
            if set(old.files) != set(record):
                return False
            return all(
                old[k].dtype == v.dtype and old[k].shape == v.shape and np.array_equal(old[k], v)
                for k, v in record.items()
            )
    except (OSError, ValueError):
        return False


def _check_import_location() -> str:
    import pneutrack

    here = Path(pneutrack.__file__).resolve().parent
    want = (REPO_ROOT / "src" / "pneutrack").resolve()
    if here != want:
        raise SystemExit(
            f"regenerate.py: pneutrack is imported from {here}, not from this checkout's "
            f"{want}; run as PYTHONPATH=src {COMMAND} from {REPO_ROOT}"
        )
    return str(pneutrack.__version__)


def main() -> int:
    """Simulate every case, write the changed .npz files and README.json."""
    pneutrack_version = _check_import_location()
    todo = cases.all_cases()
    wanted = {c.path for c in todo}
    summary: list[dict[str, Any]] = []
    written = 0
    for case in todo:
        run = cases.run_case(case)
        rec = run.record()
        if not _same_record(case.path, rec):
            # cast: mypy checks ``**rec`` against savez_compressed's ``allow_pickle: bool``.
            np.savez_compressed(case.path, **cast("dict[str, Any]", rec))
            written += 1
        rms_f, rms_x = run.rms_errors()
        summary.append(
            {
                "file": case.path.name,
                "scenario": case.scenario,
                "controller": case.controller,
                "plant": case.plant,
                "status": run.status,
                "n_rows": len(run.result),
                "rms_e_f": rms_f,
                "rms_e_x": rms_x,
            }
        )
        print(
            f"{case.path.name:36s} {run.status:8.8s} {len(run.result):6d} rows  "
            f"RMS e_f {rms_f:9.4f} N  e_x {rms_x * 1e3:8.4f} mm",
            file=sys.stderr,
        )
    stale = sorted(p for p in cases.GOLDEN_DIR.glob("*.npz") if p not in wanted)
    for p in stale:
        p.unlink()
    dirty = _git("status", "--porcelain", "--", "src", "pyproject.toml")
    diverged = [s["file"] for s in summary if s["status"] != "ok"]
    readme = {
        "what": (
            "Golden runs of pneutrack's simulator, checked by tests/test_golden.py. Each "
            "<scenario>__<controller>[__paper].npz holds every "
            f"{cases.DECIMATION}th row of all channels, the full-length final row and the "
            "RMS of e_f and e_x; see tests/golden/cases.py (Run.record)."
        ),
        "command": COMMAND,
        "git_commit": _git("rev-parse", "HEAD"),
        "source_dirty": dirty not in ("", "unknown"),
        "seed": cases.SEED,
        "decimation": cases.DECIMATION,
        "versions": {
            "pneutrack": pneutrack_version,
            "numpy": np.__version__,
            "numba": _version("numba"),
            "scipy": _version("scipy"),
            "control": _version("control"),
            "slycot": _version("slycot"),
            "python": platform.python_version(),
        },
        "platform": f"{platform.system()} {platform.machine()}",
        "diverged": diverged,
        "cases": summary,
    }
    cases.README.write_text(json.dumps(readme, indent=2) + "\n", encoding="utf-8")
    print(
        f"{len(todo)} cases: {written} file(s) written, {len(todo) - written} unchanged, "
        f"{len(stale)} stale removed, {len(diverged)} diverged -> {cases.GOLDEN_DIR}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
