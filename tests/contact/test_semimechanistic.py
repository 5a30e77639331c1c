"""Semi-mechanistic law (Ch. 3.4-3.6, Appendices C-E): certified values, limits, C¹."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from contact.hertz import effective_modulus, hertz_force, hertz_radius
from contact.semimechanistic import (
    REGIMES,
    SemiMechanisticLaw,
    inverse_density,
    minimum_hardness_displacement,
    minimum_lambda,
    radius_coefficients,
    secondary_density_product,
    secondary_displacement,
    zero_porosity_limit,
)

LAM_MIN = minimum_lambda()


def law(lam, nu, loading, R=10.0, sigma_y=2.0):
    return SemiMechanisticLaw(lam * (1 - nu**2) * sigma_y, nu, sigma_y, R, loading)


def test_minimum_lambda_is_the_root_of_c2_equal_one():
    assert abs(LAM_MIN - 22.08) < 0.02
    np.testing.assert_allclose(law(LAM_MIN, 0.3, "SC").c2, 1.0, rtol=1e-9)

    # Eq. 3.29 with its rounded constants gives the same root
    def f(x):
        log_term = np.log(0.0372 * 4 * x**2 * (np.exp(0.7073 / x**0.6547) - 1))
        return 0.1774 * log_term / (np.tanh(0.6746 * x**0.0829) - 0.3547) - 1

    assert abs(brentq(f, 10, 100) - LAM_MIN) < 0.01


def test_below_minimum_lambda_is_rejected():
    with pytest.raises(ValueError, match="lambda_min"):
        law(0.99 * LAM_MIN, 0.3, "DC")
    with pytest.raises(ValueError, match="loading"):
        law(100.0, 0.3, "XX")


@pytest.mark.parametrize(
    ("loading", "limits"), [("DC", (-31.76, -121.70)), ("HC", (-300.49, -1191.71))]
)
def test_table_d1_discriminant_limits(loading, limits):
    D1, D3, D5 = radius_coefficients(1e15, loading)
    np.testing.assert_allclose(D3**2 - 4 * D1 * D5, limits[0], atol=0.005)
    np.testing.assert_allclose(9 * D3**2 - 20 * D1 * D5, limits[1], atol=0.005)


def test_zero_porosity_limits():
    assert round(zero_porosity_limit("DC"), 3) == 0.476
    assert round(zero_porosity_limit("HC"), 3) == 0.194
    R = 3.0
    for loading in ("DC", "HC"):
        g = 2 * R * zero_porosity_limit(loading)
        np.testing.assert_allclose(inverse_density(g, R, loading), 1.0)  # V_voro = V_particle


@settings(max_examples=30, deadline=None)
@given(st.floats(LAM_MIN, 6000.0), st.sampled_from(["DC", "HC"]))
def test_quintic_root_satisfies_density_condition(lam, loading):
    R, Gamma = 10.0, 0.0593
    D1, D3, D5 = radius_coefficients(lam, loading)
    A, B = 2 / R, 2 / R**3

    def density_product(g):  # Eq. 3.33 with Table 3.5 and Eq. 3.17
        a = D1 * A**-0.5 * g**0.5 - D3 * B / A**2.5 * g**1.5 + D5 * B**2 / A**4.5 * g**2.5
        h = R - g / 2
        if loading == "DC":
            v_voro, v_contact, face = 8 * R**2 * h, 4 / 3 * R**2 * h, 4 * R**2
        else:
            v_voro, v_contact, face = 8 * h**3, 4 / 3 * h**3, 4 * h**2
        return (4 / 3 * np.pi * R**3 / v_voro) * (v_contact / v_voro) * (np.pi * a**2 / face)

    g_min = minimum_hardness_displacement(lam, R, loading)
    np.testing.assert_allclose(density_product(g_min), Gamma, rtol=1e-9)
    assert g_min == pytest.approx(brentq(lambda g: density_product(g) - Gamma, 1e-9, R), rel=1e-9)


BOUNDARY_REGIMES = [
    ("elastic", "elasto-plastic", "gamma_y"),
    ("elasto-plastic", "fully plastic", "gamma_h_max"),
    ("fully plastic", "low compressibility", "gamma_h_min"),
    ("low compressibility", "elastic volumetric", "gamma_zp"),
]


@settings(max_examples=60, deadline=None)
@given(
    st.floats(LAM_MIN, 6000.0, exclude_min=True),
    st.floats(0.05, 0.49),
    st.sampled_from(["SC", "DC", "HC"]),
)
def test_hardness_is_c1_at_every_regime_boundary(lam, nu, loading):
    L = law(lam, nu, loading)
    pairs = BOUNDARY_REGIMES[:2] if loading == "SC" else BOUNDARY_REGIMES
    for left, right, name in pairs:
        g = getattr(L, name)
        H_l, dH_l = L.branch(left, g)
        H_r, dH_r = L.branch(right, g)
        np.testing.assert_allclose(H_l, H_r, rtol=1e-9, err_msg=f"{name} value")
        scale = max(abs(dH_l), abs(dH_r), 1.0 / (2 * L.R))
        assert abs(dH_l - dH_r) <= 1e-7 * scale, f"{name} slope {dH_l} vs {dH_r}"
    # the regimes appear in order along gamma
    g = np.linspace(0.0, 2 * L.R, 2001)[1:-1]
    index = np.array([REGIMES.index(r) for r in L.regime(g)])
    assert np.all(np.diff(index) >= 0)
    assert index.max() == (2 if loading == "SC" else 4)


def test_elastic_regime_is_hertz():
    E, nu, sigma_y, R = 70000.0, 0.33, 50.0, 10.0
    L = SemiMechanisticLaw(E, nu, sigma_y, R, "DC")
    g = np.linspace(0.1, 1.0, 5) * L.gamma_y
    A = 2 / R
    E_star = effective_modulus(E, nu, E, nu)
    H_hertz = hertz_force(g, E_star, A) / (np.pi * hertz_radius(g, A) ** 2 * sigma_y)
    np.testing.assert_allclose(L.hardness(g), H_hertz)
    np.testing.assert_allclose(L.hardness(L.gamma_y), 1.1)


@pytest.mark.parametrize("loading", ["SC", "DC", "HC"])
def test_force_is_hardness_times_area_and_extrema_are_attained(loading):
    L = law(800.0, 0.3, loading)
    g = np.linspace(0.0, 2 * L.R, 401)
    a, H, P, _ = L.evaluate(g)
    np.testing.assert_allclose(P, H * L.sigma_y * np.pi * a**2)
    np.testing.assert_allclose(L.hardness(L.gamma_h_max), L.h_max)
    np.testing.assert_allclose(L.hardness(L.gamma_h_min), L.h_min)
    if loading == "SC":
        np.testing.assert_allclose(L.h_min, 1.0)  # Eq. 3.36
    else:
        assert min(L.h_min_1, L.h_min_2) <= L.h_min <= max(L.h_min_1, L.h_min_2)
        np.testing.assert_allclose(L.hardness(L.gamma_zp), L.zeta * L.v_el)
    D1, D3, D5 = radius_coefficients(L.lam, loading)
    A, B, gg = 2 / L.R, 2 / L.R**3, g[1:]
    radius = D1 * A**-0.5 * gg**0.5 - D3 * B / A**2.5 * gg**1.5 + D5 * B**2 / A**4.5 * gg**2.5
    np.testing.assert_allclose(a[1:], radius)
    assert np.isnan(L.hardness(2.01 * L.R)) and L.force(-1.0) == 0.0


@pytest.mark.parametrize("loading", ["DC", "HC"])
def test_intermediate_p_matches_slopes_at_the_inflection_points(loading):
    # Eq. 3.40 (with the exponent r the printed equation lost): the confined curve with p_o has
    # the slope of the simple-compression curve at their respective inflection points
    from contact.semimechanistic import inflection_offset

    lam, nu = 1721.55, 0.3
    sc, lc = law(lam, nu, "SC"), law(lam, nu, loading)
    two_R = 2 * sc.R
    g_sc = sc.gamma_h_max + two_R * inflection_offset(sc.s, sc.q, sc.r)
    g_lc = lc.gamma_h_max + two_R * inflection_offset(lc.s, lc.q, lc.r)
    slope_sc = sc.branch("fully plastic", g_sc)[1]
    slope_lc = lc.branch("fully plastic", g_lc)[1] * lc.p_o / lc.p
    np.testing.assert_allclose(slope_lc, slope_sc, rtol=1e-10)


@pytest.mark.parametrize("lam", [200.0, 1721.55, 5000.0])
def test_inflection_approximation_is_near_the_true_inflection(lam):
    L = law(lam, 0.3, "SC")
    x = np.linspace(1e-4, 1.0 - L.gamma_h_max / (2 * L.R), 20001)
    g = L.gamma_h_max + 2 * L.R * x
    slope = L.branch("fully plastic", g)[1]
    x_true = x[np.argmin(slope)]  # steepest descent = inflection
    from contact.semimechanistic import inflection_offset

    x_approx = inflection_offset(L.s, L.q, L.r)
    assert abs(x_approx - x_true) < 0.5 * x_true


def test_secondary_die_contacts():
    L = law(163.08, 0.2251, "DC")
    g = np.linspace(0.0, 2.0, 5)  # mm, up to gamma / 2R = 0.1 for R = 10 mm
    gs = secondary_displacement(g, L.lam)
    assert np.all(np.diff(gs) > 0) and np.all(gs < g + 1e-12)
    a, H, P = L.secondary(g)
    np.testing.assert_allclose(a, L.radius(gs))
    assert np.isnan(L.secondary(2.5)[0])
    # Eq. 3.57 equals the Table 3.5 product with the lateral face 4R(R - gamma/2)
    S, gp, R = 12.0, 3.0, 10.0
    h = R - gp / 2
    direct = (4 / 3 * np.pi * R**3 / (8 * R**2 * h)) * (4 / 3 * R**2 * h / (8 * R**2 * h))
    np.testing.assert_allclose(secondary_density_product(S, gp, R), direct * S / (4 * R * h))


def test_table_3_2_design_constraint_and_figure_lambdas():
    from contact._table_3_2 import TABLE_3_2, extreme_lambda_materials

    for _, E, _, sigma_y, ratio in TABLE_3_2:
        assert abs((E / sigma_y - ratio) / (E / sigma_y)) < 0.005  # Eq. 3.9, TOL = 0.5 %
    figure_lambdas = {"SC": (123.41, 5933.40), "DC": (163.08, 4954.40), "HC": (117.24, 5854.69)}
    for loading, expected in figure_lambdas.items():
        lams = [E / ((1 - nu**2) * s) for E, nu, s in extreme_lambda_materials(loading)]
        np.testing.assert_allclose(lams, expected, rtol=3e-4)
