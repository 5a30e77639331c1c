"""What machine exports write: encodings, delimiters, quoting, number formats, units."""

from __future__ import annotations

import codecs

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.io._delimited import parse_number, read_rows
from pipeline.io._units import FACTORS, unit_factor
from pipeline.io.mechanical import read_test_file, write_mts_csv

EXPECTED = (np.array([0.0, 0.5, 1.0]), np.array([0.0, 0.0125, 0.025]), np.array([0.0, 1.5, 3.25]))


def check(raw, time=EXPECTED[0], displacement=EXPECTED[1], force=EXPECTED[2], rtol=1e-12):
    np.testing.assert_allclose(raw.time_s, time, rtol=rtol)
    np.testing.assert_allclose(raw.displacement_mm, displacement, rtol=rtol)
    np.testing.assert_allclose(raw.force_N, force, rtol=rtol)


MTS = '"Test Run Name","r1"\n"Time","Crosshead","Force"\n"sec","mm","N"\n'
DATA = "0,-0,-0\n0.5,-0.0125,-1.5\n1,-0.025,-3.25\n"


@pytest.mark.parametrize(
    "encode",
    [
        lambda text: text.encode("utf-8"),
        lambda text: codecs.BOM_UTF8 + text.encode("utf-8"),
        lambda text: text.encode("utf-16"),  # with its byte-order mark
        lambda text: text.encode("cp1252"),
        lambda text: text.replace("\n", "\r\n").encode("utf-8"),
        lambda text: text.replace("\n", "\r").encode("utf-8"),
        lambda text: (text + "\n\n   \n\t\n").encode("utf-8"),
        lambda text: text.replace('"', "").encode("utf-8"),
        lambda text: text.replace(",", ";").encode("utf-8"),
        lambda text: text.replace(",", "\t").encode("utf-8"),
        lambda text: text.replace(",", ", ").encode("utf-8"),
        lambda text: text.replace("\n", ",\n").encode("utf-8"),  # trailing delimiters
    ],
)
def test_encodings_delimiters_and_quoting(tmp_path, encode):
    path = tmp_path / "test.csv"
    path.write_bytes(encode(MTS.replace("Test Run Name", "Opérateur µ") + DATA))
    raw = read_test_file(path)
    check(raw)
    assert raw.format == "mts"
    assert raw.metadata == {"Opérateur µ": "r1"}


def test_windows_code_page_micrometre_unit(tmp_path):
    path = tmp_path / "test.csv"
    text = MTS.replace('"mm"', '"µm"') + "0,-0,-0\n0.5,-12.5,-1.5\n1,-25,-3.25\n"
    path.write_bytes(text.encode("cp1252"))
    raw = read_test_file(path)
    check(raw)
    assert raw.units["displacement"] == "µm"


def test_bluehill_thousands_separators(tmp_path):
    path = tmp_path / "test.csv"
    path.write_text(
        '"Sample Name","85-15"\n"Time","Extension","Load"\n"(s)","(mm)","(N)"\n'
        '"0.000","-0.000","-0.000"\n"1,200.500","-1,001.25","-2,345.5"\n',
        encoding="utf-8",
    )
    check(read_test_file(path), [0.0, 1200.5], [0.0, 1001.25], [0.0, 2345.5])


def test_decimal_comma_with_semicolons(tmp_path):
    path = tmp_path / "test.csv"
    path.write_text(
        "Time (s);Extension (mm);Load (kN)\n0;-0;-0\n0,5;-0,0125;-0,0015\n1;-0,025;-0,00325\n",
        encoding="utf-8",
    )
    raw = read_test_file(path)
    check(raw)
    assert raw.format == "bluehill"


