"""Mechanical test files: sample files with known ground truth, round trips, nominal curves."""

from __future__ import annotations

import importlib.util
import io
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pipeline.io.mechanical import (
    RawTest,
    read_nominal,
    read_test_file,
    to_nominal,
    write_bluehill_csv,
    write_mts_csv,
    write_tidy_csv,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "mechanical"
_spec = importlib.util.spec_from_file_location("make_samples", DATA / "make_samples.py")
samples = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(samples)
TRUTH = samples.ground_truth()
RTOL = 1e-9  # the writers keep 10 significant digits


def assert_same_test(raw: RawTest, time_s, displacement_mm, force_N) -> None:
    np.testing.assert_allclose(raw.time_s, time_s, rtol=RTOL, atol=0)
    np.testing.assert_allclose(raw.displacement_mm, displacement_mm, rtol=RTOL, atol=0)
    np.testing.assert_allclose(raw.force_N, force_N, rtol=RTOL, atol=0)
    for values in (raw.time_s, raw.displacement_mm, raw.force_N):
        assert values.dtype == np.float64


# ---------------------------------------------------------------- sample files


@pytest.mark.parametrize("name", sorted(samples.SAMPLES))
@pytest.mark.parametrize("format", ["auto", "given"])
def test_sample_reads_to_ground_truth(name, format):
    fmt, _, options, _, units = samples.SAMPLES[name]
    raw = read_test_file(DATA / name, format=fmt if format == "given" else "auto")
    assert raw.format == fmt
    assert raw.path == DATA / name
    assert raw.units == units
    assert raw.metadata == options["metadata"]
    assert_same_test(raw, TRUTH["time_s"], TRUTH["displacement_mm"], TRUTH["force_N"])


def test_sample_column_names_are_reported():
    raw = read_test_file(DATA / "mts_lbf_in_tab_bom.csv")
    assert raw.columns == {
        "time": "Running Time",
        "displacement": "Axial Displacement",
        "force": "Axial Force",
    }
    assert read_test_file(DATA / "bluehill_inline_N_mm.csv").columns["force"] == "Load (N)"


def test_machine_samples_hold_the_machine_convention_and_units():
    # Read independently of compax: 5 metadata lines, the names and the units row.
    columns = np.loadtxt(DATA / "mts_kN_mm.csv", delimiter=",", skiprows=7, unpack=True)
    np.testing.assert_allclose(columns[0], TRUTH["time_s"], rtol=RTOL)
    np.testing.assert_allclose(columns[1], -TRUTH["displacement_mm"], rtol=RTOL)
    np.testing.assert_allclose(columns[2], -TRUTH["force_N"] / 1000.0, rtol=RTOL)


def test_samples_are_reproducible(tmp_path):
    for path in samples.main(tmp_path):
        assert path.read_bytes() == (DATA / path.name).read_bytes(), path.name


def test_samples_are_small():
    for name in samples.SAMPLES:
        assert (DATA / name).stat().st_size < 20_000
        assert len(read_test_file(DATA / name).time_s) <= 500


# ---------------------------------------------------------------- nominal strain and stress


def test_nominal_curve_of_sample_recovers_generating_strain_and_stress():
    frame = read_nominal(DATA / "mts_kN_mm.csv", samples.HEIGHT_MM, samples.DIAMETER_MM)
    assert list(frame.columns) == [
        "time_s",
        "displacement_mm",
        "force_N",
        "strain_1",
        "stress_MPa",
    ]
    np.testing.assert_allclose(frame["strain_1"], TRUTH["strain_1"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(frame["stress_MPa"], TRUTH["stress_MPa"], rtol=0, atol=1e-9)
    # the thesis's strain rate of 0.001 /s during loading (Ch. 4.2.2)
    loading = frame["time_s"] < samples.STRAIN_MAX / samples.STRAIN_RATE
    rate = np.gradient(frame["strain_1"], frame["time_s"])[loading][1:-1]
    np.testing.assert_allclose(rate, samples.STRAIN_RATE, rtol=1e-6)
    assert frame["strain_1"].max() == pytest.approx(samples.STRAIN_MAX, rel=1e-9)


def test_nominal_curve_matches_its_definition():
    raw = read_test_file(DATA / "bluehill_units_row_kN_in.csv")
    h0, D0 = 26.33, 25.71  # specimen 85-00-02, thesis Table 4.2
    frame = to_nominal(raw, h0, D0)
    h = h0 - (raw.displacement_mm - raw.displacement_mm[0])  # current height
    np.testing.assert_allclose(frame["strain_1"], (h0 - h) / h0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(frame["stress_MPa"] * np.pi * D0**2 / 4, raw.force_N, rtol=1e-12)
    np.testing.assert_array_equal(frame["time_s"], raw.time_s)
    np.testing.assert_array_equal(frame["force_N"], raw.force_N)
    assert frame["displacement_mm"].iloc[0] == 0.0


magnitude = st.floats(1e-6, 1e4, allow_subnormal=False)
value = st.one_of(st.just(0.0), magnitude, magnitude.map(lambda x: -x))


@settings(max_examples=40)
@given(
    displacement=arrays(np.float64, st.integers(1, 40), elements=value),
    offset=value,
    h0=st.floats(1.0, 100.0),
    D0=st.floats(1.0, 100.0),
    k=st.floats(0.1, 10.0),
)
def test_nominal_invariants(displacement, offset, h0, D0, k):
    n = displacement.size
    force = displacement * 3.0
    raw = RawTest(np.arange(n, dtype=float), displacement, force, "tidy", Path("x.csv"))
    moved = RawTest(raw.time_s, displacement + offset, force, "tidy", Path("x.csv"))
    frame = to_nominal(raw, h0, D0)
    assert frame["strain_1"].iloc[0] == 0.0
    # strain does not depend on where the crosshead reading starts
    np.testing.assert_allclose(
        to_nominal(moved, h0, D0)["strain_1"], frame["strain_1"], rtol=1e-9, atol=1e-9
    )
    # stress scales with 1/D0^2, strain with 1/h0
    scaled = to_nominal(raw, k * h0, k * D0)
    np.testing.assert_allclose(scaled["stress_MPa"] * k**2, frame["stress_MPa"], rtol=1e-12)
    np.testing.assert_allclose(scaled["strain_1"] * k, frame["strain_1"], rtol=1e-12, atol=0)


def test_read_nominal_passes_reader_options(tmp_path):
    path = tmp_path / "positive.csv"
    t, d, F = TRUTH["time_s"], TRUTH["displacement_mm"], TRUTH["force_N"]
    write_mts_csv(path, t, d, F, sign="compression_positive")
    frame = read_nominal(path, 27.17, 25.68, format="mts", sign="compression_positive")
    expected = to_nominal(read_test_file(DATA / "mts_kN_mm.csv"), 27.17, 25.68)
    pd.testing.assert_frame_equal(frame, expected, rtol=1e-9)


# ---------------------------------------------------------------- sign conventions


def test_sign_option_overrides_the_format_default(tmp_path):
    t, d, F = TRUTH["time_s"], TRUTH["displacement_mm"], TRUTH["force_N"]
    positive = tmp_path / "bluehill_positive.csv"
    write_bluehill_csv(positive, t, d, F, sign="compression_positive")
    assert_same_test(read_test_file(positive, sign="compression_positive"), t, d, F)
    assert_same_test(read_test_file(positive), t, -d, -F)
    tidy = tmp_path / "tidy.csv"
    write_tidy_csv(tidy, t, d, F)
    assert_same_test(read_test_file(tidy), t, d, F)
    assert_same_test(read_test_file(tidy, sign="tension_positive"), t, -d, -F)


# ---------------------------------------------------------------- writers


UNITS = {
    "time": ["s", "sec", "ms", "min"],
    "displacement": ["mm", "in", "m", "um"],
    "force": ["N", "kN", "lbf", "mN"],
}
MTS_NAMES = [
    ("Time", "Crosshead", "Force"),
    ("Running Time", "Axial Displacement", "Axial Force"),
    ("Time", "Extension", "Load"),
]
BLUEHILL_NAMES = [("Time", "Extension", "Load"), ("Time", "Displacement", "Force")]
text = (
    st.text(
        st.characters(min_codepoint=32, max_codepoint=0x2FF, exclude_characters=",;\t"),
        min_size=1,
        max_size=12,
    )
    .map(str.strip)
    .filter(lambda s: s and not s.endswith(":"))
)


@st.composite
def recorded_tests(draw):
    n = draw(st.integers(1, 25))
    steps = draw(arrays(np.float64, n, elements=st.floats(1e-3, 100.0)))
    time = draw(st.floats(0.0, 100.0)) + np.cumsum(steps) - steps[0]
    displacement = draw(arrays(np.float64, n, elements=value))
    force = draw(arrays(np.float64, n, elements=value))
    return time, displacement, force


metadata_pairs = st.dictionaries(text, text, max_size=4)
metadata_tables = st.dictionaries(
    text, st.lists(st.lists(text, min_size=2, max_size=4), max_size=3), max_size=2
)


@settings(max_examples=60, deadline=None)
@given(
    data=recorded_tests(),
    writer=st.sampled_from(["mts", "bluehill-inline", "bluehill-units-row", "tidy"]),
    units=st.fixed_dictionaries({q: st.sampled_from(u) for q, u in UNITS.items()}),
    sign=st.sampled_from(["tension_positive", "compression_positive"]),
    delimiter=st.sampled_from([",", ";", "\t"]),
    names=st.integers(0, 5),
    pairs=metadata_pairs,
    tables=metadata_tables,
)
def test_round_trip(data, writer, units, sign, delimiter, names, pairs, tables):
    time, displacement, force = data
    metadata = {**pairs, **{k: v for k, v in tables.items() if k not in pairs}}
    options = {
        "force_unit": units["force"],
        "displacement_unit": units["displacement"],
        "time_unit": units["time"],
        "sign": sign,
        "delimiter": delimiter,
        "metadata": metadata,
    }
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "test.csv"
        if writer == "mts":
            write_mts_csv(path, *data, names=MTS_NAMES[names % 3], **options)
        elif writer == "tidy":
            metadata = {k: v for k, v in pairs.items() if ":" not in k}  # "# key: value"
            write_tidy_csv(path, *data, metadata=metadata)
            sign = "compression_positive"
        else:
            style = "inline" if writer == "bluehill-inline" else "units_row"
            write_bluehill_csv(
                path, *data, header_style=style, names=BLUEHILL_NAMES[names % 2], **options
            )
        raw = read_test_file(path, sign=sign)
    assert raw.format == writer.split("-")[0]
    assert raw.metadata == metadata
    assert_same_test(raw, time, displacement, force)


def test_writers_write_to_text_streams(tmp_path):
    t, d, F = TRUTH["time_s"], TRUTH["displacement_mm"], TRUTH["force_N"]
    for writer in (write_mts_csv, write_bluehill_csv, write_tidy_csv):
        buffer = io.StringIO()
        writer(buffer, t, d, F)
        path = tmp_path / f"{writer.__name__}.csv"
        writer(path, t, d, F)
        assert buffer.getvalue().encode("utf-8") == path.read_bytes()


def test_failed_write_leaves_the_previous_file(tmp_path):
    path = tmp_path / "test.csv"
    t, d, F = TRUTH["time_s"], TRUTH["displacement_mm"], TRUTH["force_N"]
    write_mts_csv(path, t, d, F)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="one length"):
        write_mts_csv(path, t, d[:-1], F)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["test.csv"]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda p, t, d, F: write_mts_csv(p, t, d, F * np.nan), "finite"),
        (lambda p, t, d, F: write_mts_csv(p, t, d, F, names=("Time", "Strain", "Force")), "col"),
        (lambda p, t, d, F: write_mts_csv(p, t, d, F, sign="up"), "sign"),
        (lambda p, t, d, F: write_bluehill_csv(p, t, d, F, header_style="x"), "header_style"),
        (lambda p, t, d, F: write_tidy_csv(p, t, d, F, metadata={"a:b": "c"}), "':'"),
        (lambda p, t, d, F: write_tidy_csv(p, t[:, None], d, F), "1-D"),
    ],
)
def test_writers_refuse_what_readers_would_refuse(tmp_path, call, message):
    with pytest.raises(ValueError, match=message):
        call(tmp_path / "x.csv", TRUTH["time_s"], TRUTH["displacement_mm"], TRUTH["force_N"])
    assert not (tmp_path / "x.csv").exists()
