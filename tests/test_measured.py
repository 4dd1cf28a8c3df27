"""Measured data: a run directory and CSV files of other software read to the same arrays,
only measured columns, exact unit conversions, and one-line refusals that name the place."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pneutrack._types import LOOP_CHANNELS, Array
from pneutrack.cli import main
from pneutrack.errors import ParameterError
from pneutrack.measured import (
    KEYS,
    PRESSURES,
    UNITS,
    Column,
    ColumnMap,
    MeasuredLog,
    parse_columns,
    read_measured,
    unit,
    write_csv,
)
from pneutrack.measured.columns import PSI
from pneutrack.results import read_log_csv

FOREIGN = "t=time:ms,x_meas=pos:mm,F_meas=force:kN,u_a=ua:V,u_b=ub:mV,P_a1=p1:bar_g"
FIELDS = {"t": "t", "u_a": "u_a", "u_b": "u_b", "x_meas": "x", "F_meas": "F"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("meas") / "run"
    assert main(["simulate", "--scenario", "fig7a", "--duration", "1", "--out", str(out)]) == 0
    return out


def _refused(match: str, fn: Callable[[], object]) -> str:
    """The one-line message of the ParameterError ``fn`` raises, which matches ``match``."""
    with pytest.raises(ParameterError, match=match) as info:
        fn()
    msg = str(info.value)
    assert "\n" not in msg
    return msg


# ------------------------------------------------------------------ a pneutrack run directory


def test_a_run_directory_gives_the_measured_columns_never_the_true_states(run_dir: Path) -> None:
    res = read_log_csv(run_dir / "log.csv")
    log = read_measured(run_dir)
    assert log.source == str(run_dir / "log.csv") and log.n == len(res) == 1000
    for key, field in (("t", "t"), ("u_a", "u_a"), ("u_b", "u_b"), ("x_meas", "x"),
                       ("F_meas", "F"), ("F_ref", "F_ref"), ("x_ref", "x_ref")):  # fmt: skip
        np.testing.assert_array_equal(getattr(log, field), res[key])  # the same digits
    # The true states differ from the measurements (A/D quantization and noise).
    assert np.any(log.x != res["x"]) and np.any(log.F != res["F"])
    assert log.P is None and log.warnings == ()
    np.testing.assert_allclose(log.Ts, 1e-3, rtol=1e-12, atol=0.0)  # mean of dt, round-off
    np.testing.assert_allclose(log.duration, 0.999, rtol=1e-12, atol=0.0)


def test_pressures_only_on_request_and_flagged_as_simulated(run_dir: Path) -> None:
    res = read_log_csv(run_dir / "log.csv")
    log = read_measured(run_dir, with_pressures=True)
    assert log.P is not None and log.P.shape == (1000, 4)
    np.testing.assert_array_equal(log.P, np.column_stack([res[k] for k in PRESSURES]))
    (w,) = log.warnings
    assert "simulated run" in w and "noise-free" in w
    assert read_measured(run_dir / "log.csv").P is None  # the file itself: still a run's log


def test_arrays_are_float64_and_read_only(run_dir: Path) -> None:
    log = read_measured(run_dir, with_pressures=True)
    for a in (log.t, log.u_a, log.u_b, log.x, log.F, log.P, log.F_ref, log.x_ref):
        assert a is not None and a.dtype == np.float64 and not a.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        log.x[0] = 0.0


def test_a_true_state_column_of_a_pneutrack_log_is_refused_as_a_measurement(
    run_dir: Path,
) -> None:
    _refused(
        r"'x' of a pneutrack log is the simulator's true position",
        lambda: read_measured(run_dir, parse_columns("x_meas=x")),
    )
    _refused(
        r"'F' of a pneutrack log is the simulator's true force",
        lambda: read_measured(run_dir / "log.csv", parse_columns("F_meas=F")),
    )


def test_a_log_cut_short_by_a_crash_loses_its_last_line(run_dir: Path, tmp_path: Path) -> None:
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    text = (d / "log.csv").read_text()
    (d / "log.csv").write_text(text[:-9])  # the last row without its end
    log = read_measured(d)
    assert log.n == 999 and any("(CSV line 1001) was cut short" in w for w in log.warnings)
    full = read_measured(run_dir)
    np.testing.assert_array_equal(log.x, full.x[:999])


def test_a_real_rig_log_with_nan_pressures_reads_without_them(
    run_dir: Path, tmp_path: Path
) -> None:
    """A real-time log of a back-end without pressure sensors (nidaqmx) holds NaN there."""
    res = read_log_csv(run_dir / "log.csv")
    data = np.column_stack([res.data, np.zeros((len(res), 3))])
    data[:, [res.channels.index(k) for k in PRESSURES]] = np.nan
    d = tmp_path / "rig"
    d.mkdir()
    header = ",".join(LOOP_CHANNELS)
    np.savetxt(d / "log.csv", data, delimiter=",", fmt="%.17g", header=header, comments="")
    man = {"status": "completed", "plant": "nidaqmx",
           "backend": {"name": "nidaqmx", "true_outputs": "measured"}}  # fmt: skip
    (d / "manifest.json").write_text(json.dumps(man))
    log = read_measured(d, with_pressures=True)
    assert log.P is None
    (w,) = log.warnings
    assert w == (
        "pressures treated as absent: P_a1 is nan in 1000 of 1000 rows, the first at data row 1 "
        "(CSV line 2)"
    )
    np.testing.assert_array_equal(log.x, res["x_meas"])


# ------------------------------------------------------------------ CSV files of other software


@pytest.mark.parametrize("delimiter", [",", ";", "\t"])
def test_a_foreign_csv_reads_to_the_run_directory_arrays(
    run_dir: Path, tmp_path: Path, delimiter: str
) -> None:
    direct = read_measured(run_dir, with_pressures=True)
    cols = parse_columns(FOREIGN + ",P_a2=p2:kPa,P_b1=p3:psi,P_b2=p4:MPa,F_ref=Fr:kN,x_ref=xr:cm")
    f = write_csv(direct, tmp_path / "other.csv", cols, delimiter=delimiter)
    assert f.read_text().splitlines()[0] == delimiter.join(
        ["time", "pos", "force", "ua", "ub", "p1", "p2", "p3", "p4", "Fr", "xr"]
    )
    back = read_measured(f, cols, with_pressures=True)
    assert back.warnings == () and back.source == str(f)
    for name in ("t", "u_a", "u_b", "x", "F", "P", "F_ref", "x_ref"):
        # one multiplication and one division of each value: a few ulp at most
        np.testing.assert_allclose(
            getattr(back, name), getattr(direct, name), rtol=1e-12, atol=0.0, err_msg=name
        )
    np.testing.assert_allclose(back.Ts, direct.Ts, rtol=1e-12, atol=0.0)


def test_without_a_column_map_a_csv_has_pneutrack_names_and_si(
    run_dir: Path, tmp_path: Path
) -> None:
    direct = read_measured(run_dir)
    f = write_csv(direct, tmp_path / "plain.csv", ColumnMap())
    back = read_measured(f)
    np.testing.assert_array_equal(back.x, direct.x)  # %.17g: every float64 round-trips
    np.testing.assert_array_equal(back.t, direct.t)


def test_decimal_commas_blank_header_lines_bom_crlf_and_quotes(
    run_dir: Path, tmp_path: Path
) -> None:
    """What spreadsheet exports do: ';' with decimal commas, a BOM, CRLF line ends,
    quoted names and numbers, comment lines before the header, blank lines at the end."""
    direct = read_measured(run_dir)
    cols = parse_columns(FOREIGN.replace(",P_a1=p1:bar_g", ""))
    f = write_csv(direct, tmp_path / "a.csv", cols, delimiter=";")
    lines = f.read_text().splitlines()
    body = [";".join(f'"{c}"' if i % 2 else c for i, c in enumerate(row.split(";")))
            for row in lines[1:]]  # fmt: skip
    header = ";".join(f'"{n}"' for n in lines[0].split(";"))
    text = "# exported by a logger\n\n" + header + "\n" + "\n".join(body).replace(".", ",")
    (tmp_path / "b.csv").write_bytes(
        b"\xef\xbb\xbf" + (text + "\n\n\n").replace("\n", "\r\n").encode()
    )
    back = read_measured(tmp_path / "b.csv", cols)
    for name in ("t", "u_a", "u_b", "x", "F", "x_ref", "F_ref"):
        np.testing.assert_allclose(
            getattr(back, name), getattr(direct, name), rtol=1e-12, atol=0.0, err_msg=name
        )


def test_a_foreign_csv_may_end_without_a_newline(run_dir: Path, tmp_path: Path) -> None:
    f = write_csv(read_measured(run_dir), tmp_path / "a.csv", ColumnMap())
    f.write_text(f.read_text().rstrip("\n"))
    log = read_measured(f)
    assert log.n == 1000 and log.warnings == ()  # not a pneutrack log: the line is whole


def test_a_header_written_as_a_comment_by_np_savetxt(tmp_path: Path) -> None:
    """``np.savetxt(..., header=...)`` writes ``# t,u_a,...``: that comment is the header."""
    cells = _table()
    data = np.array([[float(v) for v in row] for row in zip(*cells.values(), strict=True)])
    f = tmp_path / "np.csv"
    np.savetxt(f, data, delimiter=",", header="logged today\n" + ",".join(cells))
    log = read_measured(f)
    np.testing.assert_array_equal(log.x, data[:, 3])
    _refused(r"x_meas is nan at data row 3 \(CSV line 5\)", lambda: read_measured(_nan(f)))


