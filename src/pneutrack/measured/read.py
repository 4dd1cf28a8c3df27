"""Reading a measured log: a pneutrack run directory or a CSV file from other software.

How a file is read (``docs/measured-data.md`` for the user's side):

1. Lines before the header that are blank or start with ``#`` are skipped; the header is
   the first other line (UTF-8, with or without a byte-order mark; Latin-1 if it is not
   UTF-8), unless that line holds only numbers and the last comment as many fields: then
   the comment is the header (what ``np.savetxt(..., header=...)`` writes). Its separator
   is ``;`` if it holds one, else a tab if it holds one, else ``,``. Names are stripped of
   blanks and double quotes.
2. The data lines are counted in blocks of bytes (newlines, separators, quotes), without
   loading the file: every line must hold as many fields as the header. Blank lines at
   the end are ignored. A pneutrack log whose last line has no newline was cut short by
   a crash: that line is dropped, with a warning.
3. The columns needed are converted by :func:`numpy.loadtxt` (correctly rounded, in C)
   straight from the file. With ``;`` as separator a ``,`` in a number is its decimal
   point (the text is then converted in memory).
4. Only when step 2 or 3 finds a problem is the file scanned line by line in Python, up
   to the first bad line, to name its line and column. An empty cell of an optional
   column (a pressure, a reference) drops that quantity with a warning; anywhere else,
   and any cell that is not a number, is refused.
5. Units are converted to SI (:mod:`pneutrack.measured.columns`) and the samples checked
   (:mod:`pneutrack.measured.checks`).
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from pneutrack._types import CHANNELS, LOOP_CHANNELS, PLANTS, Array
from pneutrack.errors import ParameterError
from pneutrack.measured.checks import MIN_SAMPLES, X_RANGE, Where, check_samples
from pneutrack.measured.columns import KEYS, PRESSURES, REFERENCES, REQUIRED, ColumnMap
from pneutrack.measured.log import MeasuredLog
from pneutrack.results import read_json

__all__ = ["read_measured", "P_ATM"]

P_ATM = 101325.0
"""Standard atmospheric pressure [Pa], the default for gauge pressure units."""
_P_ATM_RANGE = (5e4, 1.2e5)
_BLOCK = 1 << 20
_WS = b" \t\r\n\f\v"
_NUMBER = re.compile(r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf(?:inity)?)", re.I)
# What a pneutrack log's columns F and x hold: the simulator's true states.
_TRUE_STATES = {"F": "force", "x": "position"}


@dataclass(frozen=True)
class _Layout:
    """Where the data of a CSV file are (steps 1 and 2 of the module docstring)."""

    path: Path
    names: tuple[str, ...]
    delimiter: str
    header_line: int  # 1-based
    skip: int  # lines before the first data line
    start: int  # byte offset of the first data line
    end: int  # byte offset after the last data line read
    lines: int  # data lines in [start, end)
    separators: int  # delimiters in [start, end)
    quoted: bool
    decimal_comma: bool
    cut_short: bool
    pneutrack_log: bool  # a run's log.csv, or a header of pneutrack's channels


@dataclass(frozen=True)
class _Problem:
    """The first bad line: its number, the key of the bad cell (None: the line), what."""

    line: int
    key: str | None
    what: str
    empty: bool = False


def _decode(raw: bytes) -> str:
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _is_number(cell: str, decimal_comma: bool) -> bool:
    cell = cell.strip()
    return bool(_NUMBER.fullmatch(cell.replace(",", ".") if decimal_comma else cell))


def _split(line: str, delim: str) -> list[str]:
    return [n.strip().strip('"').strip() for n in line.split(delim)]


def _header(fh: BinaryIO, source: str) -> tuple[int, str, int, int]:
    """(header line, header text, lines before the data, offset of the data).

    The header is the first line neither blank nor a ``#`` comment, unless that line
    holds only numbers and the last comment has as many fields: then that comment is
    the header (``np.savetxt(..., header=...)`` writes ``# t,x,...``)."""
    line_no = 0
    comment: tuple[int, str] | None = None
    while True:
        pos = fh.tell()
        raw = fh.readline()
        line_no += 1
        if not raw:
            raise ParameterError(f"{source!r}: no header line (the file holds no data)")
        text = _decode(raw).strip()
        if text.startswith("#"):
            comment = (line_no, text.lstrip("#").strip())
        elif text:
            break
    if comment is not None:
        delim = _delimiter(comment[1])
        fields = _split(text, delim)
        if len(_split(comment[1], delim)) == len(fields) and all(
            _is_number(f, delim == ";") for f in fields
        ):
            return comment[0], comment[1], line_no - 1, pos
    return line_no, text, line_no, fh.tell()


def _delimiter(header: str) -> str:
    return ";" if ";" in header else "\t" if "\t" in header else ","


def _layout(path: Path, source: str, pneutrack_log: bool) -> _Layout:
    with open(path, "rb") as fh:
        header_line, text, skip, start = _header(fh, source)
        delim = _delimiter(text)
        names = tuple(_split(text, delim))
        pneutrack_log = pneutrack_log or names in (CHANNELS, LOOP_CHANNELS)
        size = fh.seek(0, io.SEEK_END)
        end = size  # after the last byte that is not a blank
        while end > start:
            fh.seek(max(start, end - _BLOCK))
            block = fh.read(end - max(start, end - _BLOCK)).rstrip(_WS)
            if block:
                end = max(start, end - _BLOCK) + len(block)
                break
            end = max(start, end - _BLOCK)
        cut = pneutrack_log and end == size and end > start  # the last line has no newline
        if cut:
            pos = end
            while pos > start:
                fh.seek(max(start, pos - _BLOCK))
                block = fh.read(pos - max(start, pos - _BLOCK))
                k = block.rfind(b"\n")
                if k >= 0:
                    pos = max(start, pos - _BLOCK) + k + 1
                    break
                pos = max(start, pos - _BLOCK)
            end = pos
        sep_byte = ord(delim)
        newlines = separators = 0
        quoted = comma = False
        fh.seek(start)
        left = end - start
        while left > 0:
            block = fh.read(min(_BLOCK, left))
            left -= len(block)
            a = np.frombuffer(block, dtype=np.uint8)  # numpy counts ~4x faster than bytes
            newlines += int(np.count_nonzero(a == 10))
            separators += int(np.count_nonzero(a == sep_byte))
            quoted = quoted or b'"' in block
            comma = comma or (delim == ";" and b"," in block)
    lines = newlines + (1 if end > start and not cut else 0)
    return _Layout(
        path,
        names,
        delim,
        header_line,
        skip,
        start,
        end,
        lines,
        separators,
        quoted,
        comma,
        cut,
        pneutrack_log,
    )


def _scan(lay: _Layout, cols: Mapping[str, int]) -> list[_Problem]:
    """The problems of the first bad data line (all of its bad cells), or none."""
    with open(lay.path, encoding="latin-1", newline="") as fh:
        for _ in range(lay.skip):
            fh.readline()
        reader = csv.reader(fh, delimiter=lay.delimiter, quotechar='"')
        seen = 0
        for fields in reader:
            line = lay.skip + reader.line_num
            if seen >= lay.lines:
                break
            seen += 1
            if not any(f.strip() for f in fields):
                return [_Problem(line, None, "is empty: rows must follow without blank lines")]
            if len(fields) != len(lay.names):
                return [
                    _Problem(line, None, f"has {len(fields)} fields, the header {len(lay.names)}")
                ]
            found = []
            for key, j in cols.items():
                cell = fields[j].strip()
                if not cell:
                    found.append(_Problem(line, key, "is empty", empty=True))
                elif not _is_number(cell, lay.decimal_comma):
                    found.append(_Problem(line, key, f"holds {cell!r}, not a number"))
            if found:
                return found
    return []


def _loadtxt(lay: _Layout, usecols: list[int]) -> Array:
    common = {
        "delimiter": lay.delimiter,
        "usecols": usecols,
        "ndmin": 2,
        "comments": None,
        "quotechar": '"' if lay.quoted else None,
        "dtype": np.float64,
    }
    if lay.decimal_comma:
        with open(lay.path, "rb") as fh:
            fh.seek(lay.start)
            text = fh.read(lay.end - lay.start).decode("latin-1").replace(",", ".")
        return np.loadtxt(io.StringIO(text), **common)  # type: ignore[call-overload, no-any-return]
    return np.loadtxt(  # type: ignore[call-overload, no-any-return]
        lay.path, skiprows=lay.skip, max_rows=lay.lines, encoding="latin-1", **common
    )


def _columns_needed(
    lay: _Layout, source: str, columns: ColumnMap, with_pressures: bool
) -> tuple[dict[str, int], list[str]]:
    """key -> column index of every quantity to read, and the warnings of those left out."""
    index: dict[str, list[int]] = {}
    for j, name in enumerate(lay.names):
        index.setdefault(name, []).append(j)
    have = ", ".join(repr(n) for n in lay.names[:40]) + (" ..." if len(lay.names) > 40 else "")
    needed: dict[str, int] = {}
    warnings: list[str] = []
    for key in KEYS:
        if key in PRESSURES and not with_pressures:
            continue
        name = columns[key].name
        if lay.pneutrack_log and name in _TRUE_STATES:
            raise ParameterError(
                f"{source!r}: column {name!r} of a pneutrack log is the simulator's true "
                f"{_TRUE_STATES[name]}, not a measurement: {key} must come from a measured "
                f"column ({'x_meas' if name == 'x' else 'F_meas'})"
            )
        js = index.get(name, [])
        if len(js) > 1:
            raise ParameterError(
                f"{source!r}: column {name!r} ({key}) appears {len(js)} times in the header "
                f"(CSV line {lay.header_line})"
            )
        if js:
            needed[key] = js[0]
        elif key in REQUIRED or columns.given(key):
            how = "as mapped" if columns.given(key) else "under its own name (no column map)"
            raise ParameterError(
                f"{source!r}: no column {name!r} for {key} {how}; the header (CSV line "
                f"{lay.header_line}) has {have}; required are {', '.join(REQUIRED)}, "
                "mapped with key=column[:unit] (--columns)"
            )
    missing = [k for k in PRESSURES if with_pressures and k not in needed]
    if missing:
        for k in PRESSURES:
            needed.pop(k, None)
        warnings.append(
            f"no pressures: the file has no column {', '.join(columns[k].name for k in missing)}"
            " (all four chamber pressures are needed)"
        )
    return needed, warnings


def _drop(needed: dict[str, int], key: str, why: str, warnings: list[str]) -> None:
    """Leave the optional quantity ``key`` out (all four pressures for one of them)."""
    if key in PRESSURES:
        for k in PRESSURES:
            needed.pop(k, None)
        warnings.append(f"pressures treated as absent: {why}")
    else:
        needed.pop(key, None)
        warnings.append(f"{key} treated as absent: {why}")


def _read_table(
    lay: _Layout, where: Where, needed: dict[str, int], warnings: list[str]
) -> dict[str, Array]:
    """Raw numbers (file units) of the ``needed`` columns, by key (steps 2-4)."""
    scanned_structure = False
    while True:
        keys = list(needed)
        problems: list[_Problem] = []
        if lay.separators != lay.lines * (len(lay.names) - 1) and not scanned_structure:
            problems = _scan(lay, needed)
            scanned_structure = not problems
        if not problems:
            try:
                data = _loadtxt(lay, [needed[k] for k in keys])
            except ValueError as exc:
                problems = _scan(lay, needed)
                if not problems:
                    raise where.fail(f"not readable as numbers: {exc}") from None
            else:
                if data.shape[0] == lay.lines:
                    return {k: data[:, i] for i, k in enumerate(keys)}
                problems = _scan(lay, needed)
                if not problems:
                    raise where.fail(f"{data.shape[0]} rows read of {lay.lines} lines")
        for p in problems:
            if p.key is None or not p.empty or p.key in REQUIRED:
                place = f"CSV line {p.line}" + ("" if p.key is None else f", {where.col(p.key)}")
                rule = (
                    f"; every row must hold a number for {', '.join(REQUIRED)}" if p.empty else ""
                )
                raise where.fail(f"{place} {p.what}{rule}")
        for p in problems:
            if p.key in needed:
                _drop(needed, p.key, f"{where.col(p.key)} is empty at CSV line {p.line}", warnings)


def _run_notes(run_dir: Path, with_pressures: bool) -> list[str]:
    """Warnings from a run directory's manifest (simulated pressures, how the run ended)."""
    try:
        man = read_json(run_dir / "manifest.json")
    except ParameterError as exc:
        return [f"manifest not read ({exc}): the run may have been interrupted"]
    if not isinstance(man, dict):
        return ["manifest.json is not a JSON object"]
    notes = []
    status = man.get("status")
    if status not in ("ok", "completed"):
        notes.append(f"the run's status is {status!r}, not 'ok' or 'completed'")
    backend = man.get("backend")
    simulated = man.get("plant") in PLANTS or (
        isinstance(backend, dict) and backend.get("true_outputs") == "plant"
    )
    if with_pressures and simulated:
        notes.append(
            "pressures of a simulated run: the simulator's noise-free chamber pressures, "
            "not measurements"
        )
    return notes


def read_measured(
    path: str | Path,
    columns: ColumnMap | None = None,
    *,
    with_pressures: bool = False,
    x_range: tuple[float, float] | None = None,
    p_atm: float = P_ATM,
) -> MeasuredLog:
    """Read the measured quantities of a pneutrack run directory or of a CSV file.

    Parameters
    ----------
    path : str or Path
        A pneutrack run directory (its ``log.csv`` is read) or a CSV file: a header row
        of names, then one row of numbers per sample, ``,``, ``;`` or tab separated.
    columns : ColumnMap, optional
        The file's names and units per key (:func:`~pneutrack.measured.parse_columns`);
        keys not given are looked for under their own names, SI. None: pneutrack's
        names, SI.
    with_pressures : bool
        Read the four chamber pressures P_a1, P_a2, P_b1, P_b2 (absolute). Missing, NaN
        or empty pressure cells leave ``P`` None, with a warning.
    x_range : (float, float), optional
        Plausible positions [m] of x_meas and x_ref (default [-0.01, 2]).
    p_atm : float
        Atmospheric pressure [Pa] added to gauge pressures (default 101325).

    Returns
    -------
    MeasuredLog
        t, u_a, u_b, x (x_meas), F (F_meas), and P, F_ref, x_ref when present, SI,
        read-only float64; ``Ts`` the mean sampling period; ``warnings``.

    Raises
    ------
    ParameterError
        One line naming the file and the column and/or the row, for each refusal of
        :mod:`pneutrack.measured.checks`, a missing required column, a cell that is not a
        number, an empty or NaN cell of a required column, a row of the wrong length,
        a pneutrack log's true state ``F`` or ``x`` mapped as a measurement, and a
        ``p_atm`` or ``x_range`` that is not plausible.
    """
    if not (math.isfinite(p_atm) and _P_ATM_RANGE[0] <= p_atm <= _P_ATM_RANGE[1]):
        raise ParameterError(
            f"p_atm = {p_atm!r} Pa: an atmospheric pressure is in "
            f"[{_P_ATM_RANGE[0]:g}, {_P_ATM_RANGE[1]:g}] Pa"
        )
    xr = X_RANGE if x_range is None else (float(x_range[0]), float(x_range[1]))
    if not (math.isfinite(xr[0]) and math.isfinite(xr[1]) and xr[0] < xr[1]):
        raise ParameterError(f"x_range = {x_range!r}: must be two finite numbers lo < hi [m]")
    p = Path(path)
    run_dir: Path | None = None
    if p.is_dir():
        if not (p / "log.csv").is_file():
            raise ParameterError(
                f"{str(p)!r} is a directory without log.csv: give a pneutrack run directory "
                "or a CSV file"
            )
        run_dir, p = p, p / "log.csv"
    elif p.name == "log.csv" and (p.parent / "manifest.json").is_file():
        run_dir = p.parent
    source = str(p)
    if not p.is_file():
        raise ParameterError(f"{source!r} not found")
    cols = ColumnMap() if columns is None else columns
    try:
        lay = _layout(p, source, pneutrack_log=run_dir is not None)
        needed, warnings = _columns_needed(lay, source, cols, with_pressures)
        where = Where(source, lay.skip + 1, cols)
        if lay.lines < MIN_SAMPLES:  # at most that many samples: not worth converting
            raise where.fail(f"{lay.lines} samples: a measured log needs at least {MIN_SAMPLES}")
        raw = _read_table(lay, where, needed, warnings)
    except OSError as exc:
        raise ParameterError(f"{source!r} cannot be read: {exc.strerror or exc}") from None
    if lay.cut_short:
        warnings.append(
            f"the last line (CSV line {lay.skip + lay.lines + 1}) was cut "
            "short, as by a crash: dropped"
        )
    arrays: dict[str, Array] = {}
    for key, v in raw.items():
        if key not in needed:
            continue  # a pressure left out with another one
        si = np.ascontiguousarray(cols[key].si.to_si(v, p_atm), dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(si))
        if bad.size and key in REQUIRED:
            raise where.fail(
                f"{where.col(key)} is {si[bad[0]]} at {where.row(int(bad[0]))}: the log "
                "must be complete (no NaN or infinite values)"
            )
        if bad.size:
            _drop(
                needed,
                key,
                f"{where.col(key)} is {si[bad[0]]} in {bad.size} of {len(si)} rows, the first "
                f"at {where.row(int(bad[0]))}",
                warnings,
            )
            continue
        arrays[key] = si
    arrays = {k: v for k, v in arrays.items() if k in needed}
    Ts = check_samples(where, arrays, x_range=xr, p_atm=p_atm)
    pressures = all(k in arrays for k in PRESSURES)
    P = np.column_stack([arrays[k] for k in PRESSURES]) if pressures else None
    for v in (*arrays.values(), *([] if P is None else [P])):
        v.flags.writeable = False
    if run_dir is not None:
        warnings[:0] = _run_notes(run_dir, pressures)
    return MeasuredLog(
        source=source,
        t=arrays["t"],
        u_a=arrays["u_a"],
        u_b=arrays["u_b"],
        x=arrays["x_meas"],
        F=arrays["F_meas"],
        P=P,
        F_ref=arrays.get(REFERENCES[0]),
        x_ref=arrays.get(REFERENCES[1]),
        Ts=Ts,
        warnings=tuple(warnings),
    )
