"""Bad mechanical test files: one InputError naming the file, the line and the problem."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pipeline import InputError
from pipeline.io.mechanical import read_test_file, to_nominal, write_mts_csv

MTS_HEAD = '"Test Run Name","r1"\n"Time","Crosshead","Force"\n"sec","mm","kN"\n'


def write(tmp_path, text: str | bytes, name: str = "test.csv"):
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def expect(path, *fragments, **options) -> InputError:
    with pytest.raises(InputError) as info:
        read_test_file(path, **options)
    message = str(info.value)
    assert info.value.path == path
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return info.value


@pytest.mark.parametrize("text", ["", "\n\n", " \r\n\t\r\n"])
def test_empty_file(tmp_path, text):
    expect(write(tmp_path, text), "the file is empty")


@pytest.mark.parametrize(
    "text",
    [
        '"Test Run Name","r1"\n"Specimen","85-00-01"\n',
        "a,b,c\n1,2,3\n4,5,6\n",
        "just some words\n",
        '"Time","Strain","Stress"\n"s","1","MPa"\n0,0,0\n',
    ],
)
def test_unrecognised_format(tmp_path, text):
    expect(write(tmp_path, text), "unrecognised format", "time_s, displacement_mm, force_N")


def test_missing_file(tmp_path):
    expect(tmp_path / "absent.csv", "cannot read the file (No such file or directory)")
    expect(tmp_path, "cannot read the file")


def test_binary_file_is_an_input_error(tmp_path):
    rng = np.random.default_rng(0)
    expect(write(tmp_path, rng.integers(0, 256, 3000, dtype=np.uint8).tobytes()))


def test_no_data_rows(tmp_path):
    expect(write(tmp_path, MTS_HEAD + "\n\n"), "no data rows after the column names on line 2")
    expect(write(tmp_path, "time_s,displacement_mm,force_N\n", "t.csv"), "no data rows")


def test_missing_machine_column_lists_found_and_expected(tmp_path):
    text = '"Time","Crosshead","Strain"\n"sec","mm","1"\n0,0,0\n'
    expect(
        write(tmp_path, text),
        "line 1: no force column among ['Time', 'Crosshead', 'Strain']",
        "expected one of ['Force', 'Axial Force', 'Load', 'Axial Load']",
    )


def test_missing_tidy_column_lists_found_and_expected(tmp_path):
    text = "time_s,displacement_mm,stress_MPa\n0,0,0\n"
    expect(
        write(tmp_path, text),
        "no force column among ['time_s', 'displacement_mm', 'stress_MPa']",
        "expected force_N",
    )
    expect(write(tmp_path, MTS_HEAD + "0,0,0\n", "mts.csv"), "no time column", format="tidy")


@pytest.mark.parametrize(
    ("row", "fragment"),
    [
        ("1,NaN,3", "line 5: 'NaN' in column 'Crosshead' (expected a finite number)"),
        ("1,2,inf", "line 5: 'inf' in column 'Force' (expected a finite number)"),
        ("1,2,abc", "line 5: non-numeric value 'abc' in column 'Force'"),
        ("1,,3", "line 5: no value in column 'Crosshead'"),
        ("1,2", "line 5: no value in column 'Force'"),
        ("x,2,3", "line 5: non-numeric value 'x' in column 'Time'"),
    ],
)
def test_bad_value_names_line_and_column(tmp_path, row, fragment):
    expect(write(tmp_path, MTS_HEAD + f"0,0,0\n{row}\n2,2,2\n"), fragment)


def test_bad_value_line_counts_blank_and_header_lines(tmp_path):
    text = "\n# a comment\ntime_s,displacement_mm,force_N\n\n0,0,0\n1,1,one\n"
    expect(write(tmp_path, text), "line 6: non-numeric value 'one' in column 'force_N'")


@pytest.mark.parametrize(
    ("times", "line", "how"),
    [((0, 1, 0.5, 2), 6, "decreases"), ((0, 1, 1, 2), 6, "repeats"), ((1, 0), 5, "decreases")],
)
def test_time_must_increase(tmp_path, times, line, how):
    rows = "".join(f"{t},0,0\n" for t in times)
    err = expect(write(tmp_path, MTS_HEAD + rows), f"line {line}: time {how} in column 'Time'")
    assert "strictly increasing" in str(err)


@pytest.mark.parametrize(
    ("units", "column", "unit"),
    [
        ('"sec","mm","kg"', "Force", "kg"),
        ('"sec","furlong","N"', "Crosshead", "furlong"),
        ('"days","mm","N"', "Time", "days"),
    ],
)
def test_unknown_unit_names_column_unit_and_accepted(tmp_path, units, column, unit):
    text = f'"Time","Crosshead","Force"\n{units}\n0,0,0\n'
    err = expect(write(tmp_path, text), f"unit {unit!r} in column {column!r}", "accepted units:")
    accepted = str(err).split("accepted units: ")[1]
    assert {"N" if column == "Force" else "mm" if column == "Crosshead" else "s"} <= set(
        accepted.split(", ")
    )


def test_unknown_unit_in_tidy_and_bluehill_names(tmp_path):
    expect(
        write(tmp_path, "time_s,displacement_mm,force_kg\n0,0,0\n"), "'kg' in column 'force_kg'"
    )
    text = '"Time (s)","Extension (mm)","Load (tonne)"\n"0","0","0"\n'
    expect(write(tmp_path, text, "b.csv"), "unit 'tonne' in column 'Load (tonne)'")


def test_missing_or_contradicting_units(tmp_path):
    expect(write(tmp_path, '"Time","Crosshead","Force"\n0,0,0\n'), "no unit for column 'Time'")
    text = '"Time (s)","Extension (mm)","Load (N)"\n"(min)","(mm)","(N)"\n"0","0","0"\n'
    expect(write(tmp_path, text, "b.csv"), "'Time (s)' names unit 's' but the units row says")


def test_bad_options(tmp_path):
    path = write(tmp_path, MTS_HEAD + "0,0,0\n")
    expect(path, "format must be", format="instron")
    expect(path, "sign must be", sign="up")


def test_one_line_message_of_each_error_names_the_file(tmp_path):
    path = write(tmp_path, MTS_HEAD + "0,0,0\n1,1,1\n0.5,2,2\n", "85-00-01 run 1.csv")
    err = expect(path)
    assert re.fullmatch(rf"{re.escape(str(path))}: line 6: time decreases .*", str(err))


@pytest.mark.parametrize(("height", "diameter"), [(0.0, 25.0), (27.0, -1.0), (np.nan, 25.0)])
def test_nominal_needs_positive_geometry(tmp_path, height, diameter):
    path = tmp_path / "ok.csv"
    write_mts_csv(path, [0.0, 1.0], [0.0, 0.1], [0.0, 5.0])
    with pytest.raises(InputError, match="must be a positive number of mm"):
        to_nominal(read_test_file(path), height, diameter)
