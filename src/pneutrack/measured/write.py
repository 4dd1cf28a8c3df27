"""Writing a measured log as a CSV file of given column names and units."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from pneutrack._types import Array
from pneutrack.errors import ParameterError
from pneutrack.measured.columns import KEYS, PRESSURES, ColumnMap
from pneutrack.measured.log import MeasuredLog
from pneutrack.measured.read import P_ATM
from pneutrack.results import atomic_write_text

__all__ = ["write_csv"]

_FIELD = {"x_meas": "x", "F_meas": "F"}


def _values(log: MeasuredLog, key: str) -> Array | None:
    if key in PRESSURES:
        return None if log.P is None else log.P[:, PRESSURES.index(key)]
    v: Array | None = getattr(log, _FIELD.get(key, key))
    return v


def write_csv(
    log: MeasuredLog,
    path: str | Path,
    columns: ColumnMap,
    *,
    delimiter: str = ",",
    p_atm: float = P_ATM,
) -> Path:
    """Write ``log`` as a CSV file in the names and units of ``columns`` (atomically).

    The inverse of :func:`~pneutrack.measured.read_measured`: reading the file back with
    the same ``columns`` gives the log's arrays to the round-off of the unit conversions.
    Every quantity the log holds is written: first the columns given in ``columns`` in
    their order, then the others in the order of :data:`~pneutrack.measured.KEYS` under
    their own names, SI. Numbers are written with 17 significant digits.

    Parameters
    ----------
    log : MeasuredLog
    path : str or Path
        The file to write (replaced whole, never half-written).
    columns : ColumnMap
        Names and units; ``ColumnMap()`` writes a pneutrack log's names, SI.
    delimiter : {',', ';', '\\t'}
    p_atm : float
        Atmospheric pressure [Pa] subtracted for gauge pressure units.

    Returns
    -------
    Path

    Raises
    ------
    ParameterError
        ``columns`` gives a quantity the log does not hold, a column name holds the
        delimiter or a double quote, or the delimiter is not one of the three.
    """
    if delimiter not in (",", ";", "\t"):
        raise ParameterError(f"delimiter {delimiter!r}: allowed ',', ';', tab")
    order = [c.key for c in columns.columns] + [k for k in KEYS if not columns.given(k)]
    names: list[str] = []
    data: list[Array] = []
    for key in order:
        v = _values(log, key)
        col = columns[key]
        if v is None:
            if columns.given(key):
                raise ParameterError(f"write_csv: the log holds no {key} for column {col.name!r}")
            continue
        if delimiter in col.name or '"' in col.name:
            raise ParameterError(
                f"write_csv: column name {col.name!r} holds the delimiter or a double quote"
            )
        names.append(col.name)
        data.append(col.si.from_si(v, p_atm))
    buf = io.StringIO()
    np.savetxt(
        buf,
        np.column_stack(data),
        delimiter=delimiter,
        fmt="%.17g",
        header=delimiter.join(names),
        comments="",
    )
    return atomic_write_text(path, buf.getvalue())
