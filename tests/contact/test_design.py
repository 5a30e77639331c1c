"""Space-filling design (Ch. 3.2): bounds, Eq. 3.9, balance, MaxPro (Eq. 3.10)."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import qmc

from contact._table_3_2 import TABLE_3_2
from contact.design import (
    CONSISTENCY_TOL,
    TABLE_3_1,
    DesignBounds,
    consistency_residual,
    maxpro_criterion,
    space_filling_design,
    unit_coordinates,
)


@pytest.fixture(scope="module")
def design():
    return space_filling_design(30, seed=1, starts=1)


def _inside(values, bounds):
    return np.all((values >= bounds[0]) & (values <= bounds[1]))


def test_design_respects_table_3_1_and_eq_3_9(design):
    for name in ("E", "sigma_y", "nu", "ratio"):
        assert _inside(getattr(design, name), getattr(TABLE_3_1, name)), name
    assert np.all(consistency_residual(design.E, design.sigma_y, design.ratio) < CONSISTENCY_TOL)
    assert np.all((design.unit >= 0) & (design.unit <= 1))
    np.testing.assert_allclose(
        design.unit, unit_coordinates(design.E, design.sigma_y, design.nu, design.ratio)
    )
    np.testing.assert_allclose(design.lam, design.E / ((1 - design.nu**2) * design.sigma_y))
    assert np.all(design.lam >= 100.0)


def test_active_ratio_bounds_are_respected():
    bounds = DesignBounds(ratio=(500.0, 1000.0))
    d = space_filling_design(12, seed=3, starts=1, bounds=bounds)
    assert _inside(d.E / d.sigma_y, bounds.ratio)
    assert _inside(d.sigma_y, bounds.sigma_y) and _inside(d.E, bounds.E)


@pytest.mark.parametrize(("n", "counts"), [(30, (10, 10, 10)), (13, (5, 4, 4))])
def test_design_is_balanced_over_loadings(n, counts):
    d = space_filling_design(n, seed=2, starts=1, sweeps=3)
    assert len(d) == n
    assert tuple(int(np.sum(d.loading == lc)) for lc in ("SC", "DC", "HC")) == counts


def _random_lhs_design(n, rng):
    """A Latin hypercube in (E, nu, E/sigma_y) made feasible by clipping sigma_y."""
    u = qmc.LatinHypercube(d=3, seed=rng).random(n)
    b = TABLE_3_1
    E = b.E[0] + u[:, 0] * (b.E[1] - b.E[0])
    nu = b.nu[0] + u[:, 1] * (b.nu[1] - b.nu[0])
    sigma_y = np.clip(E / (b.ratio[0] + u[:, 2] * (b.ratio[1] - b.ratio[0])), *b.sigma_y)
    return unit_coordinates(E, sigma_y, nu, E / sigma_y)


def test_optimised_maxpro_beats_random_latin_hypercubes(design):
    rng = np.random.default_rng(7)
    random = [maxpro_criterion(_random_lhs_design(30, rng)) for _ in range(20)]
    assert design.criterion < 0.01 * min(random)
    assert design.criterion == maxpro_criterion(design.unit)


def test_optimised_maxpro_beats_the_thesis_design():
    # Table 3.2 came from JMP's Fast Flexible Filling; a direct MaxPro optimum is better
    rows = np.array([r[1:] for r in TABLE_3_2])
    thesis = maxpro_criterion(unit_coordinates(rows[:, 0], rows[:, 2], rows[:, 1], rows[:, 3]))
    assert space_filling_design(51, seed=0, starts=1).criterion < thesis


def test_table_3_2_satisfies_eq_3_9_and_table_3_1():
    rows = np.array([r[1:] for r in TABLE_3_2])
    E, nu, sigma_y, ratio = rows.T
    # Table 3.2 rounds E/sigma_y to 0.01 and sigma_y to 0.01 MPa: well within TOL = 0.5 %
    assert np.all(consistency_residual(E, sigma_y, ratio) < CONSISTENCY_TOL)
    assert np.all(consistency_residual(E, sigma_y, 1.01 * ratio) > CONSISTENCY_TOL)
    for name, v in (("E", E), ("sigma_y", sigma_y), ("nu", nu), ("ratio", ratio)):
        assert _inside(v, getattr(TABLE_3_1, name)), name


def test_maxpro_criterion_matches_its_definition():
    rng = np.random.default_rng(0)
    x = rng.random((9, 4))
    levels = rng.integers(0, 3, 9)
    brute = sum(1.0 / np.prod((x[i] - x[j]) ** 2) for i, j in itertools.combinations(range(9), 2))
    np.testing.assert_allclose(maxpro_criterion(x), brute, rtol=1e-12)
    sliced = brute + sum(maxpro_criterion(x[levels == lv]) for lv in range(3))
    np.testing.assert_allclose(maxpro_criterion(x, levels), sliced, rtol=1e-12)
    x[3, 2] = x[5, 2]  # a shared coordinate: the projection collapses
    assert maxpro_criterion(x) == np.inf


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 12))
def test_maxpro_is_invariant_to_point_order_and_reflection(seed, n):
    rng = np.random.default_rng(seed)
    x = rng.random((n, 4))
    c = maxpro_criterion(x)
    np.testing.assert_allclose(maxpro_criterion(x[rng.permutation(n)]), c, rtol=1e-10)
    np.testing.assert_allclose(maxpro_criterion(1.0 - x), c, rtol=1e-10)
    # halving the spread of one variable multiplies every pair term by 4
    y = x.copy()
    y[:, 1] *= 0.5
    np.testing.assert_allclose(maxpro_criterion(y), 4.0 * c, rtol=1e-10)


def test_design_is_reproducible_per_seed():
    a = space_filling_design(9, seed=5, starts=1, sweeps=2)
    b = space_filling_design(9, seed=5, starts=1, sweeps=2)
    c = space_filling_design(9, seed=6, starts=1, sweeps=2)
    np.testing.assert_array_equal(a.E, b.E)
    np.testing.assert_array_equal(a.loading, b.loading)
    assert not np.array_equal(a.E, c.E)


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="n >= 2"):
        space_filling_design(1)
    with pytest.raises(ValueError, match="distinct"):
        space_filling_design(6, loadings=("SC", "SC"))
    with pytest.raises(ValueError, match="bounds.nu"):
        DesignBounds(nu=(0.2, 0.5))
    with pytest.raises(ValueError, match="bounds.E"):
        DesignBounds(E=(5.0, 1.0))
    with pytest.raises(ValueError, match="admit no material"):
        space_filling_design(6, bounds=DesignBounds(E=(10.0, 20.0), ratio=(100.0, 200.0)))
