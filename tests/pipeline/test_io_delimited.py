"""What machine exports write: encodings, delimiters, quoting, number formats, units."""

from __future__ import annotations

import codecs

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.io._delimited import NumberFormat, read_rows
from pipeline.io._units import SYMBOLS, WORDS, accepted_units, unit_factor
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


POINT, COMMA = NumberFormat("point"), NumberFormat("comma")


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_parse_number_reads_python_floats(x):
    assert POINT.parse(repr(x)) == x
    assert POINT.parse(f"{x:.6e}") == float(f"{x:.6e}")
    assert COMMA.parse(f"{x:.6e}".replace(".", ",")) == float(f"{x:.6e}")


@given(st.floats(-1e12, 1e12))
def test_parse_number_thousands_and_decimal_comma(x):
    assert POINT.parse(f"{x:,.3f}") == float(f"{x:.3f}")
    assert COMMA.parse(f"{x:,.3f}".translate(str.maketrans(",.", ".,"))) == float(f"{x:.3f}")
    assert COMMA.parse(f"{x:.4f}".replace(".", ",")) == float(f"{x:.4f}")


@pytest.mark.parametrize("text", ["", "abc", "1.2.3", "1,2", "--1", "1,2345.0", "0x10", "1,055,6"])
def test_parse_number_refuses_non_numbers(text):
    assert POINT.parse(text) is None


@pytest.mark.parametrize("text", ["1.5", "1,055,632", "1,2.5", "."])
def test_decimal_comma_refuses_point_numbers(text):
    assert COMMA.parse(text) is None


def _file(tmp_path, rows, delimiter=",", quote='"'):
    head = delimiter.join(f"{quote}{c}{quote}" for c in ("Time (s)", "Extension (mm)", "Load (N)"))
    body = "".join(delimiter.join(f"{quote}{c}{quote}" for c in row) + "\n" for row in rows)
    path = tmp_path / "test.csv"
    path.write_text(head + "\n" + body, encoding="utf-8")
    return path


def test_quoted_decimal_comma_in_a_comma_delimited_file(tmp_path):
    """ "0,100" is 0.1: a group of thousands never starts with 0 (was read as 100)."""
    path = _file(tmp_path, [("0,000", "-0,000", "-0,000"), ("1,000", "-0,100", "-12,500")])
    check(read_test_file(path), [0.0, 1.0], [0.0, 0.1], [0.0, 12.5])


def test_thousands_and_decimal_marks_found_per_file(tmp_path):
    rows = [("0", "-0", "-0"), ("1.200,5", "-1.001,25", "-2.345,5"), ("1.300", "-1,5", "-3")]
    check(
        read_test_file(_file(tmp_path, rows, ";")),
        [0, 1200.5, 1300],
        [0, 1001.25, 1.5],
        [0, 2345.5, 3],
    )


def test_ambiguous_file_is_refused_and_can_be_declared(tmp_path):
    path = _file(tmp_path, [("1,000", "-1,500", "-2,000"), ("2,000", "-2,500", "-3,000")])
    with pytest.raises(InputError) as info:
        read_test_file(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ambiguous number format: '1,000' (line 2")
    assert "'decimal' column of the test sheet (point or comma)" in message
    check(read_test_file(path, decimal="comma"), [1, 2], [1.5, 2.5], [2, 3])
    check(read_test_file(path, decimal="point"), [1000, 2000], [1500, 2500], [2000, 3000])


def test_mixed_number_formats_are_refused(tmp_path):
    """A decimal-comma file with an upstream-mangled "1,055,632" is not read as 1055632."""
    rows = [("0", "-0,25", "-0"), ("1", "-1,055,632", "-1,5"), ("2", "-0,5", "-2")]
    path = _file(tmp_path, rows, ";", quote="")
    with pytest.raises(InputError, match=r"mixed number formats: '-1,055,632' \(line 3\)"):
        read_test_file(path)
    with pytest.raises(InputError, match="line 3: non-numeric value '-1,055,632'.*decimal comma"):
        read_test_file(path, decimal="comma")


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
    assert unit_factor(quantity, f"({unit})", "column") == unit_factor(quantity, unit, "c")


# Symbols that differ only by case: each is either its own unit or refused, never the other.
COLLISIONS = [
    ("force", "MN", 1e6),
    ("force", "mN", 1e-3),
    ("force", "mn", None),
    ("force", "n", None),
    ("force", "kn", None),
    ("force", "Kn", None),
    ("displacement", "Mm", None),
    ("displacement", "MM", None),
    ("displacement", "mm", 1.0),
    ("displacement", "M", None),
    ("displacement", "CM", None),
    ("time", "ms", 1e-3),
    ("time", "Ms", None),
    ("time", "MS", None),
    ("time", "ks", None),
    ("time", "Ks", None),
    ("time", "S", None),
    ("time", "H", None),
    ("time", "MIN", None),
    ("force", "MPa", None),
    ("force", "mPa", None),
]


@pytest.mark.parametrize(("quantity", "unit", "factor"), COLLISIONS)
def test_unit_symbols_are_case_sensitive(quantity, unit, factor):
    if factor is not None:
        assert unit_factor(quantity, unit, "column") == factor
        return
    with pytest.raises(InputError) as info:
        unit_factor(quantity, unit, "column", "f.csv")
    message = str(info.value)
    assert f"unknown {quantity} unit {unit!r} in column 'column'" in message
    assert message.endswith("accepted units: " + ", ".join(accepted_units(quantity)))


def test_case_collision_names_the_symbol_meant():
    with pytest.raises(InputError, match="case-sensitive: did you mean 'mm'"):
        unit_factor("displacement", "Mm", "Position")


def test_meganewton_file_is_read_as_meganewton(tmp_path):
    path = tmp_path / "test.csv"
    path.write_text('"Time","Crosshead","Force"\n"sec","mm","MN"\n0,0,0\n1,-1,-2\n')
    assert read_test_file(path).force_N[-1] == 2e6


@pytest.mark.parametrize("word", ["Sec", "SECONDS", "Inch", "LBS", "Minutes"])
def test_unit_words_are_matched_in_any_case(word):
    quantity = next(q for q, words in WORDS.items() if word.lower() in words)
    assert unit_factor(quantity, word, "c") == WORDS[quantity][word.lower()]


@pytest.mark.parametrize(
    ("quantity", "unit"),
    [(q, u) for table in (SYMBOLS, WORDS) for q, units in table.items() for u in units],
)
def test_every_accepted_unit_round_trips_through_a_file(tmp_path, quantity, unit):
    t, d, F = np.array([0.0, 2.5]), np.array([0.0, 0.75]), np.array([0.0, 120.0])
    option = {"time": "time_unit", "displacement": "displacement_unit", "force": "force_unit"}
    path = tmp_path / "test.csv"
    write_mts_csv(path, t, d, F, **{option[quantity]: unit})
    raw = read_test_file(path)
    assert raw.units[quantity] == unit
    check(raw, t, d, F, rtol=1e-9)  # the writers keep 10 significant digits


def test_sheet_schema_lists_exactly_the_accepted_units():
    import json
    from pathlib import Path

    schema = json.loads(
        (Path(__file__).resolve().parents[2] / "config/schema/tests.schema.json").read_text()
    )
    for quantity in SYMBOLS:
        assert schema["properties"][f"{quantity}_unit"]["enum"] == [
            *accepted_units(quantity),
            None,
        ]
