"""Saving and loading runs: atomic files, the CSV log, the manifest, run directories.

A run directory holds everything needed to rebuild its report without re-running::

    DIR/rig.toml        the complete rig (every table, SI)
    DIR/scenario.toml   the scenario as run (when there is one)
    DIR/controller.json the controller file (docs/controller-file.md)
    DIR/log.csv         one row per control sample, columns of pneutrack._types.CHANNELS, SI
    DIR/manifest.json   version, command line, seed, plant, controller, how the run ended

Every file is written to a temporary name in the same directory and renamed into place,
so a crash never leaves a half-written file.
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pneutrack._types import CHANNELS, LOOP_CHANNELS, Array, JsonDict
from pneutrack.errors import ParameterError
from pneutrack.params import RigParams, rig_to_toml, rig_warnings

__all__ = [
    "SimResult",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_json",
    "read_json",
    "log_csv_text",
    "write_log_csv",
    "read_log_csv",
    "make_manifest",
    "save_run",
    "timing_stats",
    "TimingStats",
    "Spread",
    "RUN_FILES",
    "REPORT_FILES",
    "count_log_rows",
    "clear_run_dir",
]


@dataclass(frozen=True)
class SimResult:
    """A closed-loop run: time-major samples (n, len(channels)) and what produced them.

    Columns are ``channels`` (default :data:`CHANNELS`), SI units. ``meta`` holds the plant,
    controller, seed, Ts, substeps, delay and status ('ok' or why it stopped).
    """

    data: Array
    meta: dict[str, Any] = field(default_factory=dict)
    channels: tuple[str, ...] = CHANNELS

    def __getitem__(self, name: str) -> Array:
        try:
            j = self.channels.index(name)
        except ValueError:
            raise KeyError(f"no channel {name!r}: have {', '.join(self.channels)}") from None
        return self.data[:, j]

    def __len__(self) -> int:
        return int(self.data.shape[0])

    @property
    def t(self) -> Array:
        return self["t"]

    def errors(self) -> tuple[Array, Array]:
        """(e_f, e_x) = references minus true outputs [N], [m]."""
        return self["F_ref"] - self["F"], self["x_ref"] - self["x"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename).

    The file gets the usual permissions (0666 less the process umask at import), not the
    owner-only mode of the temporary file.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    try:
        os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return p


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def write_json(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON atomically (numpy values converted, NaN -> null)."""
    return atomic_write_text(path, json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n")


def read_json(path: str | Path) -> Any:
    """Read a JSON file; a missing or malformed file raises ParameterError naming it."""
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError(f"{str(p)!r} not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{str(p)!r} is not readable JSON: {exc}") from None


def log_csv_text(data: Array, channels: Sequence[str] = CHANNELS, header: bool = True) -> str:
    """CSV text of time-major samples: a header of channel names, full float precision."""
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.asarray(data, dtype=np.float64).reshape(-1, len(channels)),
        delimiter=",",
        fmt="%.17g",
        header=",".join(channels) if header else "",
        comments="",
    )
    return buf.getvalue()


def write_log_csv(path: str | Path, result: SimResult) -> Path:
    """``log.csv``: one row per control sample, the columns of ``result.channels``, SI."""
    return atomic_write_text(path, log_csv_text(result.data, result.channels))


#: Columns every report reads (metrics and figures): ``read_log_csv(..., require=LOG_REQUIRED)``.
LOG_REQUIRED = ("t", "F_ref", "x_ref", "F", "x", "u_a", "u_b")


def read_log_csv(
    path: str | Path, meta: dict[str, Any] | None = None, require: Sequence[str] = ("t",)
) -> SimResult:
    """Read a ``log.csv`` written by :func:`write_log_csv` (or a chunked real-time log).

    A last line cut short by a crash is dropped. Any other row that does not hold one
    number per channel is skipped, and its line number (1 = the header) is listed in the
    result's ``meta["bad_rows"]``: every valid row is kept.

    Raises
    ------
    ParameterError
        The file is missing, not UTF-8 text, empty, or its header lacks ``t`` or a
        column of ``require`` (:data:`LOG_REQUIRED` for a report).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"log {str(p)!r} not found") from None
    except UnicodeDecodeError as exc:
        raise ParameterError(
            f"log {str(p)!r} is not UTF-8 text: {exc.reason} at byte {exc.start}"
        ) from None
    except OSError as exc:
        raise ParameterError(f"log {str(p)!r} cannot be read: {exc.strerror}") from None
    lines = text.splitlines()
    if not lines:
        raise ParameterError(f"log {str(p)!r} is empty")
    if len(lines) > 1 and not text.endswith("\n"):
        lines = lines[:-1]  # a row without its newline was cut short: its last number may be too
    channels = tuple(c.strip() for c in lines[0].split(","))
    if "t" not in channels:
        raise ParameterError(f"log {str(p)!r}: header has no 't' column")
    missing = [c for c in require if c not in channels]
    if missing:
        raise ParameterError(
            f"log {str(p)!r}: header has no {', '.join(repr(c) for c in missing)} column "
            f"(a log needs {', '.join(require)})"
        )
    rows = []
    bad: list[int] = []
    for number, line in enumerate(lines[1:], start=2):
        parts = line.split(",")
        try:
            if len(parts) != len(channels):
                raise ValueError
            rows.append([float(v) for v in parts])
        except ValueError:
            bad.append(number)
    data = np.array(rows, dtype=np.float64).reshape(-1, len(channels))
    out_meta = dict(meta or {})
    if bad:
        out_meta["bad_rows"] = bad
    return SimResult(data, out_meta, channels)


def make_manifest(
    *,
    command: Sequence[str] | None,
    rig: RigParams,
    seed: int | None,
    extra: Mapping[str, Any] | None = None,
) -> JsonDict:
    """The manifest of a run: package version, command line, rig, seed, platform."""
    import numba
    import scipy

    from pneutrack import __version__

    man: JsonDict = {
        "pneutrack_version": __version__,
        "command": list(command) if command is not None else None,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "seed": seed,
        "rig": rig.to_dict(),
        "rig_derived": sorted(f"[{t}] {k}" for t, k in rig.derived),
        "rig_warnings": rig_warnings(rig),
    }
    if extra:
        man.update(extra)
    return man


def save_run(
    out: str | Path,
    result: SimResult,
    *,
    rig: RigParams,
    seed: int | None,
    command: Sequence[str] | None,
    controller: Mapping[str, Any] | None = None,
    scenario_toml: str | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write a run directory (module docstring); the manifest is written last.

    Returns the directory. Each file is atomic; a directory whose manifest is missing
    was interrupted while being written.
    """
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    atomic_write_text(d / "rig.toml", rig_to_toml(rig))
    if scenario_toml is not None:
        atomic_write_text(d / "scenario.toml", scenario_toml)
    if controller is not None:
        write_json(d / "controller.json", controller)
    write_log_csv(d / "log.csv", result)
    man = make_manifest(command=command, rig=rig, seed=seed, extra={**result.meta, **(extra or {})})
    man["samples"] = len(result)
    man["channels"] = list(result.channels)
    write_json(d / "manifest.json", man)
    return d


