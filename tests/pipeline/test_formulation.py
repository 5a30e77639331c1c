"""Mass fractions and the mass balance of Table 4.7 (thesis Ch. 4.2.1, 4.5)."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.formulation import (
    THESIS_DENSITIES_G_CM3,
    mass_fractions,
    specimen_volume,
    volume_fractions,
)

# Table 4.7: weight (g), volume (cm³), formulation and the "Measured VF (%)" column.
TABLE_4_7 = {
    "85-00-05": (
        15.7524,
        13.6560,
        (0.85, 0.00),
        {"porosity": 19.2480, "binder": 19.0790, "sucrose": 61.6729},
    ),
    "85-15-05": (
        18.9840,
        13.9674,
        (0.85, 0.15),
        {"porosity": 9.3428, "binder": 22.4780, "sucrose": 61.7609, "aluminium": 6.4183},
    ),
    "85-30-07": (
        20.0892,
        13.5762,
        (0.85, 0.30),
        {"porosity": 6.1790, "binder": 24.4719, "sucrose": 55.3738, "aluminium": 13.9753},
    ),
}

PRINTED = 0.5e-4  # half a unit of the 4th decimal printed in Table 4.7


def measured_percent(weight, volume, formulation):
    vf = volume_fractions(weight, volume, mass_fractions(*formulation), THESIS_DENSITIES_G_CM3)
    return {k: 100.0 * v for k, v in vf.items()}


@pytest.mark.parametrize(
    ("solids", "additive", "expected"),
    [
        (0.85, 0.00, {"binder": 0.15, "sucrose": 0.85, "aluminium": 0.0}),
        (0.85, 0.15, {"binder": 0.15, "sucrose": 0.7225, "aluminium": 0.1275}),
        (0.85, 0.30, {"binder": 0.15, "sucrose": 0.595, "aluminium": 0.255}),
    ],
)
def test_mass_fractions_of_the_thesis_formulations(solids, additive, expected):
    result = mass_fractions(solids, additive)
    assert list(result) == ["binder", "sucrose", "aluminium"]
    for phase, value in expected.items():
        assert result[phase] == pytest.approx(value, abs=1e-15)


@pytest.mark.parametrize("bad", [-0.01, 1.01, math.nan, math.inf])
@pytest.mark.parametrize("argument", ["solids_loading", "additive_content"])
def test_mass_fractions_rejects_values_outside_0_1(argument, bad):
    kwargs = {"solids_loading": 0.85, "additive_content": 0.15, argument: bad}
    with pytest.raises(ValueError, match=argument):
        mass_fractions(**kwargs)


def test_table_4_7_85_30_07_to_1e4_points():
    weight, volume, formulation, printed = TABLE_4_7["85-30-07"]
    result = measured_percent(weight, volume, formulation)
    for phase, value in printed.items():
        assert result[phase] == pytest.approx(value, abs=1e-4)


def test_table_4_7_85_15_05_within_the_rounding_of_its_inputs():
    weight, volume, formulation, printed = TABLE_4_7["85-15-05"]
    result = measured_percent(weight, volume, formulation)
    # W and V are printed to 4 decimals: a relative error up to PRINTED/W + PRINTED/V in
    # every solid fraction (and in the solids total that sets the porosity).
    rel = PRINTED / weight + PRINTED / volume
    for phase, value in printed.items():
        solid = 100.0 - value if phase == "porosity" else value
        assert abs(result[phase] - value) <= solid * rel + PRINTED
    # a volume that prints as 13.9674 reproduces every printed digit
    assert round(13.96737, 4) == volume
    exact = measured_percent(weight, 13.96737, formulation)
    for phase, value in printed.items():
        assert exact[phase] == pytest.approx(value, abs=1e-4)


def test_table_4_7_85_00_05_printed_row_has_a_typo():
    weight, volume, formulation, printed = TABLE_4_7["85-00-05"]
    result = measured_percent(weight, volume, formulation)
    for phase, value in printed.items():
        assert result[phase] == pytest.approx(value, abs=0.01)
    # ... but not to the printed precision, and not within the rounding of its inputs
    assert abs(result["binder"] - printed["binder"]) > 1e-3
    # binder and sucrose are high by the same factor, i.e. the weight (or 1/volume) is off
    ratios = [printed[p] / result[p] for p in ("binder", "sucrose")]
    assert ratios[0] == pytest.approx(ratios[1], rel=1e-5)
    assert ratios[0] == pytest.approx(1.000114, abs=5e-6)
    # the printed weight with two digits transposed reproduces the row to 1e-4 points
    fixed = measured_percent(15.7542, volume, formulation)
    for phase, value in printed.items():
        assert fixed[phase] == pytest.approx(value, abs=1e-4)


def test_zero_fraction_phase_needs_no_density():
    densities = {"binder": 0.907, "sucrose": 1.59}
    result = volume_fractions(15.0, 13.0, mass_fractions(0.85, 0.0), densities)
    assert result["aluminium"] == 0.0
    assert list(result) == ["porosity", "binder", "sucrose", "aluminium"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"weight_g": 0.0}, "weight_g"),
        ({"weight_g": -1.0}, "weight_g"),
        ({"volume_cm3": 0.0}, "volume_cm3"),
        ({"volume_cm3": math.nan}, "volume_cm3"),
        ({"mass_fractions": {"binder": 0.2, "sucrose": 0.7}}, "summing to 1"),
        ({"mass_fractions": {"binder": 1.1, "sucrose": -0.1}}, "non-negative"),
        ({"densities": {"binder": 0.907, "sucrose": 1.59}}, "missing the density.*aluminium"),
        ({"densities": {"binder": 0.907, "sucrose": 0.0, "aluminium": 2.7}}, "sucrose"),
        ({"volume_cm3": 5.0}, "physically impossible"),
    ],
)
def test_volume_fractions_errors(kwargs, match):
    arguments = {
        "weight_g": 18.984,
        "volume_cm3": 13.9674,
        "mass_fractions": mass_fractions(0.85, 0.15),
        "densities": THESIS_DENSITIES_G_CM3,
        **kwargs,
    }
    with pytest.raises(ValueError, match=match):
        volume_fractions(**arguments)


def test_specimen_volume_of_a_cylinder():
    # a shrink-wrapped cylinder of radius r: V_VOI = pi r^2 h_VOI, so V = pi r^2 h
    radius_mm, height_mm, h_voi_mm = 12.81, 27.38, 9.54
    v_voi = math.pi * radius_mm**2 * h_voi_mm
    expected_cm3 = math.pi * radius_mm**2 * height_mm / 1000.0
    assert specimen_volume(v_voi, height_mm, h_voi_mm) == pytest.approx(expected_cm3, rel=1e-14)
    assert specimen_volume(v_voi, height_mm) == pytest.approx(expected_cm3, rel=1e-14)
    with pytest.raises(ValueError, match="h_voi_mm"):
        specimen_volume(v_voi, height_mm, 0.0)


fractions01 = st.floats(0.0, 1.0, allow_nan=False)
densities = st.fixed_dictionaries(
    {p: st.floats(0.5, 10.0) for p in ("binder", "sucrose", "aluminium")}
)


@given(fractions01, fractions01)
def test_mass_fractions_sum_to_one_and_are_fractions(solids, additive):
    result = mass_fractions(solids, additive)
    assert math.fsum(result.values()) == pytest.approx(1.0, abs=1e-15)
    assert all(0.0 <= v <= 1.0 for v in result.values())
    assert result["aluminium"] + result["sucrose"] == pytest.approx(solids, abs=1e-15)


@given(
    st.floats(0.5, 0.95),
    fractions01,
    densities,
    st.floats(0.0, 0.5),
    st.floats(1e-3, 1e3),
    st.floats(1e-3, 1e3),
)
def test_volume_fractions_recover_a_known_porosity(solids, additive, rho, porosity, v, scale):
    # build a specimen of known porosity: the solids fill (1 - porosity) V
    w = mass_fractions(solids, additive)
    specific_volume = sum(w[p] / rho[p] for p in w)  # cm³ per g of mixture
    weight = (1.0 - porosity) * v / specific_volume
    result = volume_fractions(weight, v, w, rho)
    assert result["porosity"] == pytest.approx(porosity, abs=1e-12)
    assert math.fsum(result.values()) == pytest.approx(1.0, abs=1e-12)
    assert all(0.0 <= x <= 1.0 for x in result.values())
    # the ratio of phase volumes is that of w/rho
    for p in w:
        assert result[p] == pytest.approx(weight * w[p] / rho[p] / v, rel=1e-12)
    # scaling weight and volume together changes nothing
    scaled = volume_fractions(scale * weight, scale * v, w, rho)
    for k, x in result.items():
        assert scaled[k] == pytest.approx(x, abs=1e-12)
