"""Delimited text of test-machine exports: rows with line numbers, numbers, data columns.

Tolerates what machine software writes: a UTF-8 (or UTF-16) byte-order mark, Windows
code-page text, quoted or unquoted fields, ``,`` ``;`` or tab delimiters, blank lines,
thousands separators (``"1,234.5"``) and, with ``;`` or tab delimiters, decimal commas.
"""

from __future__ import annotations

import codecs
import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline._errors import InputError

_THOUSANDS = re.compile(r"[+-]?\d{1,3}(,\d{3})+(\.\d*)?([eE][+-]?\d+)?")
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+([eE][+-]?\d+)?")
_SNIFF_LINES = 20


@dataclass(frozen=True)
class Rows:
    """Non-blank rows of a delimited file.

    Attributes
    ----------
    rows : list of (int, list of str)
        1-based line number and stripped fields of every non-blank, non-comment line.
    comments : list of (int, str)
        Line number and text (without the leading ``#``) of every comment line.
    delimiter : str
        The field delimiter found.
    path : Path
        The file read.
    """

    rows: list[tuple[int, list[str]]]
    comments: list[tuple[int, str]]
    delimiter: str
    path: Path


def read_rows(path: str | Path) -> Rows:
    """Read a delimited text file into non-blank rows.

    A missing, unreadable or empty file is an InputError.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise InputError(f"cannot read the file ({error.strerror})", path) from None
    # Only CR and LF end lines (str.splitlines would also split at U+0085, U+2028, ...).
    lines = re.split(r"\r\n|\r|\n", _decode(raw))
    content = [line for line in lines if line.strip()]
    if not content:
        raise InputError("the file is empty", path)
    comments = [
        (number, line.strip()[1:].strip())
        for number, line in enumerate(lines, 1)
        if line.lstrip().startswith("#")
    ]
    delimiter = _sniff([line for line in content if not line.lstrip().startswith("#")])
    rows = []
    reader = csv.reader(lines, delimiter=delimiter, skipinitialspace=True)
    try:
        for fields in reader:
            fields = [field.strip() for field in fields]
            if any(fields) and not lines[reader.line_num - 1].lstrip().startswith("#"):
                rows.append((reader.line_num, fields))
    except csv.Error as error:
        problem = f"line {reader.line_num + 1}: not delimited text ({error})"
        raise InputError(problem, path) from None
    return Rows(rows, comments, delimiter, path)


def _decode(raw: bytes) -> str:
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return raw.decode("utf-16")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:  # machine PCs often export in the Windows code page
        return raw.decode("cp1252", errors="replace")


def _sniff(lines: list[str]) -> str:
    # The lines at the end (data rows) decide: metadata values may hold any character.
    # On a tie ";" beats ",", since decimal-comma locales separate fields with ";".
    tail = lines[-_SNIFF_LINES:]
    counts = {d: sum(d in line for line in tail) for d in ("\t", ";", ",")}
    return max(counts, key=counts.get)


def parse_number(text: str, delimiter: str) -> float | None:
    """The number written in ``text``, or None if it is not a number.

    ``"1,234.5"`` (thousands separators) is 1234.5; ``"0,25"`` is 0.25 when the delimiter
    is not a comma (decimal-comma locales export with ``;`` or tab).
    """
    try:
        return float(text)
    except ValueError:
        pass
    if delimiter != "," and _DECIMAL_COMMA.fullmatch(text):
        return float(text.replace(",", "."))
    if _THOUSANDS.fullmatch(text):
        return float(text.replace(",", ""))
    return None


def data_column(
    rows: Rows, data: list[tuple[int, list[str]]], index: int, column: str
) -> np.ndarray:
    """Column ``index`` of the data rows as float64; every value must be a finite number.

    Raises
    ------
    pipeline.InputError
        Naming the line and the column of the first missing, non-numeric, NaN or
        infinite value.
    """
    values = np.empty(len(data))
    for k, (line, fields) in enumerate(data):
        text = fields[index] if index < len(fields) else ""
        if not text:
            raise InputError(f"line {line}: no value in column {column!r}", rows.path)
        value = parse_number(text, rows.delimiter)
        if value is None:
            raise InputError(
                f"line {line}: non-numeric value {text!r} in column {column!r}", rows.path
            )
        if not np.isfinite(value):
            raise InputError(
                f"line {line}: {text!r} in column {column!r} (expected a finite number)",
                rows.path,
            )
        values[k] = value
    return values


def check_increasing(time: np.ndarray, lines: list[int], column: str, path: str | Path) -> None:
    """Require strictly increasing ``time`` (s); name the first line where it fails.

    ``lines`` are the file's line numbers of the samples.
    """
    steps = np.diff(time)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = bad[0] + 1
        how = "repeats" if steps[k - 1] == 0.0 else "decreases"
        raise InputError(
            f"line {lines[k]}: time {how} in column {column!r} ({time[k]:g} s after "
            f"{time[k - 1]:g} s); expected strictly increasing time",
            path,
        )
