"""Sphere between rigid plates (Fig. 2.9): closed laws against their equation and the solver."""

from __future__ import annotations

import numpy as np
import pytest

from contact import simple_compression_curves
from contact.curvature import contact_force, contact_radius, curvature_coefficients
from contact.hertz import effective_modulus, hertz_force
from contact.nonlocal_contact import nonlocal_compliance
from contact.packing import single_particle

RUBBER = {"E": 1.85, "nu": 0.48, "R": 10.0}
STRAIN = np.linspace(0.0, 0.3, 7)


@pytest.fixture(scope="module")
def curves():
    return simple_compression_curves(STRAIN, **RUBBER)


def test_hertz_is_the_closed_form(curves):
    E, nu, R = RUBBER.values()
    expected = hertz_force(2.0 * R * STRAIN, effective_modulus(E, nu, E, nu), 2.0 / R)
    np.testing.assert_allclose(curves["Hertz"]["force"] * np.pi * R**2, expected, rtol=1e-14)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_force_solves_the_nonlocal_law_with_the_opposite_contact(curves, n):
    """P = P_n(gamma + 2 P / n_NL(pi)) (Eqs 2.17-2.18 with the opposite plate at theta = pi)."""
    E, nu, R = RUBBER.values()
    name = "nonlocal" if n == 1 else f"{n}-term"
    P = curves[name]["force"] * np.pi * R**2
    assert P[0] == 0.0 and np.all(P[1:] > 0.0)
    coeffs = curvature_coefficients(R, R, n)
    gamma = 2.0 * R * STRAIN + 2.0 * nonlocal_compliance(np.pi, E, nu, R) * P
    law = contact_force(contact_radius(gamma, coeffs), coeffs, effective_modulus(E, nu, E, nu))
    np.testing.assert_allclose(P, law, rtol=1e-10, atol=1e-12 * P.max())


def test_agrees_with_the_particle_mechanics_solver(curves):
    """The same one-sphere problem solved by contact.packing (4 terms, radius correction)."""
    R = RUBBER["R"]
    ds = single_particle(
        "simple",
        "nonlocal",
        gamma=2.0 * R * STRAIN,
        terms=4,
        radius_correction=True,
        **RUBBER,
    )
    vertical = ds.sel(contact="vertical")
    np.testing.assert_allclose(
        vertical.force_N / (np.pi * R**2), curves["4-term"]["force"], rtol=1e-6, atol=1e-12
    )
    np.testing.assert_allclose(
        vertical.radius_mm / R, curves["4-term"]["radius"], rtol=1e-6, atol=1e-12
    )


def test_no_equilibrium_beyond_the_limit_load_is_nan():
    """Far beyond the range of the nonlocal formulation the force has no root (Ch. 2.5)."""
    curves = simple_compression_curves(np.array([0.0, 0.05, 5.0]), **RUBBER)
    force = curves["nonlocal"]["force"]
    assert force[0] == 0.0 and force[1] > 0.0
    assert np.isnan(force[2])