def test_comment_lines_are_tidy_metadata(tmp_path):
    path = tmp_path / "test.csv"
    path.write_text(
        '# provenance: {"software": "compax", "inputs": {}}\n# specimen: 85-30-07\n'
        "time_s,displacement_mm,force_N,strain_1\n0,0,0,0\n0.5,0.0125,1.5,1\n1,0.025,3.25,2\n",
        encoding="utf-8",
    )
    raw = read_test_file(path)
    check(raw)
    assert raw.metadata == {
        "provenance": '{"software": "compax", "inputs": {}}',
        "specimen": "85-30-07",
    }


@pytest.mark.parametrize(
    ("header", "scale"),
    [
        ("time_s,displacement_in,force_kN", (1, 25.4, 1e3)),
        ("time_min,displacement_m,force_lbf", (60, 1e3, 4.4482216152605)),
    ],
)
def test_tidy_unit_suffixes(tmp_path, header, scale):
    path = tmp_path / "test.csv"
    path.write_text(f"{header}\n1,2,3\n2,4,6\n", encoding="utf-8")
    check(
        read_test_file(path),
        [scale[0], 2 * scale[0]],
        [2 * scale[1], 4 * scale[1]],
        [3 * scale[2], 6 * scale[2]],
    )


def test_row_line_numbers_count_every_line(tmp_path):
    path = tmp_path / "test.csv"
    path.write_text('\n"a","b"\n\n# note\n1,2\n', encoding="utf-8")
    rows = read_rows(path)
    assert rows.rows == [(2, ["a", "b"]), (5, ["1", "2"])]
    assert rows.comments == [(4, "note")]


@given(st.floats(allow_nan=False, allow_infinity=False), st.sampled_from([",", ";", "\t"]))
def test_parse_number_reads_python_floats(x, delimiter):
    assert parse_number(repr(x), delimiter) == x
    assert parse_number(f"{x:.6e}", delimiter) == float(f"{x:.6e}")


@given(st.floats(-1e12, 1e12))
def test_parse_number_thousands_and_decimal_comma(x):
    assert parse_number(f"{x:,.3f}", ",") == float(f"{x:.3f}")
    assert parse_number(f"{x:.4f}".replace(".", ","), ";") == float(f"{x:.4f}")


@pytest.mark.parametrize("text", ["", "abc", "1.2.3", "1,2", "--1", "1,2345.0", "0x10"])
def test_parse_number_refuses_non_numbers(text):
    assert parse_number(text, ",") is None


# Units from their definitions: 1 lbf = 0.45359237 kg x 9.80665 m/s^2, 1 in = 25.4 mm.
DEFINITIONS = {
    "time": {"s": 1.0, "sec": 1.0, "ms": 1e-3, "min": 60.0},
    "displacement": {"mm": 1.0, "m": 1000.0, "in": 25.4, "um": 1e-3},
    "force": {"N": 1.0, "kN": 1000.0, "mN": 1e-3, "lbf": 0.45359237 * 9.80665},
}


@pytest.mark.parametrize(
    ("quantity", "unit", "factor"),
    [(q, u, f) for q, units in DEFINITIONS.items() for u, f in units.items()],
)
def test_unit_factors_match_definitions(quantity, unit, factor):
    assert unit_factor(quantity, unit, "column") == pytest.approx(factor, rel=1e-15)
    assert unit_factor(quantity, f"({unit.upper()})", "column") == unit_factor(quantity, unit, "c")


@pytest.mark.parametrize(
    ("quantity", "unit"), [(q, u) for q, units in FACTORS.items() for u in units]
)
def test_every_accepted_unit_round_trips_through_a_file(tmp_path, quantity, unit):
    t, d, F = np.array([0.0, 2.5]), np.array([0.0, 0.75]), np.array([0.0, 120.0])
    option = {"time": "time_unit", "displacement": "displacement_unit", "force": "force_unit"}
    path = tmp_path / "test.csv"
    write_mts_csv(path, t, d, F, **{option[quantity]: unit})
    raw = read_test_file(path)
    assert raw.units[quantity].lower() == unit
    check(raw, t, d, F, rtol=1e-9)  # the writers keep 10 significant digits
