"""MTS TestSuite and Instron Bluehill CSV exports: the layout both machines write.

An export is a block of metadata rows (``"Key","Value"`` pairs, or a one-cell title such
as ``"Results Table 1"`` followed by the rows of that table), one row of column names,
the units (a units row such as ``"sec","mm","kN"`` or ``"(s)","(mm)","(N)"``, or the unit
in each name, ``"Load (N)"``) and the data rows. MTS writes bare units in a units row;
Bluehill puts them in parentheses, in the names or in a units row. Both export the
machine's sign convention, tension positive.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from pipeline._errors import InputError
from pipeline.io._delimited import (
    Rows,
    check_increasing,
    data_column,
    looks_numeric,
    number_format,
)
from pipeline.io._provenance import atomic_path
from pipeline.io._units import unit_factor

QUANTITIES = ("time", "displacement", "force")

#: Column names (case-insensitive, unit annotation removed) in order of preference.
ALIASES = {
    "time": ("time", "running time", "elapsed time", "test time", "total time"),
    "displacement": (
        "crosshead",
        "crosshead displacement",
        "axial displacement",
        "displacement",
        "extension",
    ),
    "force": ("force", "axial force", "load", "axial load"),
}

_NAME_UNIT = re.compile(r"(?P<base>.*?)\s*[(\[]\s*(?P<unit>[^)\]]*?)\s*[)\]]\s*")

Metadata = dict[str, str | list[list[str]]]

KNOWN_FORMATS = (
    'MTS TestSuite CSV ("Time","Crosshead","Force" and a units row "sec","mm","kN"), '
    'Instron Bluehill CSV ("Time (s)","Extension (mm)","Load (N)") and tidy CSV '
    "(time_s, displacement_mm, force_N)"
)


@dataclass(frozen=True)
class Table:
    """The three data columns of a test file, converted to s, mm and N.

    ``values`` keep the file's sign convention; ``units`` and ``columns`` are the unit
    and the column name of each quantity as found in the file; ``style`` is the export
    layout found ("mts": bare units row, "bluehill": parenthesised units).
    """

    values: dict[str, np.ndarray]
    units: dict[str, str]
    columns: dict[str, str]
    metadata: Metadata
    style: str


def split_name(name: str) -> tuple[str, str | None]:
    """``"Load (kN)"`` -> ``("load", "kN")``; the base is lower-case with single spaces."""
    match = _NAME_UNIT.fullmatch(name)
    base, unit = (match["base"], match["unit"]) if match else (name, None)
    return " ".join(base.lower().split()), unit


def _locate(fields: Sequence[str], columns: Mapping[str, str] | None = None) -> dict[str, int]:
    """Index of each quantity's column: the sheet's name for it, else the first alias."""
    bases = [split_name(field)[0].casefold() for field in fields]
    names = [" ".join(field.split()).casefold() for field in fields]
    found = {}
    for quantity, aliases in ALIASES.items():
        declared = (columns or {}).get(quantity)
        wanted = [" ".join(declared.split()).casefold()] if declared else aliases
        for alias in wanted:
            hits = [i for i in range(len(fields)) if alias in (names[i], bases[i])]
            if hits:
                found[quantity] = hits[0]
                break
    return found


def find_header(rows: Rows, columns: Mapping[str, str] | None = None) -> int | None:
    """Index in ``rows.rows`` of the column-name row: the first naming two quantities."""
    for k, (_, fields) in enumerate(rows.rows):
        if len(_locate(fields, columns)) >= 2:
            return k
    return None


def unrecognised(rows: Rows) -> InputError:
    """The error for a file in no known format, showing the header line looked at.

    That line is the one above the first row of numbers, or above a units row there (the
    first line if there is no row of numbers).
    """
    line, fields = rows.rows[0]
    for k in range(1, len(rows.rows)):
        filled = [cell for cell in rows.rows[k][1] if cell]
        if len(filled) >= 2 and all(looks_numeric(cell) for cell in filled):
            header = k - 1
            if header > 0 and all(_is_unit(cell) for cell in rows.rows[header][1] if cell):
                header -= 1
            line, fields = rows.rows[header]
            break
    shown = rows.delimiter.join(fields)
    shown = shown if len(shown) <= 120 else shown[:117] + "..."
    return InputError(
        f"unrecognised format: header line {line} {shown!r} names no time, displacement and "
        f"force columns; known formats: {KNOWN_FORMATS}; for other column names set "
        "time_column, displacement_column and force_column in the test sheet",
        rows.path,
    )


def _is_unit(cell: str) -> bool:
    for quantity in QUANTITIES:
        try:
            unit_factor(quantity, cell, "")
        except InputError:
            continue
        return True
    return False


def check_supported(rows: Rows) -> None:
    """Refuse exports that compax recognises but does not read (MTS 793)."""
    first = rows.delimiter.join(rows.rows[0][1]).lstrip()
    if first.startswith("MTS793"):
        raise InputError(
            f"line {rows.rows[0][0]}: an MTS 793 export (signature {first[:12]!r}...), which "
            "compax does not read (its data come in several blocks); export the test as an "
            "MTS TestSuite CSV, or convert it to a tidy CSV (time_s, displacement_mm, force_N)",
            rows.path,
        )


def read_machine(
    rows: Rows,
    decimal: str | None = None,
    columns: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
) -> Table:
    """Read the metadata, column names, units and data of an MTS or Bluehill export.

    ``decimal`` declares the number format ("point" or "comma"; None: found from the
    values). ``columns`` and ``units`` map a quantity to the column name and unit that the
    test sheet declares for it; a declared unit is used when the file has none and must
    agree with the file's otherwise.
    """
    k = find_header(rows, columns)
    if k is None:
        raise unrecognised(rows)
    line, names = rows.rows[k]
    index = _locate(names, columns)
    for quantity in QUANTITIES:
        if quantity not in index:
            found = [n for n in names if n]
            if columns and columns.get(quantity):
                problem = (
                    f"no column {columns[quantity]!r} ({quantity}_column of the test sheet) "
                    f"among {found}"
                )
            else:
                problem = (
                    f"no {quantity} column among {found}; expected one of "
                    f"{[a.title() for a in ALIASES[quantity]]} (or set {quantity}_column in "
                    "the test sheet)"
                )
            raise InputError(f"line {line}: {problem}", rows.path)
    after = rows.rows[k + 1 :]
    unit_cells = None
    if after and not any(looks_numeric(_cell(after[0][1], i)) for i in index.values()):
        unit_cells = after[0][1]
        after = after[1:]
    if not after:
        raise InputError(f"no data rows after the column names on line {line}", rows.path)

    number = number_format(rows, after, {i: names[i] for i in index.values()}, decimal)
    values, found_units, found_columns, parenthesised = {}, {}, {}, False
    for quantity, i in index.items():
        column = names[i]
        named = split_name(column)[1]
        cell = _cell(unit_cells, i)
        unit = cell.strip("()[] ") or named
        declared = (units or {}).get(quantity)
        if named is not None and cell and unit != named:
            raise InputError(
                f"column {column!r} names unit {named!r} but the units row says {cell!r}",
                rows.path,
            )
        if unit is None and declared is None:
            raise InputError(
                f"line {line}: no unit for column {column!r} (expected a units row such as "
                '"sec","mm","N", the unit in the name such as "Time (s)", or '
                f"{quantity}_unit in the test sheet)",
                rows.path,
            )
        if (
            unit is not None
            and declared is not None
            and unit_factor(quantity, unit, column, rows.path)
            != unit_factor(quantity, declared, f"{quantity}_unit", rows.path)
        ):
            raise InputError(
                f"column {column!r} is in {unit!r} but the test sheet declares "
                f"{quantity}_unit {declared!r}",
                rows.path,
            )
        unit = unit or declared
        parenthesised |= named is not None or cell.startswith(("(", "["))
        factor = unit_factor(quantity, unit, column, rows.path)
        values[quantity] = factor * data_column(rows, after, i, column, number)
        found_units[quantity], found_columns[quantity] = unit, column
    check_increasing(values["time"], [n for n, _ in after], found_columns["time"], rows.path)
    style = "bluehill" if parenthesised else "mts"
    return Table(values, found_units, found_columns, parse_metadata(rows.rows[:k]), style)


def _cell(fields: Sequence[str] | None, i: int) -> str:
    return fields[i] if fields is not None and i < len(fields) else ""


def parse_metadata(rows: Sequence[tuple[int, list[str]]]) -> Metadata:
    """Metadata block: ``key: value`` pairs, and one-cell titles owning the rows after them.

    A row of a single field is a title (``"Results Table 1"``); the rows after it are kept
    as lists of cells (trailing empty cells dropped) under that title. Any other row is a
    pair: the key loses a trailing colon, a value of several cells is joined with spaces
    (``"Diameter","25.4","mm"`` -> ``"25.4 mm"``).
    """
    metadata: Metadata = {}
    table = None
    for _, fields in rows:
        if len(fields) == 1:
            table = metadata[fields[0].rstrip(": ")] = []
            continue
        cells = list(fields)
        while cells and not cells[-1]:
            cells.pop()
        if table is not None:
            table.append(cells)
        else:
            metadata[cells[0].rstrip(": ")] = " ".join(cell for cell in cells[1:] if cell)
    return metadata


def write_machine(
    path: str | Path | TextIO,
    data: Sequence[np.ndarray],
    *,
    names: Sequence[str],
    units: Sequence[str],
    metadata: Mapping[str, str | Sequence[Sequence[str]]] | None,
    sign: float,
    delimiter: str,
    style: str,
) -> None:
    """Write an export of ``style`` "mts", "bluehill" (units row) or "bluehill-inline".

    ``data`` are time (s), displacement (mm) and force (N) in compax convention; they are
    written in ``units`` and multiplied by ``sign`` (-1 for the machine convention), with
    10 significant digits.
    """
    for quantity, name in zip(QUANTITIES, names, strict=True):
        if split_name(name)[0] not in ALIASES[quantity]:
            raise ValueError(f"{name!r} is not a {quantity} column name: use one of {ALIASES}")
    scales = (1.0, sign, sign)
    columns = [
        scale * checked_array(values, quantity) / unit_factor(quantity, unit, quantity)
        for quantity, values, unit, scale in zip(QUANTITIES, data, units, scales, strict=True)
    ]
    if len({c.shape for c in columns}) != 1:
        raise ValueError("time, displacement and force must have one length")

    # Pairs first: a row after a titled table would be read as a row of that table.
    metadata = dict(metadata or {})
    pairs = {key: value for key, value in metadata.items() if isinstance(value, str)}
    lines = [[_quote(key), _quote(value)] for key, value in pairs.items()]
    for key, rows in metadata.items():
        if key not in pairs:
            lines.append([_quote(key)])
            lines.extend([_quote(cell) for cell in row] for row in rows)
    if style == "bluehill-inline":
        lines.append([_quote(f"{name} ({unit})") for name, unit in zip(names, units, strict=True)])
    else:
        lines.append([_quote(name) for name in names])
        wrap = "({})" if style == "bluehill" else "{}"
        lines.append([_quote(wrap.format(unit)) for unit in units])
    number = _quote if style.startswith("bluehill") else str  # Bluehill quotes numbers too
    lines.extend([number(format(v, ".10g")) for v in row] for row in zip(*columns, strict=True))
    emit(path, "".join(delimiter.join(cells) + "\r\n" for cells in lines))


def emit(path: str | Path | TextIO, text: str) -> None:
    """Write ``text`` to a writable text stream, or atomically to a UTF-8 file."""
    if hasattr(path, "write"):
        path.write(text)
        return
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")


def checked_array(values, quantity: str) -> np.ndarray:
    """``values`` as a finite 1-D float64 array (writers refuse what readers would refuse)."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1 or not np.all(np.isfinite(array)):
        raise ValueError(f"{quantity} must be a 1-D array of finite numbers")
    return array


def _quote(text: str) -> str:
    return '"' + str(text).replace('"', '""') + '"'
