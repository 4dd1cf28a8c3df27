"""Measured data of a rig, whoever wrote it: the input of identification.

Identification may use only what a lab measures: time, the valve commands, the measured
position and force and, where present, the four chamber pressures (and the references,
for overlays). This package reads them into a :class:`MeasuredLog` from

* a pneutrack run directory (its ``log.csv``: the columns ``t``, ``u_a``, ``u_b``,
  ``x_meas``, ``F_meas``, optionally ``P_a1`` ... ``P_b2``, ``F_ref``, ``x_ref``; never the
  true states ``F`` and ``x``), or
* a CSV file from other software, whose names and units a :class:`ColumnMap` gives
  (:func:`parse_columns` reads the ``--columns`` syntax),

refuses, in one line naming the file, the column and the row, what no fit should be run
on (:mod:`pneutrack.measured.checks`), and writes a log back as CSV in any naming
(:func:`write_csv`). Modules: ``columns`` (keys, units, the column map), ``log`` (the
data object), ``read``, ``checks``, ``write``. User documentation:
``docs/measured-data.md``.
"""

from __future__ import annotations

from pneutrack.measured.columns import (
    KEYS,
    PRESSURES,
    REFERENCES,
    REQUIRED,
    SI_UNIT,
    UNITS,
    Column,
    ColumnMap,
    Unit,
    parse_columns,
    unit,
)
from pneutrack.measured.log import MeasuredLog
from pneutrack.measured.read import P_ATM, read_measured
from pneutrack.measured.write import write_csv

__all__ = [
    "MeasuredLog",
    "ColumnMap",
    "Column",
    "Unit",
    "parse_columns",
    "unit",
    "read_measured",
    "write_csv",
    "KEYS",
    "REQUIRED",
    "PRESSURES",
    "REFERENCES",
    "SI_UNIT",
    "UNITS",
    "P_ATM",
]