def _nan(f: Path) -> Path:
    lines = f.read_text().splitlines()
    cells = lines[4].split(",")
    cells[3] = "nan"
    lines[4] = ",".join(cells)
    f.write_text("\n".join(lines) + "\n")
    return f


def test_a_pneutrack_log_copied_without_its_manifest_is_still_one(
    run_dir: Path, tmp_path: Path
) -> None:
    f = tmp_path / "copy.csv"
    f.write_text((run_dir / "log.csv").read_text()[:-5])
    assert read_measured(f).n == 999  # cut short: dropped
    _refused(r"'x' of a pneutrack log is the simulator's true position",
             lambda: read_measured(f, parse_columns("x_meas=x")))  # fmt: skip


# ------------------------------------------------------------------ units and the column map


@pytest.mark.parametrize(
    ("key", "name", "text", "si"),
    [
        ("t", "ms", "1500", 1.5),
        ("t", "us", "2500", 0.0025),
        ("x_meas", "mm", "143", 0.143),
        ("x_meas", "cm", "7", 0.07),
        ("x_meas", "um", "143", 0.000143),
        ("F_meas", "kN", "2.5", 2500.0),
        ("u_a", "mV", "-300", -0.3),
        ("P_a1", "kPa", "350", 350000.0),
        ("P_a1", "bar", "3.5", 350000.0),
        ("P_a1", "MPa", "0.35", 350000.0),
        ("P_a1", "bar_g", "2.5", 250000.0 + 101325.0),
        ("P_a1", "kPa_g", "250", 250000.0 + 101325.0),
        ("P_a1", "psi", "50", 50 * 6894.757293168361),
    ],
)
def test_unit_conversions_are_exact(key: str, name: str, text: str, si: float) -> None:
    """One correctly rounded operation per conversion: equal to the decimal SI value."""
    u = unit(key, name)
    v = u.to_si(np.array([float(text)]), 101325.0)
    assert v[0] == si
    np.testing.assert_allclose(u.from_si(v, 101325.0), [float(text)], rtol=1e-15, atol=0.0)


