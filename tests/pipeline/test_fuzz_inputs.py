"""Fuzzing the readers of user files: an InputError naming the file, or a correct parse.

Random bytes, truncations, re-encodings and re-delimitings of real-looking MTS, Bluehill
and tidy exports and of the test sheet. Whatever the bytes, the reader either returns a
test that satisfies its contract or raises :class:`pipeline.InputError` with the path; any
other exception (or warning: they are errors here) is a bug.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.config import read_sheet
from pipeline.io.mechanical import read_test_file

REPO = Path(__file__).resolve().parents[2]
SAMPLES = REPO / "tests" / "data" / "mechanical"
FILES = {
    "mts": SAMPLES / "mts_kN_mm.csv",
    "bluehill": SAMPLES / "bluehill_inline_N_mm.csv",
    "tidy": SAMPLES / "tidy.csv",
}
ENCODINGS = [
    "utf-8",
    "utf-8-sig",
    "utf-16",
    "utf-16-le",
    "utf-16-be",
    "utf-32",
    "cp1252",
    "latin-1",
]
FUZZ = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _head(path: Path, lines: int = 40) -> bytes:
    """The first lines of a sample (enough data rows, fast to parse many times)."""
    return b"\r\n".join(path.read_bytes().splitlines()[:lines]) + b"\r\n"


def _read_or_refuse(path: Path, **options) -> None:
    try:
        raw = read_test_file(path, **options)
    except InputError as error:
        assert error.path == path
        assert str(error).startswith(f"{path}: ") and "\n" not in str(error)
        return
    n = raw.time_s.size
    assert n >= 1 and raw.displacement_mm.size == n and raw.force_N.size == n
    for values in (raw.time_s, raw.displacement_mm, raw.force_N):
        assert values.dtype == np.float64 and np.all(np.isfinite(values))
    assert np.all(np.diff(raw.time_s) > 0)


@pytest.mark.parametrize("fmt", ["auto", *FILES])
@FUZZ
@given(data=st.binary(max_size=3000))
def test_random_bytes(tmp_path, fmt, data):
    path = tmp_path / "fuzz.csv"
    path.write_bytes(data)
    _read_or_refuse(path, format=fmt)


@pytest.mark.parametrize("kind", list(FILES))
@FUZZ
@given(cut=st.floats(0.0, 1.0), junk=st.binary(max_size=40))
def test_truncated_exports(tmp_path, kind, cut, junk):
    text = _head(FILES[kind])
    path = tmp_path / "fuzz.csv"
    path.write_bytes(text[: int(cut * len(text))] + junk)
    _read_or_refuse(path)


@pytest.mark.parametrize("kind", list(FILES))
@FUZZ
@given(
    encoding=st.sampled_from(ENCODINGS),
    delimiter=st.sampled_from([",", ";", "\t", "|", " ", ", "]),
    flip=st.sampled_from(["", ".,"]),
)
def test_encodings_and_delimiters(tmp_path, kind, encoding, delimiter, flip):
    """Re-encoded, re-delimited (and, with ``;`` or tab, decimal-comma) exports."""
    text = _head(FILES[kind]).decode("utf-8").replace(",", delimiter)
    if flip and delimiter in (";", "\t"):
        text = text.replace(".", ",")
    path = tmp_path / "fuzz.csv"
    path.write_bytes(text.encode(encoding, errors="replace"))
    _read_or_refuse(path)


@pytest.mark.parametrize("kind", list(FILES))
def test_fuzzed_variants_that_parse_read_the_true_values(tmp_path, kind):
    """The parse is correct, not just any parse: UTF-16 with a mark, ``;`` and decimal
    commas give the numbers of the original."""
    expected = read_test_file(_write(tmp_path / "a.csv", _head(FILES[kind])))
    text = _head(FILES[kind]).decode("utf-8")
    if kind != "tidy":  # tidy files are comma-delimited by definition of compax
        text = text.replace(",", ";").replace(".", ",")
    raw = read_test_file(_write(tmp_path / "b.csv", text.encode("utf-16")))
    np.testing.assert_array_equal(raw.time_s, expected.time_s)
    np.testing.assert_array_equal(raw.displacement_mm, expected.displacement_mm)
    np.testing.assert_array_equal(raw.force_N, expected.force_N)


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.fixture()
def sheet_dir(tmp_path):
    shutil.copy(REPO / "config" / "tests.tsv", tmp_path / "tests.tsv")
    return tmp_path


def _sheet_or_refuse(path: Path) -> None:
    try:
        frame = read_sheet(path, "tests")
    except InputError as error:
        assert error.path == path
        assert str(error).startswith(f"{path}: ") and "\n" not in str(error)
        return
    assert isinstance(frame, pd.DataFrame) and frame.index.is_unique


@FUZZ
@given(data=st.binary(max_size=2000))
def test_sheet_random_bytes(sheet_dir, data):
    path = sheet_dir / "tests.tsv"
    path.write_bytes(data)
    _sheet_or_refuse(path)


@FUZZ
@given(
    cut=st.floats(0.0, 1.0),
    encoding=st.sampled_from(ENCODINGS),
    delimiter=st.sampled_from(["\t", ",", ";"]),
)
def test_sheet_truncated_reencoded_redelimited(sheet_dir, cut, encoding, delimiter):
    text = (REPO / "config" / "tests.tsv").read_text(encoding="utf-8").replace("\t", delimiter)
    path = sheet_dir / "tests.tsv"
    path.write_bytes(text[: int(cut * len(text))].encode(encoding, errors="replace"))
    _sheet_or_refuse(path)
