"""The strain-level rule for cyclic tests (thesis Ch. 4.3, Table 4.6)."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.cyclic import recommend_strain_levels


@pytest.mark.parametrize(
    ("ultimate", "residual", "eps_max", "eps_min"),
    [
        ([0.1014, 0.1200], 0.01, 0.09, 0.05),  # 85-00-01/02, residual 1 %: 9 %, chosen 5 %
        ([0.1998, 0.1918], 0.02, 0.16, 0.08),  # 85-15-01/02, residual 2 %: 16 %, chosen 8 %
    ],
)
def test_table_4_6(ultimate, residual, eps_max, eps_min):
    result = recommend_strain_levels(ultimate, residual_strain=residual)
    assert result["mean_ultimate_strain"] == pytest.approx(sum(ultimate) / 2, abs=1e-15)
    assert result["strain_max"] == pytest.approx(eps_max, abs=1e-15)
    assert result["strain_min_upper_bound"] == pytest.approx(2 * eps_max / 3, abs=1e-15)
    assert result["strain_min_lower_bound"] == residual
    assert result["strain_min"] == pytest.approx(eps_min, abs=1e-15)
    assert result["feasible"] is True
    # without a residual strain the suggestion is the same (the lower bound is not active)
    assert recommend_strain_levels(ultimate)["strain_min"] == pytest.approx(eps_min, abs=1e-15)


@pytest.mark.parametrize(
    ("eps_max", "residual", "eps_min"),
    [
        (0.09, 0.058, 0.06),  # 85-30-05: residual slightly below the 6 % bound -> 6 %-9 %
        (0.15, 0.098, 0.10),  # 85-30-04: slightly below 10 % -> 10 %-15 %
        (0.30, 0.205, None),  # 85-30-03: slightly above the 20 % bound: infeasible
    ],
)
def test_85_30_levels_from_the_maximum_strain(eps_max, residual, eps_min):
    result = recommend_strain_levels(strain_max=eps_max, residual_strain=residual)
    assert result["mean_ultimate_strain"] is None
    assert result["feasible"] is (eps_min is not None)
    if eps_min is None:
        assert result["strain_min"] is None
    else:
        assert result["strain_min"] == pytest.approx(eps_min, abs=1e-15)


def test_nearest_percent_rounds_halves_up_and_config_fraction():
    # 0.8 x 0.10625 = 8.5 % exactly in decimal, 8.4999... in binary: rounds to 9 %
    assert recommend_strain_levels([0.10625])["strain_max"] == pytest.approx(0.09)
    assert recommend_strain_levels([0.10624])["strain_max"] == pytest.approx(0.08)
    # config.yaml writes 2/3 as 0.6667: the whole-percent bounds are the same
    result = recommend_strain_levels([0.1014, 0.12], min_fraction=0.6667)
    assert result["strain_min"] == pytest.approx(0.05)
    assert recommend_strain_levels([0.15], ultimate_fraction=1.0)["strain_max"] == 0.15


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (([10.14, 12.0],), {}, "fraction"),
        (([],), {}, "non-empty"),
        ((None,), {}, "ultimate_strains"),
        (([0.1, math.nan],), {}, "ultimate_strains"),
        (([0.1],), {"strain_max": 0.09}, "not both"),
        (([0.1],), {"residual_strain": 0.2}, "residual_strain"),
        (([0.1],), {"min_fraction": 1.5}, "min_fraction"),
        (([0.1],), {"ultimate_fraction": 0.0}, "ultimate_fraction"),
        (([0.005],), {}, "rounds to 0 %"),
    ],
)
def test_errors(args, kwargs, match):
    with pytest.raises(InputError, match=match):
        recommend_strain_levels(*args, **kwargs)


@given(
    st.lists(st.floats(0.02, 0.4), min_size=1, max_size=4),
    st.floats(0.0, 1.0),
)
def test_rule_invariants(ultimate, residual_fraction):
    first = recommend_strain_levels(ultimate)
    eps_max = first["strain_max"]
    # the maximum level is the whole percent nearest to 0.8 x mean
    assert round(100 * eps_max, 9) == round(100 * eps_max)
    assert abs(eps_max - 0.8 * sum(ultimate) / len(ultimate)) <= 0.005 + 1e-12
    residual = residual_fraction * eps_max * 0.999
    result = recommend_strain_levels(ultimate, residual_strain=residual)
    if result["feasible"]:
        eps_min = result["strain_min"]
        assert round(100 * eps_min, 9) == round(100 * eps_min)
        assert residual < eps_min <= result["strain_min_upper_bound"] + 1e-12
        assert eps_min < eps_max
    else:
        # no whole percent strictly above the residual strain and within 2/3 eps_max
        assert math.floor(round(100 * residual, 9)) + 1 > 100 * 2 * eps_max / 3 + 1e-9