def test_psi_is_the_pound_force_per_square_inch() -> None:
    # NIST SP 811: 1 lbf = 0.45359237 kg * 9.80665 m/s^2 (exact), 1 in = 0.0254 m (exact)
    np.testing.assert_allclose(PSI, 0.45359237 * 9.80665 / 0.0254**2, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(PSI, 6894.757, rtol=1e-7, atol=0.0)  # the rounded handbook value


def test_a_file_in_mm_gives_the_decimal_metre_values(tmp_path: Path) -> None:
    t = np.arange(200)
    rows = [f"{k},{0.5 * np.sin(k / 7):.17g},0,{100 + k % 50},{k % 13}" for k in t]
    f = tmp_path / "mm.csv"
    f.write_text("ms,ua,ub,pos,force\n" + "\n".join(rows) + "\n")
    log = read_measured(f, parse_columns("t=ms:ms,u_a=ua,u_b=ub,x_meas=pos:mm,F_meas=force:kN"))
    assert log.x.tolist() == [float(f"0.{100 + k % 50:03d}") for k in t]
    assert log.F.tolist() == [float(k % 13 * 1000) for k in t]
    assert log.t.tolist() == [float(k) / 1000 for k in t] and log.Ts == 1e-3


def test_parse_columns_reads_the_full_syntax() -> None:
    cm = parse_columns(" t = time:ms , x_meas=Position [mm]:mm,F_meas=force:kN,u_a=ua,u_b=ub:mV ")
    assert cm["t"] == Column("t", "time", "ms")
    assert cm["x_meas"] == Column("x_meas", "Position [mm]", "mm")
    assert cm["u_a"] == Column("u_a", "ua", "V")  # no unit: SI
    assert cm["P_a1"] == Column("P_a1", "P_a1", "Pa")  # not given: its own name, SI
    assert cm.given("u_a") and not cm.given("P_a1")
    assert parse_columns(cm.spec()) == cm
    assert parse_columns("t=a:b:s")["t"] == Column("t", "a:b", "s")  # the unit after the last ':'
    assert Column("t", "a", "").unit == "s"  # an empty unit is SI


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("pos=x", r"item 'pos=x': unknown key 'pos': keys are t, u_a"),
        (
            "x_meas=pos:kN",
            r"'x_meas=pos:kN': unit 'kN' is a force unit: x_meas is a position, in m, mm",
        ),
        ("x_meas=pos:furlong", r"unit 'furlong' of x_meas is not known: a position is in m, mm"),
        ("F_meas=f:KN", r"unit 'KN' of F_meas is not known \(did you mean 'kN'\?\)"),
        ("x_meas=pos:mm_g", r"unit 'mm_g' of x_meas is not known"),
        ("t=a,t=b", r"item 't=b': key 't' given twice"),
        ("x_meas=c,F_meas=c", r"column 'c' given for both x_meas and F_meas"),
        ("x_meas=F_meas", r"column 'F_meas' given for both x_meas and F_meas"),
        ("t=a,,x_meas=b", r"an empty item"),
        ("t", r"item 't': not key=column\[:unit\]"),
        ("t=", r"item 't=': no column name"),
        ("t=a:", r"item 't=a:': no unit after ':'"),
        ("  ", r"--columns is empty"),
    ],
)
def test_parse_columns_refuses_in_one_line(spec: str, match: str) -> None:
    _refused(match, lambda: parse_columns(spec))


