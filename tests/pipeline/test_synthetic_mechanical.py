"""Synthetic compression tests: the generator's ground truth survives the file round trip."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mechanics
from pipeline import cyclic
from pipeline.io import read_test_file, to_nominal, write_mts_csv
from pipeline.synthetic.mechanical import (
    SyntheticSettings,
    mating_strain,
    noise_rng,
    programme_levels,
    scaled_moduli,
    synthetic_test,
)


@given(
    offset=st.floats(1e-4, 0.03),
    width=st.floats(1e-4, 0.01),
)
def test_mating_strain_properties(offset, width):
    strain = np.linspace(0.0, 0.3, 3001)
    model = mating_strain(strain, offset, width)
    assert model[0] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.diff(model) > 0.0)  # strictly increasing: reversals are kept
    assert np.all(model <= strain)  # the gap only takes strain away
    far = strain > offset + 40 * width
    tail = width * np.logaddexp(0.0, -offset / width)  # exact far-field shift beyond eps_o
    np.testing.assert_allclose(model[far], strain[far] - offset - tail, atol=1e-12)


def test_programme_levels():
    assert programme_levels("monotonic", 0.3) == [0.3]
    assert programme_levels("loading_unloading", 0.16) == [0.16, 0.0]
    assert programme_levels("cyclic", 0.09, 0.05, 3) == [0.09, 0.05] * 3
    with pytest.raises(ValueError, match="n_cycles"):
        programme_levels("cyclic", 0.09, 0.05, 0)
    with pytest.raises(ValueError, match="unknown test kind"):
        programme_levels("creep", 0.1)


@settings(max_examples=15, deadline=None)
@given(factor=st.floats(0.5, 2.0))
def test_scaled_moduli_scale_the_stress(factor):
    """Eqs 5.29 and 5.39–5.40 are linear in the moduli; Δz and D depend on strain only."""
    params = mechanics.presets.load("85-15")
    strain = mechanics.cyclic_path(0.16, 0.08, n_cycles=2, step=2e-4)
    base = mechanics.simulate_uniaxial(params, strain)
    scaled = mechanics.simulate_uniaxial(scaled_moduli(params, factor), strain)
    np.testing.assert_allclose(scaled, factor * base, rtol=1e-10, atol=1e-14)


def test_generator_is_deterministic_by_seed():
    params = mechanics.presets.load("85-00")
    kwargs = dict(height_mm=26.32, diameter_mm=25.62)
    a = synthetic_test(params, [0.09, 0.05], rng=noise_rng(1, "x"), **kwargs)
    b = synthetic_test(params, [0.09, 0.05], rng=noise_rng(1, "x"), **kwargs)
    c = synthetic_test(params, [0.09, 0.05], rng=noise_rng(2, "x"), **kwargs)
    np.testing.assert_array_equal(a["force_N"], b["force_N"])
    assert not np.array_equal(a["force_N"], c["force_N"])


def test_platens_never_pull_and_unloading_record_stops():
    params = mechanics.presets.load("85-15")
    data = synthetic_test(
        params, [0.16, 0.0], height_mm=26.55, diameter_mm=25.54, stop_when_unloaded=True
    )
    assert data["stress_MPa"].min() == 0.0
    assert data["strain_1"][-1] > 0.01  # cut after the specimen is stress free
    assert data["time_s"][1] == pytest.approx(0.1)  # 10 Hz


def test_mts_round_trip_recovers_the_truth(tmp_path):
    """Generator → MTS export (kN, machine sign) → reader → nominal curve = model truth."""
    params = mechanics.presets.load("85-30")
    height, diameter = 26.08, 25.56
    quiet = SyntheticSettings(force_noise_N=0.0, displacement_noise_mm=0.0)
    data = synthetic_test(
        params, [0.09, 0.06] * 3, height_mm=height, diameter_mm=diameter, settings=quiet
    )
    path = tmp_path / "test.csv"
    write_mts_csv(path, data["time_s"], data["displacement_mm"], data["force_N"])
    curve = to_nominal(read_test_file(path), height, diameter)
    np.testing.assert_allclose(curve["strain_1"], data["strain_1"], atol=1e-9)
    np.testing.assert_allclose(curve["stress_MPa"], data["stress_MPa"], atol=1e-8)
    cycles = cyclic.reduce_cycles(curve["strain_1"], curve["stress_MPa"], 0.09, 0.06)
    assert len(cycles) == 3


@pytest.mark.parametrize("preset", ["85-00", "85-15", "85-30"])
def test_toe_of_every_preset_is_found_near_the_truth(preset):
    """The mating offset is recovered for monotonic tests to 30 %, including 85-30 whose
    response keeps steepening (the search stays in the initial region)."""
    data = synthetic_test(mechanics.presets.load(preset), [0.30], height_mm=26.0, diameter_mm=25.5)
    offset = cyclic.detect_toe(data["strain_1"], data["stress_MPa"])
    # the tangent construction sits below eps_o on a concave first loading (Ch. 4.1)
    assert 0.006 < offset <= 0.0125
