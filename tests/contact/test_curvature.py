"""Curvature-corrected nonlocal law (Eqs 2.16-2.35, Appendix B) against its definitions."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, special

from contact.curvature import (
    contact_energy,
    contact_force,
    contact_radius,
    corrected_contact,
    curvature_coefficients,
    displacement_from_radius,
    four_term_contact,
    pressure,
    profile_coefficients,
    radius_four_term,
    radius_three_term,
    radius_two_term,
)
from contact.hertz import effective_modulus, geometric_factor, hertz_force, hertz_radius

E_STAR = effective_modulus(1.85, 0.48, 1.85, 0.48)


def polynomial_root(gamma_eff, coeffs):
    """Positive real root a of sum_k A_k a^(2k)/(2k-1) = gamma_eff by numpy.roots."""
    n = len(coeffs)
    poly = np.zeros(2 * n + 1)
    for k in range(1, n + 1):
        poly[2 * n - 2 * k] = coeffs[k - 1] / (2 * k - 1)
    poly[-1] = -gamma_eff
    roots = np.roots(poly)
    real = roots[np.abs(roots.imag) < 1e-8 * np.abs(roots)].real
    return real[real > 0].min()


def test_profile_coefficients_are_the_sphere_taylor_series():
    np.testing.assert_allclose(profile_coefficients(4), [1 / 2, 1 / 8, 1 / 16, 5 / 128])
    x = np.linspace(0.0, 0.6, 7)
    series = np.sum(profile_coefficients(40)[:, None] * x ** (2 * np.arange(1, 41)[:, None]), 0)
    np.testing.assert_allclose(series, 1.0 - np.sqrt(1.0 - x**2), rtol=1e-12, atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(1e-3, 1.0),
    st.floats(0.5, 20.0),
    st.floats(0.5, 20.0),
)
def test_closed_form_radii_are_polynomial_roots(gamma_over_r, R1, R2):
    g = gamma_over_r * min(R1, R2)
    A, B, C, D = curvature_coefficients(R1, R2, 4)
    for closed, coeffs in (
        (radius_two_term(g, A, B), (A, B)),
        (radius_three_term(g, A, B, C), (A, B, C)),
        (radius_four_term(g, A, B, C, D), (A, B, C, D)),
    ):
        root = polynomial_root(g, coeffs)
        np.testing.assert_allclose(closed, root, rtol=1e-6)
        np.testing.assert_allclose(contact_radius(g, np.array(coeffs)), root, rtol=1e-10)


@pytest.mark.parametrize("terms", [1, 2, 3, 4, 5, 6])
def test_radius_solves_the_compatibility_polynomial_down_to_tiny_loads(terms):
    coeffs = curvature_coefficients(10.0, 7.0, terms)
    g = np.geomspace(1e-14, 8.0, 40)
    a = contact_radius(g, coeffs)
    np.testing.assert_allclose(displacement_from_radius(a, coeffs), g, rtol=1e-13)


@pytest.mark.parametrize("terms", [1, 2, 3, 4, 6])
def test_force_closed_form_equals_integral_of_pressure(terms):
    coeffs = curvature_coefficients(10.0, 10.0, terms)
    for a in (0.5, 3.0, 6.0):
        integral, _ = integrate.quad(
            lambda r, a=a: pressure(r, a, coeffs, E_STAR) * 2.0 * np.pi * r,
            0.0,
            a,
            epsabs=0,
            epsrel=1e-12,
        )
        np.testing.assert_allclose(contact_force(a, coeffs, E_STAR), integral, rtol=1e-10)


@pytest.mark.parametrize("terms", [1, 2, 3, 4, 6])
def test_energy_closed_form_equals_integral_of_force_over_displacement(terms):
    coeffs = curvature_coefficients(10.0, 6.0, terms)
    for a in (0.5, 3.0, 5.5):
        gamma = displacement_from_radius(a, coeffs)
        # W = integral of P d(gamma) along the loading path, parametrised by the approach
        integral, _ = integrate.quad(
            lambda g: contact_force(contact_radius(g, coeffs), coeffs, E_STAR),
            0.0,
            float(gamma),
            epsabs=0,
            epsrel=1e-12,
        )
        np.testing.assert_allclose(contact_energy(a, coeffs, E_STAR), integral, rtol=1e-9)
    hertz = curvature_coefficients(10.0, 6.0, 1)
    a = 2.0
    np.testing.assert_allclose(
        contact_energy(a, hertz, E_STAR),
        0.4 * contact_force(a, hertz, E_STAR) * displacement_from_radius(a, hertz),
        rtol=1e-14,
    )


def test_pressure_matches_thesis_expressions():
    R1, R2 = 10.0, 6.0
    A, B, C, D = curvature_coefficients(R1, R2, 4)
    a = 3.0
    r = np.linspace(0.0, a, 13)
    rho2 = (r / a) ** 2
    root = 2.0 * a / np.pi * E_STAR * np.sqrt(1.0 - rho2)
    two = A + 2.0 * a**2 * B / 9.0 * (1.0 + 2.0 * rho2)  # Eq. 2.24
    three = two + a**4 * C / 25.0 * (3.0 + 4.0 * rho2 + 8.0 * rho2**2)  # Eq. 2.28
    four = three + 4.0 * a**6 * D / 245.0 * (5 + 6 * rho2 + 8 * rho2**2 + 16 * rho2**3)  # 2.32
    coeffs = np.array([A, B, C, D])
    for n, expected in ((2, two), (3, three), (4, four)):
        np.testing.assert_allclose(pressure(r, a, coeffs[:n], E_STAR), root * expected, rtol=1e-12)


def boussinesq_displacement(r, a, coeffs, E_star, n=48):
    """w_i + w_j at radius r inside the contact by the polar integral of Eqs 2.22, B.5."""
    # Along q the pressure is sqrt(q1 - q) times a smooth factor (Eq. B.6), so Gauss-Jacobi
    # nodes with weight (1 - x)^(1/2) integrate it to round-off; along omega it is periodic.
    x, wx = special.roots_jacobi(n, 0.5, 0.0)
    t, wt = np.polynomial.legendre.leggauss(n)
    omega, w_omega = np.pi * (t + 1.0), np.pi * wt
    delta = r * np.cos(omega)[:, None]
    q1 = -delta + np.sqrt(a**2 - r**2 + delta**2)  # Eq. B.7
    q = 0.5 * q1 * (1.0 + x)
    s = np.sqrt(np.maximum(r**2 + q**2 + 2.0 * q * delta, 0.0))
    f = pressure(np.minimum(s, a), a, coeffs, E_star) / np.sqrt(1.0 - x)
    inner = 0.5 * q1[:, 0] * (f @ wx)
    return (w_omega @ inner) / (np.pi * E_star)


@pytest.mark.parametrize("terms", [2, 3, 4, 6])
def test_boussinesq_integral_of_pressure_reproduces_corrected_profile(terms):
    R1, R2, a = 10.0, 10.0, 5.0
    coeffs = curvature_coefficients(R1, R2, terms)
    gamma_eff = displacement_from_radius(a, coeffs)
    c = profile_coefficients(terms)
    k = np.arange(1, terms + 1)
    for r in (0.0, 1.3, 2.9, 4.4):
        gap = np.sum(c * coeffs * r ** (2 * k))  # right side of Eq. 2.21
        w = boussinesq_displacement(r, a, coeffs, E_STAR)
        np.testing.assert_allclose(w, gamma_eff - gap, rtol=1e-9)


@pytest.mark.parametrize("terms", [2, 3, 4, 6])
def test_every_correction_reduces_to_hertz(terms):
    R1, R2 = 10.0, 4.0
    coeffs = curvature_coefficients(R1, R2, terms)
    A = geometric_factor(R1, R2)
    g = np.array([1e-8, 1e-6, 1e-4])
    a, P = corrected_contact(g, coeffs, E_STAR)
    err_a = np.abs(a / hertz_radius(g, A) - 1.0)
    err_P = np.abs(P / hertz_force(g, E_STAR, A) - 1.0)
    # relative deviation is O(a^2 / R^2) = O(gamma / R): falls by 100x per 100x in gamma
    assert np.all(err_a < 1.0 * g) and np.all(err_P < 1.0 * g)
    assert err_a[-1] > 10 * err_a[-2] > 100 * err_a[-3] * 0.5


def test_corrections_converge_with_number_of_terms():
    R = 10.0
    g = 0.6 * 2 * R  # gamma / 2R = 0.3 of the equivalent sphere pair
    radii = [contact_radius(g, curvature_coefficients(R, R, n)) for n in range(1, 13)]
    steps = np.abs(np.diff(radii))
    assert np.all(np.diff(steps) < 0.0)
    assert steps[-1] < 1e-3 * steps[0]


def test_compiled_four_term_kernel_matches_closed_form():
    rng = np.random.default_rng(3)
    R1, R2 = rng.uniform(1, 10, 500), rng.uniform(1, 10, 500)
    coeffs = curvature_coefficients(R1, R2, 4)
    g = rng.uniform(-0.1, 2.0, 500) * np.minimum(R1, R2)
    E = rng.uniform(1, 100, 500)
    a, P = four_term_contact(g, *coeffs.T, E)
    a_ref, P_ref = corrected_contact(g, coeffs, E)
    np.testing.assert_allclose(a, a_ref, rtol=1e-13)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12)
    assert np.all(a[g <= 0] == 0.0) and np.all(P[g <= 0] == 0.0)


def test_hertz_compliance_needs_squared_poisson_ratios():
    # Eq. 2.22 uses (1 - nu^2)/E in the Boussinesq kernel, so only the squared form of Eq. 1.1
    # reproduces the curvature-corrected force in its Hertz limit.
    E1, nu1, E2, nu2 = 200.0, 0.3, 70.0, 0.33
    E_star = effective_modulus(E1, nu1, E2, nu2)
    np.testing.assert_allclose(1 / E_star, (1 - nu1**2) / E1 + (1 - nu2**2) / E2)
    coeffs = curvature_coefficients(5.0, 8.0, 4)
    a = 1e-4
    g = displacement_from_radius(a, coeffs)
    P_corrected = contact_force(a, coeffs, E_star)
    np.testing.assert_allclose(P_corrected, hertz_force(g, E_star, coeffs[0]), rtol=1e-7)
    unsquared = 1 / ((1 - nu1) / E1 + (1 - nu2) / E2)
    assert abs(hertz_force(g, unsquared, coeffs[0]) / P_corrected - 1) > 0.2