def test_a_column_map_built_directly_is_checked_too() -> None:
    _refused(
        r"key 't' given twice", lambda: ColumnMap((Column("t", "a", "s"), Column("t", "b", "ms")))
    )
    _refused(r"unit 'kN' is a force unit", lambda: Column("x_meas", "pos", "kN"))


# ------------------------------------------------------------------ refusals, one line each


def _table(n: int = 200) -> dict[str, list[str]]:
    """Cells of a plausible log (SI): time, two commands, position, force, pressures."""
    k = np.arange(n, dtype=np.float64)
    cols: dict[str, Array] = {
        "t": k * 1e-3, "u_a": 2 * np.sin(k / 10), "u_b": -np.sin(k / 10),
        "x_meas": 0.15 + 0.01 * np.sin(k / 20), "F_meas": 100 * np.cos(k / 15),
        "P_a1": 3e5 + 1e4 * np.sin(k / 9), "P_a2": 3e5 - 1e4 * np.sin(k / 9),
        "P_b1": 4e5 + 0 * k, "P_b2": 2e5 + 0 * k,
    }  # fmt: skip
    return {key: [f"{v:.17g}" for v in vals] for key, vals in cols.items()}


def _write(path: Path, cells: dict[str, list[str]], delimiter: str = ",") -> Path:
    names = list(cells)
    rows = zip(*(cells[n] for n in names), strict=True)
    path.write_text(delimiter.join(names) + "\n" + "".join(delimiter.join(r) + "\n" for r in rows))
    return path


