"""Tidy CSV test files: columns ``time_s``, ``displacement_mm``, ``force_N``.

The unit of each column is its name's suffix (``force_kN`` is read in kN); values are in
compax convention, compression positive. Comment lines ``# key: value`` before the
column names are the metadata (the ``# provenance: {...}`` line of
``pipeline.io.write_csv_atomic`` among them).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from pipeline._errors import InputError
from pipeline.io._delimited import Rows, check_increasing, data_column, number_format
from pipeline.io._machine import QUANTITIES, Table, checked_array, emit
from pipeline.io._units import unit_factor

_COLUMN = re.compile(r"(?P<quantity>time|displacement|force)_(?P<unit>\S+)", re.IGNORECASE)
NAMES = ("time_s", "displacement_mm", "force_N")


def tidy_columns(fields: Sequence[str]) -> dict[str, int]:
    """Index of the first ``<quantity>_<unit>`` column of each quantity found."""
    index: dict[str, int] = {}
    for i, field in enumerate(fields):
        match = _COLUMN.fullmatch(field)
        if match:
            index.setdefault(match["quantity"].lower(), i)
    return index


def looks_tidy(rows: Rows) -> bool:
    """True if the first row names at least two quantities the tidy way."""
    return len(tidy_columns(rows.rows[0][1])) >= 2


def read_tidy(rows: Rows, decimal: str | None = None) -> Table:
    """Read a tidy test file (see the module docstring); ``decimal`` as in `read_machine`."""
    line, names = rows.rows[0]
    index = tidy_columns(names)
    for quantity, name in zip(QUANTITIES, NAMES, strict=True):
        if quantity not in index:
            raise InputError(
                f"line {line}: no {quantity} column among {[n for n in names if n]}; "
                f"expected {name} (or {quantity}_<unit>)",
                rows.path,
            )
    data = rows.rows[1:]
    if not data:
        raise InputError(f"no data rows after the column names on line {line}", rows.path)
    number = number_format(rows, data, {i: names[i] for i in index.values()}, decimal)
    values, units, columns = {}, {}, {}
    for quantity, i in index.items():
        column = names[i]
        unit = _COLUMN.fullmatch(column)["unit"]
        factor = unit_factor(quantity, unit, column, rows.path)
        values[quantity] = factor * data_column(rows, data, i, column, number)
        units[quantity], columns[quantity] = unit, column
    check_increasing(values["time"], [n for n, _ in data], columns["time"], rows.path)
    metadata = {}
    for _, text in rows.comments:
        key, _, value = text.partition(":")
        metadata[key.strip()] = value.strip()
    return Table(values, units, columns, metadata, "tidy")


def write_tidy(
    path: str | Path | TextIO, data: Sequence[np.ndarray], metadata: Mapping[str, str] | None
) -> None:
    """Write time (s), displacement (mm), force (N) with 10 significant digits."""
    columns = [checked_array(values, q) for q, values in zip(QUANTITIES, data, strict=True)]
    if len({c.shape for c in columns}) != 1:
        raise ValueError("time, displacement and force must have one length")
    lines = []
    for key, value in (metadata or {}).items():
        if ":" in key or "\n" in f"{key}{value}":
            raise ValueError(f"metadata {key!r}: keys hold no ':' and entries no line break")
        lines.append(f"# {key}: {value}")
    lines.append(",".join(NAMES))
    lines.extend(",".join(format(v, ".10g") for v in row) for row in zip(*columns, strict=True))
    emit(path, "\n".join(lines) + "\n")
