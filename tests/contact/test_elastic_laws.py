"""Hertz, nonlocal formulation, radius correction, impingement and similarity solution."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contact.hertz import effective_modulus, geometric_factor, hertz_force, hertz_radius
from contact.impingement import impingement_angle, is_impinged
from contact.nonlocal_contact import nonlocal_compliance, nonlocal_displacement, nonlocal_force
from contact.radius_correction import (
    boundary_angle,
    critical_angle,
    effective_radius,
    local_radial_compliance,
    nonlocal_radial_compliance,
    nonlocal_radial_compliance_exact,
    nonlocal_radial_compliance_pi,
)
from contact.similarity import (
    ideally_plastic_force,
    ideally_plastic_hardness,
    plastic_law_coefficient,
    similarity_c2,
    similarity_force,
    similarity_k,
    similarity_radius,
)


def test_hertz_radius_and_force_are_consistent_with_mean_pressure():
    E_star, A = effective_modulus(1.85, 0.48, np.inf, 0.3), geometric_factor(10.0, np.inf)
    g = np.linspace(0.0, 1.0, 6)
    a, P = hertz_radius(g, A), hertz_force(g, E_star, A)
    np.testing.assert_allclose(a**2, g / A)
    # Hertz mean pressure P / (pi a^2) = 4 E* a A / (3 pi)
    np.testing.assert_allclose(P[1:] / (np.pi * a[1:] ** 2), 4 * E_star * a[1:] * A / (3 * np.pi))
    assert hertz_force(-1.0, E_star, A) == 0.0


def test_nonlocal_compliance_of_the_opposite_contact():
    E, nu, R = 1.85, 0.48, 10.0
    expected = (1 + nu) * (3 - 2 * nu) / (4 * np.pi * R * E)  # Eq. 2.18 at theta = pi
    np.testing.assert_allclose(nonlocal_compliance(np.pi, E, nu, R), expected)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 0.49), st.floats(0.1, 3.0), st.floats(0.0, 2.0))
def test_opposite_force_stiffens_and_sums_linearly(nu, P_other, gamma):
    E, R = 5.0, 2.0
    E_star, A = effective_modulus(E, nu, E, nu), geometric_factor(R, R)
    forces = np.array([P_other, 2 * P_other])
    theta = np.array([np.pi, np.pi])
    g_nl = nonlocal_displacement(forces, theta, E, nu, R)
    np.testing.assert_allclose(g_nl, 3 * P_other * nonlocal_compliance(np.pi, E, nu, R))
    assert g_nl > 0
    assert nonlocal_force(gamma, g_nl, E_star, A) >= hertz_force(gamma, E_star, A)
    np.testing.assert_allclose(
        nonlocal_force(gamma, 0.0, E_star, A), hertz_force(gamma, E_star, A)
    )


def test_local_radial_compliance_is_tatara_displacement_at_the_boundary():
    E, nu, R, a = 1.85, 0.48, 10.0, 3.0
    # Eq. 2.4 at r = a, per unit force
    u = (
        (1 + nu)
        / (4 * np.pi * E * a)
        * (
            a / (np.sqrt(2) * R) * np.sqrt(1 + np.sqrt(1 - a**2 / R**2))
            - 2 * (1 - 2 * nu) * (1 - np.sqrt(1 - np.sqrt(1 - a**2 / R**2)) / np.sqrt(2))
        )
    )
    np.testing.assert_allclose(local_radial_compliance(a, E, nu, R), u)


def test_boundary_angle_is_the_spherical_distance():
    R, a, theta = 1.0, 0.4, 2.0
    alpha = np.arcsin(a / R)
    phi = np.linspace(0.0, 2.0 * np.pi, 9)
    c = np.array([np.cos(theta), 0.0, np.sin(theta)])  # contact centre
    e1 = np.array([-np.sin(theta), 0.0, np.cos(theta)])
    e2 = np.array([0.0, 1.0, 0.0])
    force = np.array([1.0, 0.0, 0.0])
    # boundary point at angular position phi, measured so that phi = 0 is nearest the force
    Q = np.cos(alpha) * c[:, None] + np.sin(alpha) * (
        -np.cos(phi) * e1[:, None] + np.sin(phi) * e2[:, None]
    )
    beta = np.arccos(np.clip(force @ Q, -1, 1))
    np.testing.assert_allclose(boundary_angle(phi, theta, a, R), beta, atol=1e-12)


@pytest.mark.parametrize("nu", [0.15, 0.3, 0.45])
@pytest.mark.parametrize("x", [0.25, 0.5, 0.75])
def test_exact_quadrature_at_opposite_force_equals_eq_2_13(nu, x):
    exact = nonlocal_radial_compliance_exact(np.pi, x, 1.0, nu, 1.0)
    np.testing.assert_allclose(exact, nonlocal_radial_compliance_pi(x, 1.0, nu, 1.0), rtol=1e-12)


@pytest.mark.parametrize("nu", [0.15, 0.3, 0.45])
def test_quadrature_has_the_small_contact_expansion_eq_2_11(nu):
    theta = np.array([0.8, 1.5, 2.3])
    x = 1e-4
    exact = nonlocal_radial_compliance_exact(theta, x, 1.0, nu, 1.0)
    f = np.cos(theta / 2) ** 2 * (4 * nu - 3 - np.cos(theta)) / np.sin(theta / 2)
    np.testing.assert_allclose(exact / x, (1 + nu) / (16 * np.pi) * f, rtol=1e-3)


@pytest.mark.parametrize("nu", [0.15, 0.3, 0.45])
@pytest.mark.parametrize("x", [0.25, 0.5, 0.75])
def test_piecewise_closed_form_tracks_quadrature(nu, x):
    # Fig. 2.4: the approximation follows the numerical solution except close to the lower
    # bound theta = asin(a/R), where the boundary runs into the force and the exact value
    # diverges.  Away from it the error in E R / m^NL is that of a truncated expansion in a/R:
    # 0.002-0.003 at a/R = 0.25, up to 0.02 at a/R = 0.75 (below 0.06 (a/R)^2).
    theta_low = np.arcsin(x)
    theta = np.linspace(theta_low + 0.4 * (np.pi - theta_low), np.pi, 40)
    exact = nonlocal_radial_compliance_exact(theta, x, 1.0, nu, 1.0, n_phi=512)
    approx = nonlocal_radial_compliance(theta, x, 1.0, nu, 1.0)
    assert np.max(np.abs(exact - approx)) < 0.06 * x**2
    theta_c = critical_angle(x, 1.0, nu, 1.0)
    eps = 1e-9
    assert abs(nonlocal_radial_compliance(theta_c - eps, x, 1.0, nu, 1.0)) < 1e-8
    assert abs(nonlocal_radial_compliance(theta_c + eps, x, 1.0, nu, 1.0)) < 1e-8


def test_effective_radius_of_a_symmetric_pair():
    # two equal spheres pressed by their opposite neighbours (simple compression): each of the
    # two particles contributes its own local and nonlocal displacement, averaged by 1/2
    E, nu, R, a, P = 1.85, 0.48, 10.0, 4.0, 2.0
    u_l = local_radial_compliance(a, E, nu, R)
    u_nl = nonlocal_radial_compliance(np.pi, a, E, nu, R)
    a_prime = effective_radius(a, P, 2 * u_l, np.array([P, P]), np.array([u_nl, u_nl]))
    np.testing.assert_allclose(a_prime, a + P * (u_l + u_nl))


def test_impingement_of_two_orthogonal_contacts():
    R, gamma = 1.0, 0.4
    a = R - gamma / 2  # each disc reaches 45 degrees from its normal
    np.testing.assert_allclose(impingement_angle(a, gamma, a, gamma, R), np.pi / 2)
    assert is_impinged(np.pi / 2 - 1e-9, a, gamma, a, gamma, R)
    assert not is_impinged(np.pi / 2 + 1e-9, a, gamma, a, gamma, R)


def test_similarity_solution_and_its_ideally_plastic_limit():
    np.testing.assert_allclose(np.sqrt(2 * similarity_c2(np.inf)), 1.6911, atol=1e-4)
    np.testing.assert_allclose(similarity_k(np.inf), 3.0)
    sigma_y, A, g = 20.5, 0.2, np.linspace(0.0, 0.5, 6)
    a = similarity_radius(g, np.inf, A)
    P = similarity_force(g, np.inf, sigma_y, sigma_y, A)
    np.testing.assert_allclose(P, ideally_plastic_force(a, sigma_y))
    np.testing.assert_allclose(P[1:] / (np.pi * a[1:] ** 2 * sigma_y), ideally_plastic_hardness())
    # large finite m converges to the limit; equal strengths combine to 2^(-1/m) kappa
    m = 1e6
    np.testing.assert_allclose(similarity_force(g, m, sigma_y, sigma_y, A), P, rtol=1e-5)
    eta = plastic_law_coefficient(4.167, 20.5, 20.5, A)
    np.testing.assert_allclose(
        eta, np.pi * 3 * 6 ** (-1 / 4.167) * A ** (1 / 4.167) * 20.5 * 2 ** (-1 / 4.167)
    )