def _set(cells: dict[str, list[str]], key: str, value: Callable[[int], str]) -> None:
    cells[key] = [value(i) for i in range(len(cells[key]))]


def test_the_plausible_table_reads(tmp_path: Path) -> None:
    log = read_measured(_write(tmp_path / "ok.csv", _table()), with_pressures=True)
    assert log.n == 200 and log.P is not None and log.warnings == ()
    assert log.F_ref is None and log.x_ref is None  # no references: fine


def test_a_missing_required_column_lists_what_the_file_has(tmp_path: Path) -> None:
    cells = _table()
    del cells["F_meas"]
    f = _write(tmp_path / "m.csv", cells)
    msg = _refused(r"no column 'F_meas' for F_meas under its own name", lambda: read_measured(f))
    assert str(f) in msg and "'t', 'u_a', 'u_b', 'x_meas', 'P_a1'" in msg
    _refused(
        r"no column 'force' for F_meas as mapped",
        lambda: read_measured(f, parse_columns("F_meas=force")),
    )
    f = _write(tmp_path / "ok.csv", _table())
    _refused(
        r"no column 'fr' for F_ref as mapped",  # an optional column mapped but absent
        lambda: read_measured(f, parse_columns("F_ref=fr")),
    )


def _edit(tmp_path: Path, change: Callable[[dict[str, list[str]]], None]) -> Path:
    cells = _table()
    change(cells)
    return _write(tmp_path / "bad.csv", cells)


def _row(key: str, i: int, value: str) -> Callable[[dict[str, list[str]]], None]:
    def change(cells: dict[str, list[str]]) -> None:
        cells[key][i] = value

    return change


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (_row("x_meas", 49, "abc"), r"CSV line 51, x_meas holds 'abc', not a number"),
        (_row("u_b", 49, "1,5"), r"CSV line 51 has 10 fields, the header 9"),
        (_row("x_meas", 49, ""), r"CSV line 51, x_meas is empty; every row must hold a number"),
        (
            _row("x_meas", 49, "nan"),
            r"x_meas is nan at data row 50 \(CSV line 51\): the log must be complete",
        ),
        (_row("t", 49, "inf"), r"t is inf at data row 50 \(CSV line 51\)"),
        (_row("t", 50, "0.049"), r"time t repeats to 0.049 s at data row 51 \(CSV line 52\)"),
        (_row("t", 50, "0.01"), r"time t goes back from 0.049 s to 0.01 s at data row 51"),
        (
            _row("t", 50, "0.0505"),
            r"steps by 0.0015 s to data row 51 \(CSV line 52\).*must be uniformly sampled",
        ),
        (
            _row("u_a", 9, "20"),
            r"u_a up to 20 V at data row 10 \(CSV line 11\): \|u\| is at most 15 V$",
        ),
        (
            _row("F_meas", 9, "-2e5"),
            r"F_meas down to -200000 N at data row 10 \(CSV line 11\): \|F\| is at most 100000 N",
        ),
        (
            _row("x_meas", 9, "-0.5"),
            r"x_meas down to -0.5 m at data row 10.*"
            r"outside the position range \[-0.01, 2\] m \(x_range\)",
        ),
        (
            _row("P_a1", 9, "0"),
            r"P_a1 down to 0 Pa at data row 10 \(CSV line 11\): "
            r"an absolute pressure is in \(0, 5e\+06\) Pa",
        ),
        (_row("P_b2", 9, "6e6"), r"P_b2 up to 6e\+06 Pa at data row 10"),
    ],
)
def test_a_bad_cell_is_refused_naming_its_row_and_column(
    tmp_path: Path, change: Callable[[dict[str, list[str]]], None], match: str
) -> None:
    f = _edit(tmp_path, change)
    msg = _refused(match, lambda: read_measured(f, with_pressures=True))
    assert msg.startswith(repr(str(f)) + ": ")


