"""Run-directory I/O: atomic writes, the CSV log round trip, truncated logs."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np

from pneutrack._types import CHANNELS
from pneutrack.results import SimResult, atomic_write_text, read_log_csv, write_log_csv


def test_atomic_write_replaces_whole_file_with_normal_permissions(tmp_path: Path) -> None:
    f = tmp_path / "a" / "x.txt"
    atomic_write_text(f, "one")
    atomic_write_text(f, "two")
    assert f.read_text() == "two"
    assert [p.name for p in f.parent.iterdir()] == ["x.txt"]  # no temporary left behind
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask


def test_log_round_trip_is_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    data = rng.standard_normal((50, len(CHANNELS))) * 1e5
    write_log_csv(tmp_path / "log.csv", SimResult(data))
    back = read_log_csv(tmp_path / "log.csv")
    assert back.channels == CHANNELS
    np.testing.assert_array_equal(back.data, data)  # %.17g round-trips float64


def test_truncated_last_line_is_dropped(tmp_path: Path) -> None:
    data = np.arange(10 * len(CHANNELS), dtype=float).reshape(10, -1)
    write_log_csv(tmp_path / "log.csv", SimResult(data))
    text = (tmp_path / "log.csv").read_text()
    (tmp_path / "log.csv").write_text(text[: len(text) - 7])  # crash in the middle of a row
    back = read_log_csv(tmp_path / "log.csv")
    np.testing.assert_array_equal(back.data, data[:9])
    (tmp_path / "log.csv").write_text(text[:-2])  # every field there, the last one cut short
    np.testing.assert_array_equal(read_log_csv(tmp_path / "log.csv").data, data[:9])
