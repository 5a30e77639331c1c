"""Mechanical test files: MTS TestSuite, Instron Bluehill and tidy CSV, to nominal stress.

The tests of thesis Ch. 4.2 ran on an MTS Criterion C43 frame with a 500 N load cell at a
nominal strain rate of 0.001 /s. Every reader returns a `RawTest` in compax units and
sign convention (s, mm, N; compression positive); `to_nominal` turns it into nominal
strain and stress with the specimen's initial height and diameter (Tables 4.2-4.4).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from pipeline._errors import InputError
from pipeline.io._delimited import DECIMALS, read_rows
from pipeline.io._machine import (
    QUANTITIES,
    Table,
    check_supported,
    find_header,
    read_machine,
    unrecognised,
    write_machine,
)
from pipeline.io._tidy import looks_tidy, read_tidy, write_tidy

FORMATS = ("mts", "bluehill", "tidy")
SIGNS = ("tension_positive", "compression_positive")
_DEFAULT_SIGN = {"mts": "tension_positive", "bluehill": "tension_positive", "tidy": None}


@dataclass(frozen=True, eq=False)
class RawTest:
    """One mechanical test as read from its file, in compax units and sign convention.

    Attributes
    ----------
    time_s : (n,) float64 ndarray
        Time, s, strictly increasing.
    displacement_mm : (n,) float64 ndarray
        Crosshead displacement, mm, compression positive.
    force_N : (n,) float64 ndarray
        Force, N, compression positive.
    format : str
        "mts", "bluehill" or "tidy".
    path : Path
        The file read.
    metadata : dict
        The header or parameter block: ``key -> value`` strings, and for titled blocks
        such as ``"Results Table 1"`` a list of rows (lists of cells).
    units : dict
        The unit of each quantity as written in the file (``{"force": "kN", ...}``).
    columns : dict
        The column name of each quantity as written in the file.
    """

    time_s: np.ndarray
    displacement_mm: np.ndarray
    force_N: np.ndarray
    format: str
    path: Path
    metadata: dict = field(default_factory=dict)
    units: dict = field(default_factory=dict)
    columns: dict = field(default_factory=dict)


def read_test_file(
    path: str | Path,
    format: str = "auto",
    sign: str | None = None,
    decimal: str | None = None,
    columns: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
) -> RawTest:
    """Read an MTS TestSuite, Instron Bluehill or tidy CSV test file.

    Parameters
    ----------
    path : str or Path
        The test file.
    format : {"auto", "mts", "bluehill", "tidy"}
        "auto" recognises the format: a first row of ``time_s``-style names is tidy; a
        row of machine column names followed by bare units (``"sec","mm","kN"``) is MTS;
        units in parentheses (``"(s)"`` or ``"Load (N)"``) are Bluehill.
    sign : {None, "tension_positive", "compression_positive"}
        Sign convention of the file. None takes the format's own: tension positive for
        MTS and Bluehill exports (compression gives negative displacement and force),
        compression positive for tidy files. Tension-positive values are negated.
    decimal : {None, "point", "comma"}
        Decimal mark of the numbers (the other mark separates thousands). None finds it
        from all the values of the file and refuses a file whose values do not tell.
    columns : mapping of {"time", "displacement", "force"} to str, optional
        Column name of a quantity in an MTS or Bluehill-style export, for names that are
        not among the built-in ones (``{"force": "Kraft"}``); matched without regard to
        case, with or without the unit in the name.
    units : mapping of {"time", "displacement", "force"} to str, optional
        Unit of a quantity whose column carries none (a declared unit that disagrees with
        the file's is an error).

    Returns
    -------
    RawTest
        Time in s, displacement in mm and force in N, converted from the units written in
        the file (s/sec/ms/min, mm/in/m, N/kN/lbf, ...).

    Raises
    ------
    pipeline.InputError
        Empty file, unrecognised or unsupported (MTS 793) format, missing column, no data
        rows, missing, non-numeric, NaN or infinite value, mixed or ambiguous number
        format, time that repeats or decreases, or an unknown unit; the message names the
        file, the line and the column.
    """
    if format not in ("auto", *FORMATS):
        raise InputError(f"format must be 'auto' or one of {FORMATS}, got {format!r}", path)
    if sign is not None and sign not in SIGNS:
        raise InputError(f"sign must be None or one of {SIGNS}, got {sign!r}", path)
    if decimal is not None and decimal not in DECIMALS:
        raise InputError(
            f"decimal must be None or one of {sorted(DECIMALS)}, got {decimal!r}", path
        )
    for name, mapping in (("columns", columns), ("units", units)):
        unknown = sorted(set(mapping or {}) - set(QUANTITIES))
        if unknown:
            raise InputError(f"{name}: unknown quantities {unknown}; expected {QUANTITIES}", path)
    rows = read_rows(path)
    check_supported(rows)
    if format == "auto":
        if not columns and looks_tidy(rows):
            format = "tidy"
        elif find_header(rows, columns) is None:
            raise unrecognised(rows)
    table: Table = (
        read_tidy(rows, decimal)
        if format == "tidy"
        else read_machine(rows, decimal, columns, units)
    )
    if format == "auto":
        format = table.style
    flip = (sign or _DEFAULT_SIGN[format]) == "tension_positive"
    factor = -1.0 if flip else 1.0
    return RawTest(
        time_s=table.values["time"],
        displacement_mm=factor * table.values["displacement"],
        force_N=factor * table.values["force"],
        format=format,
        path=Path(path),
        metadata=table.metadata,
        units=table.units,
        columns=table.columns,
    )


def to_nominal(raw: RawTest, height_mm: float, diameter_mm: float) -> pd.DataFrame:
    r"""Nominal strain and stress of a test (compression positive).

    Parameters
    ----------
    raw : RawTest
        The test as read by `read_test_file`.
    height_mm, diameter_mm : float
        Initial specimen height :math:`h_0` and diameter :math:`D_0`, mm (thesis
        Tables 4.2-4.4).

    Returns
    -------
    pandas.DataFrame
        Columns ``time_s``, ``displacement_mm`` (the compressive crosshead displacement
        :math:`u` from the first sample), ``force_N``, ``strain_1`` and ``stress_MPa``.

    Notes
    -----
    With :math:`d` the crosshead displacement and :math:`F` the force, both compression
    positive (DESIGN data contract; the nominal stress :math:`T^\mathrm{exp}` of the
    calibration objective, Ch. 5.4):

    .. math:: u = d - d_1, \qquad \varepsilon = \frac{u}{h_0} = \frac{h_0 - h}{h_0},
              \qquad \sigma = \frac{F}{A_0}, \quad A_0 = \frac{\pi D_0^2}{4}

    N/mm² is MPa. The force is not tared: the load cell is zeroed before a test.
    """
    for name, value in (("height_mm", height_mm), ("diameter_mm", diameter_mm)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a positive number of mm, got {value!r}", raw.path)
    h0, D0 = float(height_mm), float(diameter_mm)
    u = raw.displacement_mm - raw.displacement_mm[0]
    F = raw.force_N
    A0 = np.pi * D0**2 / 4.0
    return pd.DataFrame(
        {
            "time_s": raw.time_s,
            "displacement_mm": u,
            "force_N": F,
            "strain_1": u / h0,
            "stress_MPa": F / A0,
        }
    )


def read_nominal(
    path: str | Path, height_mm: float, diameter_mm: float, **reader_options
) -> pd.DataFrame:
    """`read_test_file` (with ``reader_options``) followed by `to_nominal`."""
    return to_nominal(read_test_file(path, **reader_options), height_mm, diameter_mm)


def write_mts_csv(
    path: str | Path | TextIO,
    time_s: ArrayLike,
    displacement_mm: ArrayLike,
    force_N: ArrayLike,
    *,
    metadata: Mapping[str, str | Sequence[Sequence[str]]] | None = None,
    force_unit: str = "kN",
    displacement_unit: str = "mm",
    time_unit: str = "sec",
    names: Sequence[str] = ("Time", "Crosshead", "Force"),
    sign: str = "tension_positive",
    delimiter: str = ",",
) -> None:
    """Write an MTS TestSuite CSV export, atomically (or to a writable text stream).

    A ``"Key","Value"`` header block from ``metadata`` (a value that is a list of rows is
    written as a titled block), the quoted column ``names``, a units row
    (``"sec","mm","kN"``) and the data with 10 significant digits. Inputs are in compax
    convention (s, mm, N, compression positive); with ``sign="tension_positive"`` the
    machine's convention is written, compression negative.
    """
    write_machine(
        path,
        (time_s, displacement_mm, force_N),
        names=names,
        units=(time_unit, displacement_unit, force_unit),
        metadata=metadata,
        sign=_sign_factor(sign),
        delimiter=delimiter,
        style="mts",
    )


def write_bluehill_csv(
    path: str | Path | TextIO,
    time_s: ArrayLike,
    displacement_mm: ArrayLike,
    force_N: ArrayLike,
    *,
    metadata: Mapping[str, str | Sequence[Sequence[str]]] | None = None,
    force_unit: str = "N",
    displacement_unit: str = "mm",
    time_unit: str = "s",
    header_style: str = "inline",
    names: Sequence[str] = ("Time", "Extension", "Load"),
    sign: str = "tension_positive",
    delimiter: str = ",",
) -> None:
    """Write an Instron Bluehill CSV export, atomically (or to a writable text stream).

    The parameter block from ``metadata`` (``"Sample Name","..."``; a list of rows is
    written as a titled block such as ``"Results Table 1"``), then the column names with
    units either in the names (``header_style="inline"``: ``"Time (s)","Load (N)"``) or
    in a units row (``header_style="units_row"``: ``"Time","Load"`` then
    ``"(s)","(N)"``), then the quoted data with 10 significant digits. Inputs are in
    compax convention; ``sign`` as in `write_mts_csv`.
    """
    styles = {"inline": "bluehill-inline", "units_row": "bluehill"}
    if header_style not in styles:
        raise ValueError(f"header_style must be one of {list(styles)}, got {header_style!r}")
    write_machine(
        path,
        (time_s, displacement_mm, force_N),
        names=names,
        units=(time_unit, displacement_unit, force_unit),
        metadata=metadata,
        sign=_sign_factor(sign),
        delimiter=delimiter,
        style=styles[header_style],
    )


def write_tidy_csv(
    path: str | Path | TextIO,
    time_s: ArrayLike,
    displacement_mm: ArrayLike,
    force_N: ArrayLike,
    *,
    metadata: Mapping[str, str] | None = None,
) -> None:
    """Write a tidy CSV (``time_s,displacement_mm,force_N``, compax convention), atomically.

    ``path`` may also be a writable text stream.

    ``metadata`` entries become ``# key: value`` comment lines before the column names.
    """
    write_tidy(path, (time_s, displacement_mm, force_N), metadata)


def _sign_factor(sign: str) -> float:
    if sign not in SIGNS:
        raise ValueError(f"sign must be one of {SIGNS}, got {sign!r}")
    return -1.0 if sign == "tension_positive" else 1.0


__all__ = [
    "FORMATS",
    "SIGNS",
    "RawTest",
    "read_nominal",
    "read_test_file",
    "to_nominal",
    "write_bluehill_csv",
    "write_mts_csv",
    "write_tidy_csv",
]