def test_a_blank_line_inside_the_data_is_refused(tmp_path: Path) -> None:
    f = _write(tmp_path / "b.csv", _table())
    lines = f.read_text().splitlines(keepends=True)
    f.write_text("".join(lines[:60] + ["\n"] + lines[60:]))
    _refused(
        r"CSV line 61 is empty: rows must follow without blank lines", lambda: read_measured(f)
    )


def test_fewer_than_100_samples(tmp_path: Path) -> None:
    f = _write(tmp_path / "s.csv", _table(99))
    _refused(r"s.csv': 99 samples: a measured log needs at least 100", lambda: read_measured(f))


def test_a_position_in_mm_read_as_m_names_the_unit(tmp_path: Path) -> None:
    f = _edit(tmp_path, lambda c: _set(c, "x_meas", lambda i: f"{143 + i % 7:.1f}"))
    msg = _refused(
        r"x_meas up to 149 m at data row 7 \(CSV line 8\): outside the position range .*"
        r"a position in mm read as m\? give x_meas=x_meas:mm$",
        lambda: read_measured(f),
    )
    assert str(f) in msg
    cols = parse_columns("x_meas=x_meas:mm")
    np.testing.assert_allclose(read_measured(f, cols).x[:2], [0.143, 0.144], rtol=1e-15, atol=0)
    _refused(
        r"outside the position range \[0, 0.1\] m",
        lambda: read_measured(f, cols, x_range=(0.0, 0.1)),
    )


def test_other_unit_mistakes_name_the_unit(tmp_path: Path) -> None:
    f = _edit(tmp_path, lambda c: _set(c, "u_a", lambda i: f"{2000 * np.sin(i / 10):.6g}"))
    _refused(
        r"u_a up to 1999.\d+ V .*a voltage in mV read as V\? give u_a=u_a:mV$",
        lambda: read_measured(f),
    )
    f = _edit(tmp_path, lambda c: _set(c, "P_a1", lambda i: "3.5"))  # bar read as Pa
    _refused(
        r"P_a1 at most 3.5 Pa: .*a pressure in bar read as Pa\? give P_a1=P_a1:bar$",
        lambda: read_measured(f, with_pressures=True),
    )
    f = _edit(tmp_path, lambda c: _set(c, "P_a1", lambda i: f"{-0.5 + i / 100:.6g}"))  # gauge
    _refused(
        r"P_a1 down to -50000 Pa .*a pressure in bar_g read as bar\? give P_a1=P_a1:bar_g$",
        lambda: read_measured(f, parse_columns("P_a1=P_a1:bar"), with_pressures=True),
    )


