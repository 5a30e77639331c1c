"""Reading the files a command is given: every failure becomes one InputError.

An unreadable, undecodable or malformed file (missing, a folder, no permission, UTF-16
where UTF-8 was expected, not JSON, not netCDF, ...) is bad input like any other: the
error names the file and gives the cause in one line.
"""

from __future__ import annotations

import codecs
import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline._errors import InputError


def cause(error: BaseException) -> str:
    """The one-line cause of an exception (the OS reason, or the first line of its text)."""
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    text = str(error).strip().splitlines()
    line = text[0] if text else type(error).__name__
    return line if len(line) <= 200 else line[:197] + "..."


@contextmanager
def reading(path: str | Path, what: str) -> Iterator[None]:
    """Turn an OS, decoding or format error while reading ``path`` into an InputError.

    ``what`` says what the file should be ("a test summary", "a reduced curve").
    """
    try:
        yield
    except InputError:
        raise
    except (OSError, UnicodeError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"cannot read {what}: {cause(error)}", path) from None


def read_text(path: str | Path) -> str:
    """Text of a file: UTF-8 (with or without byte-order mark) or UTF-16 with its mark
    (what Excel writes as "Unicode text")."""
    raw = Path(path).read_bytes()
    if raw.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return raw.decode("utf-16")
    return raw.decode("utf-8-sig")


def read_json(path: str | Path, what: str) -> Any:
    """A JSON file; an InputError naming the file if it cannot be read or parsed."""
    with reading(path, what):
        return json.loads(read_text(path))


def read_csv(path: str | Path, what: str) -> pd.DataFrame:
    """A CSV table written by compax (``#`` comment lines are its provenance)."""
    with reading(path, what):
        return pd.read_csv(path, comment="#")


def read_netcdf(path: str | Path, what: str):
    """A netCDF file, loaded into memory (the file is closed on return)."""
    import xarray as xr

    with reading(path, what), xr.open_dataset(path, engine="netcdf4") as data:
        return data.load()
