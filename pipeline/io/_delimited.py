"""Delimited text of test-machine exports: rows with line numbers, numbers, data columns.

Tolerates what machine software writes: a UTF-8 (or UTF-16) byte-order mark, Windows
code-page text, quoted or unquoted fields, ``,`` ``;`` or tab delimiters, blank lines,
thousands separators (``"1,234.5"``) and decimal commas (``"0,25"``, ``"1.234,5"``). The
decimal mark is a property of the file, found from all its values (`number_format`), never
guessed cell by cell.
"""

from __future__ import annotations

import codecs
import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline._errors import InputError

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

    A missing, unreadable or empty file, or one of comment lines only, is an InputError.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise InputError(f"cannot read the file ({error.strerror})", path) from None
    text = _decode(raw)
    controls = sum(ord(c) < 32 and c not in "\t\r\n" for c in text[:4096])
    if controls > 0.01 * len(text[:4096]):
        raise InputError(
            "not a text file (binary data); expected a delimited text export (CSV)", path
        )
    # Only CR and LF end lines (str.splitlines would also split at U+0085, U+2028, ...).
    lines = re.split(r"\r\n|\r|\n", text)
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
    if not rows:
        raise InputError(
            "the file holds only comment lines (expected column names and data)", path
        )
    return Rows(rows, comments, delimiter, path)


def _decode(raw: bytes) -> str:
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return raw.decode("utf-16")
    # UTF-16 without a byte-order mark: ASCII text with every other byte zero.
    for zeros, encoding in ((raw[1::2], "utf-16-le"), (raw[0::2], "utf-16-be")):
        if len(raw) >= 4 and len(raw) % 2 == 0 and zeros.count(0) == len(zeros):
            return raw.decode(encoding, errors="replace")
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


#: Decimal mark of each declarable number format; the other mark separates thousands.
DECIMALS = {"point": ".", "comma": ","}
_NUMERIC = re.compile(r"[+-]?[\d.,]*\d[\d.,]*([eE][+-]?\d+)?")
_DECLARE = (
    "declare it with the 'decimal' column of the test sheet (point or comma), "
    "or read_test_file(..., decimal='point' or 'comma')"
)


@dataclass(frozen=True)
class NumberFormat:
    """How one file writes its numbers: the decimal mark, and the other mark as thousands
    separator (``"1,234.5"`` with a point; ``"1.234,5"`` with a comma)."""

    decimal: str

    def parse(self, text: str) -> float | None:
        """The number written in ``text`` in this format, or None if it is not one."""
        mark = DECIMALS[self.decimal]
        group = "," if mark == "." else "."
        if group not in text and mark == ".":
            try:
                return float(text)
            except ValueError:
                return None
        pattern = rf"[+-]?(\d{{1,3}}(\{group}\d{{3}})+|\d*)(\{mark}\d*)?([eE][+-]?\d+)?"
        if not (re.fullmatch(pattern, text) and any(c.isdigit() for c in text)):
            return None
        return float(text.replace(group, "").replace(mark, "."))


def looks_numeric(text: str) -> bool:
    """True if ``text`` is a number in some format (digits, marks, exponent; nan, inf)."""
    if _NUMERIC.fullmatch(text):
        return True
    try:
        float(text)
    except ValueError:
        return False
    return True


def _vote(text: str) -> str | None:
    """The decimal mark that ``text`` proves ("point", "comma"), "ambiguous" or None.

    ``"0,5"``, ``"12,25"``, ``"1234,5"`` and ``"1.234,5"`` prove a decimal comma;
    ``"1,234,567"`` proves a thousands comma. A single mark followed by exactly three
    digits after a group of one to three digits (``"1,500"``) could be either.
    """
    commas, points = text.count(","), text.count(".")
    if commas and points:
        return "comma" if text.rfind(",") > text.rfind(".") else "point"
    if not (commas or points):
        return None
    mark, count = (",", commas) if commas else (".", points)
    this, other = ("comma", "point") if mark == "," else ("point", "comma")
    if count > 1:
        return other
    whole, _, fraction = text.lstrip("+-").partition(mark)
    if re.fullmatch(r"\d{3}", fraction) and re.fullmatch(r"[1-9]\d{0,2}", whole):
        return "ambiguous"
    return this


def number_format(
    rows: Rows,
    data: list[tuple[int, list[str]]],
    columns: dict[int, str],
    declared: str | None = None,
) -> NumberFormat:
    """The number format of a file, from every value of its data ``columns`` (index -> name).

    ``declared`` ("point" or "comma") is taken as it is. Otherwise the values decide: a
    value that proves one decimal mark fixes it for the whole file (a file is written by
    one locale); values that prove both, or only values that could be either, are refused.

    Raises
    ------
    pipeline.InputError
        Mixed or ambiguous number formats; the message names the lines and values, and
        how to declare the format.
    """
    if declared is not None:
        return NumberFormat(declared)
    proof: dict[str, tuple[int, str, str]] = {}
    for line, fields in data:
        for i, column in columns.items():
            text = fields[i] if i < len(fields) else ""
            vote = _vote(text) if ("," in text or "." in text) else None
            if vote is not None and vote not in proof:
                proof[vote] = (line, text, column)
        if "point" in proof and "comma" in proof:
            (lp, tp, _), (lc, tc, _) = proof["point"], proof["comma"]
            raise InputError(
                f"mixed number formats: {tp!r} (line {lp}) has a decimal point, {tc!r} "
                f"(line {lc}) a decimal comma; {_DECLARE}",
                rows.path,
            )
    for decimal in ("point", "comma"):
        if decimal in proof:
            return NumberFormat(decimal)
    if "ambiguous" in proof:
        line, text, column = proof["ambiguous"]
        raise InputError(
            f"ambiguous number format: {text!r} (line {line}, column {column!r}) may have "
            f"a decimal mark or a thousands separator, and no value tells which; {_DECLARE}",
            rows.path,
        )
    return NumberFormat("point")


def data_column(
    rows: Rows,
    data: list[tuple[int, list[str]]],
    index: int,
    column: str,
    number: NumberFormat,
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
        value = number.parse(text)
        if value is None:
            problem = f"line {line}: non-numeric value {text!r} in column {column!r}"
            if looks_numeric(text):
                problem += f" (not a number with a decimal {number.decimal}, as in this file)"
            raise InputError(problem, rows.path)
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