def test_no_excitation(tmp_path: Path) -> None:
    def still_valves(c: dict[str, list[str]]) -> None:
        _set(c, "u_a", lambda i: "0.1")
        _set(c, "u_b", lambda i: f"{0.0004 * (i % 2):.6g}")  # 0.4 mV of noise

    _refused(
        r"no excitation: u_a and u_b are constant to within 1 mV",
        lambda: read_measured(_edit(tmp_path, still_valves)),
    )

    def still_rig(c: dict[str, list[str]]) -> None:
        _set(c, "x_meas", lambda i: "0.15")
        _set(c, "F_meas", lambda i: "12.5")

    _refused(
        r"no excitation: x_meas and F_meas are constant",
        lambda: read_measured(_edit(tmp_path, still_rig)),
    )


def test_a_column_twice_in_the_header_is_refused(tmp_path: Path) -> None:
    f = _write(tmp_path / "d.csv", _table())
    text = f.read_text().replace("F_meas", "x_meas", 1)
    f.write_text(text)
    _refused(
        r"column 'x_meas' \(x_meas\) appears 2 times in the header \(CSV line 1\)",
        lambda: read_measured(f),
    )


def test_paths_and_arguments_that_are_not_plausible(tmp_path: Path) -> None:
    _refused(r"nowhere.csv' not found", lambda: read_measured(tmp_path / "nowhere.csv"))
    _refused(r"is a directory without log.csv", lambda: read_measured(tmp_path))
    (tmp_path / "empty.csv").write_text("# only a comment\n")
    _refused(r"no header line", lambda: read_measured(tmp_path / "empty.csv"))
    f = _write(tmp_path / "ok.csv", _table())
    _refused(
        r"p_atm = 1.01325 Pa: an atmospheric pressure is in",
        lambda: read_measured(f, p_atm=1.01325),
    )
    _refused(
        r"x_range = \(1.0, 0.0\): must be two finite numbers lo < hi",
        lambda: read_measured(f, x_range=(1.0, 0.0)),
    )


# ------------------------------------------------------------------ optional columns


def test_empty_or_missing_optional_columns_are_left_out_with_a_warning(tmp_path: Path) -> None:
    cells = _table()
    cells["F_ref"] = ["0"] * 200
    cells["x_ref"] = ["0.15"] * 200
    cells["x_ref"][120] = ""
    cells["P_b2"] = [""] * 200
    log = read_measured(_write(tmp_path / "o.csv", cells), with_pressures=True)
    assert log.P is None and log.x_ref is None and log.F_ref is not None
    assert log.warnings == (
        "pressures treated as absent: P_b2 is empty at CSV line 2",
        "x_ref treated as absent: x_ref is empty at CSV line 122",
    )
    del cells["P_b2"]
    log = read_measured(_write(tmp_path / "o.csv", cells), with_pressures=True)
    assert log.P is None
    assert log.warnings[0] == (
        "no pressures: the file has no column P_b2 (all four chamber pressures are needed)"
    )
    assert read_measured(_write(tmp_path / "o.csv", cells)).warnings[0].startswith("x_ref")


def test_a_non_numeric_optional_cell_is_refused(tmp_path: Path) -> None:
    f = _edit(tmp_path, _row("P_a2", 4, "n/a"))
    _refused(
        r"CSV line 6, P_a2 holds 'n/a', not a number", lambda: read_measured(f, with_pressures=True)
    )
    assert read_measured(f).P is None  # pressures not asked for: not read


# ------------------------------------------------------------------ the log object