@dataclass(frozen=True)
class Spread:
    """Median, 99th percentile and maximum of a quantity (NaN when there are no samples)."""

    median: float
    p99: float
    max: float

    @classmethod
    def of(cls, v: Array) -> Spread:
        """The spread of the samples ``v``."""
        if not len(v):
            return cls(math.nan, math.nan, math.nan)
        return cls(float(np.median(v)), float(np.percentile(v, 99)), float(np.max(v)))

    def to_dict(self) -> dict[str, float]:
        """JSON-ready form."""
        return {"median": self.median, "p99": self.p99, "max": self.max}


@dataclass(frozen=True)
class TimingStats:
    """How a real-time run kept its deadlines (:func:`timing_stats`).

    Attributes
    ----------
    clock : {'real', 'fake'}
        A fake clock (``run --fast``, tests) makes the times void.
    Ts : float
        Sampling period [s].
    samples : int
        Samples served.
    lateness_us, compute_us : Spread
        Wake-up lateness and compute time of the served samples [us].
    overruns : int
        Samples whose lateness plus compute time exceeded Ts.
    missed_deadlines : int
        Deadlines dropped (the loop's 'missed' column summed).
    """

    clock: str
    Ts: float
    samples: int
    lateness_us: Spread
    compute_us: Spread
    overruns: int
    missed_deadlines: int

    def to_dict(self) -> JsonDict:
        """JSON-ready form (the manifest's ``timing``)."""
        return {
            "clock": self.clock,
            "Ts": self.Ts,
            "samples": self.samples,
            "lateness_us": self.lateness_us.to_dict(),
            "compute_us": self.compute_us.to_dict(),
            "overruns": self.overruns,
            "missed_deadlines": self.missed_deadlines,
        }


def timing_stats(data: Array, Ts: float, realtime: bool) -> TimingStats:
    """Lateness and compute-time statistics [us] and deadline counts of loop rows."""
    j = LOOP_CHANNELS.index
    late = data[:, j("lateness")] * 1e6
    comp = data[:, j("compute_time")] * 1e6
    missed = data[:, j("missed")]
    return TimingStats(
        clock="real" if realtime else "fake",
        Ts=Ts,
        samples=len(data),
        lateness_us=Spread.of(late),
        compute_us=Spread.of(comp),
        overruns=int(np.sum((late + comp) > Ts * 1e6)) if len(comp) else 0,
        missed_deadlines=int(np.sum(missed)) if len(missed) else 0,
    )


# ---------------------------------------------------------------- the files of a run directory

#: The files ``simulate`` and ``run`` write into a run directory (the manifest first: it is
#: what marks the directory as holding a run) and those ``pneutrack report`` adds beside.
RUN_FILES = ("manifest.json", "log.csv", "rig.toml", "scenario.toml", "controller.json")
REPORT_FILES = ("metrics.json", "figure.png", "figure.svg", "report.html")


def count_log_rows(path: str | Path) -> int | None:
    """Complete data lines in a ``log.csv`` (a cut-short last one is not counted); None
    when the file cannot be read. Reads in blocks: a long run's log is not loaded."""
    n = 0
    try:
        with open(path, "rb") as fh:
            while block := fh.read(1 << 20):
                n += block.count(b"\n")
    except OSError:
        return None
    return max(0, n - 1)  # the header


def clear_run_dir(out: str | Path) -> list[str]:
    """Remove what a previous run left in ``out``; returns the names removed.

    Only the files the package writes there (:data:`RUN_FILES`, the manifest first, so
    that a directory cut short here is no longer taken for a run; then
    :data:`REPORT_FILES`) and the temporary files of their atomic writes
    (``.NAME.*.tmp``, left by a process killed while writing); nothing else is touched.
    """
    d = Path(out)
    removed = []
    for name in (*RUN_FILES, *REPORT_FILES):
        p = d / name
        if p.is_symlink() or p.is_file():
            p.unlink()
            removed.append(name)
        for tmp in d.glob(f".{name}.*.tmp"):
            if tmp.is_file():
                tmp.unlink(missing_ok=True)
    return removed