def test_segments_select_half_open_windows(run_dir: Path) -> None:
    log = read_measured(run_dir)
    a, b = log.segment(0.2, 0.5), log.segment(0.5, 0.8)
    assert (a.n, b.n) == (300, 300)
    np.testing.assert_allclose([a.t[0], a.t[-1], b.t[0]], [0.2, 0.499, 0.5], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(a.x, log.x[200:500])
    assert a.Ts == log.Ts and a.source == log.source and not a.x.flags.writeable
    _refused(
        r"segment \[2, 3\) s holds no sample: .* spans \[0, 0.999\] s",
        lambda: log.segment(2.0, 3.0),
    )
    _refused(r"t0 must be < t1", lambda: log.segment(0.5, 0.5))


def test_a_log_built_by_hand_is_checked(run_dir: Path) -> None:
    log = read_measured(run_dir)
    _refused(
        r"MeasuredLog.x has shape \(999,\): must be \(1000,\)", lambda: replace(log, x=log.x[1:])
    )
    _refused(r"MeasuredLog.P has shape \(1000, 3\)", lambda: replace(log, P=np.zeros((1000, 3))))
    _refused(r"MeasuredLog.Ts = 0.0", lambda: replace(log, Ts=0.0))
    mine = np.arange(1000.0)
    built = replace(log, t=mine)
    mine[0] = -1.0  # the log holds a copy
    assert built.t[0] == 0.0


def test_write_csv_refuses_what_it_cannot_write(run_dir: Path, tmp_path: Path) -> None:
    log = read_measured(run_dir)  # no pressures
    _refused(
        r"the log holds no P_a1 for column 'p1'",
        lambda: write_csv(log, tmp_path / "w.csv", parse_columns("P_a1=p1:bar")),
    )
    _refused(
        r"delimiter '\|'", lambda: write_csv(log, tmp_path / "w.csv", ColumnMap(), delimiter="|")
    )
    _refused(
        r"holds the delimiter",
        lambda: write_csv(log, tmp_path / "w.csv", parse_columns("t=a;b"), delimiter=";"),
    )


def _units_of(key: str) -> list[str]:
    q = unit(key, "").quantity
    return list(UNITS[q]) + ([u + "_g" for u in UNITS[q]] if q == "pressure" else [])


@settings(max_examples=25, deadline=None)
@given(
    choice=st.fixed_dictionaries({key: st.sampled_from(_units_of(key)) for key in KEYS}),
    delimiter=st.sampled_from([",", ";", "\t"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_units_round_trip(
    tmp_path_factory: pytest.TempPathFactory, choice: dict[str, str], delimiter: str, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    n = 150
    Ts = float(rng.choice([1e-3, 2e-3, 5e-4]))
    log = MeasuredLog(
        source="random",
        t=np.arange(n, dtype=np.float64) * Ts + float(rng.uniform(0, 10)),
        u_a=rng.uniform(-10, 10, n),
        u_b=rng.uniform(-10, 10, n),
        x=rng.uniform(0.0, 0.3, n),
        F=rng.uniform(-2000, 2000, n),
        P=rng.uniform(1.2e5, 7e5, (n, 4)),
        F_ref=rng.uniform(-2000, 2000, n),
        x_ref=rng.uniform(0.0, 0.3, n),
        Ts=Ts,
    )
    cols = ColumnMap(tuple(Column(k, f"c{i}", u) for i, (k, u) in enumerate(choice.items())))
    f = write_csv(log, tmp_path_factory.mktemp("rt") / "r.csv", cols, delimiter=delimiter)
    back = read_measured(f, cols, with_pressures=True)
    for name in ("t", "u_a", "u_b", "x", "F", "P", "F_ref", "x_ref"):
        # gauge pressures add and subtract p_atm: a few ulp of the absolute pressure
        np.testing.assert_allclose(
            getattr(back, name), getattr(log, name), rtol=1e-12, atol=0.0, err_msg=name
        )
    np.testing.assert_allclose(back.Ts, Ts, rtol=1e-9, atol=0.0)  # (t[-1] - t[0]) / (n - 1)


@pytest.mark.integration
def test_reading_logs_loads_no_simulator_compiler_or_plotting() -> None:
    """The reader stands below the plant: numba, scipy and matplotlib stay unloaded."""
    code = (
        "import sys, pneutrack.measured; "
        "print([m for m in ('numba', 'scipy', 'matplotlib') if m in sys.modules])"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "[]", r.stderr
