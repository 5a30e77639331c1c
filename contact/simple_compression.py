r"""Simple compression of an elastic sphere between rigid plates, closed laws (Fig. 2.9).

The plate contact with displacement :math:`\delta` is the equivalent contact of two equal
spheres, :math:`\gamma = 2\delta` (DESIGN.md).  Each sphere carries the opposite contact at
:math:`\theta = \pi` with the same force, so the nonlocal displacement of Eq. 2.17 is
:math:`\gamma_\mathrm{NL} = 2P/n^\mathrm{NL}(\pi)` (Eq. 2.18) and the force solves the scalar
equation

.. math:: P = P_n\big(\gamma + 2P/n^\mathrm{NL}(\pi)\big)

with the *n*-term curvature-corrected law :math:`P_n` (Eqs 2.19-2.35).  The corrected laws
report the effective contact radius :math:`a'` of Eq. 2.6 with the exact opposite-force
compliance (Eq. 2.13).  This is the one-sphere problem that :func:`contact.packing.single_particle`
solves with the full particle-mechanics solver, here by a root search.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import brentq

from .curvature import contact_force, contact_radius, curvature_coefficients
from .hertz import effective_modulus, hertz_force, hertz_radius
from .nonlocal_contact import nonlocal_compliance
from .radius_correction import local_radial_compliance, nonlocal_radial_compliance_pi

__all__ = ["simple_compression_curves"]


def simple_compression_curves(
    strain: ArrayLike, E: float = 1.85, nu: float = 0.48, R: float = 10.0
) -> dict[str, dict[str, np.ndarray]]:
    r"""Load and contact radius of a sphere between rigid plates (Fig. 2.9).

    Parameters
    ----------
    strain : (M,) array_like
        :math:`\gamma/2R`, non-negative.
    E, nu, R : float
        Young's modulus (MPa), Poisson's ratio and radius (mm) of the sphere (default
        Tatara's rubber sphere of Ch. 1.2, 2.5).

    Returns
    -------
    curves : dict
        For "Hertz" (Eqs 1.1-1.2), "nonlocal" (Eqs 1.3-1.5, one term) and "2-term",
        "3-term", "4-term" (curvature corrections with the radius correction): ``force``
        (:math:`F/\pi R^2`, MPa) and ``radius`` (:math:`a/R`, or :math:`a'/R` for the
        corrected laws), each (M,).

    Notes
    -----
    The force of the nonlocal laws is the smallest positive root of
    :math:`P - P_n(\gamma + 2P/n^\mathrm{NL}(\pi))` (bracketed on a logarithmic grid, then
    Brent's method); it is ``nan`` where there is none, beyond the limit load of the nonlocal
    formulation (its stiffening artifact, Ch. 2.5).
    """
    gamma = 2.0 * R * np.asarray(strain, dtype=float)
    E_star = effective_modulus(E, nu, E, nu)
    A = 2.0 / R
    c_pi = nonlocal_compliance(np.pi, E, nu, R)
    curves = {"Hertz": {"force": hertz_force(gamma, E_star, A), "radius": hertz_radius(gamma, A)}}
    for n in (1, 2, 3, 4):
        coeffs = curvature_coefficients(R, R, n)

        def residual(P, g, coeffs=coeffs):
            return P - contact_force(contact_radius(g + 2.0 * c_pi * P, coeffs), coeffs, E_star)

        force = np.array([_smallest_root(residual, g, E * R**2) for g in gamma])
        a = contact_radius(gamma + 2.0 * c_pi * force, coeffs)
        if n > 1:
            with np.errstate(invalid="ignore", divide="ignore"):
                u = local_radial_compliance(a, E, nu, R) + nonlocal_radial_compliance_pi(
                    a, E, nu, R
                )
            a = np.where(a > 0, a + force * np.nan_to_num(u), 0.0)
        curves["nonlocal" if n == 1 else f"{n}-term"] = {"force": force, "radius": a}
    for values in curves.values():
        values["force"] = values["force"] / (np.pi * R**2)
        values["radius"] = values["radius"] / R
    return curves


def _smallest_root(residual, g: float, scale: float) -> float:
    """Smallest positive force balancing the nonlocal law; nan where none exists."""
    if g <= 0.0:
        return 0.0
    grid = np.geomspace(1e-12 * scale, 1e3 * scale, 120)
    values = np.array([residual(P, g) for P in grid])
    up = np.flatnonzero((values[:-1] < 0.0) & (values[1:] >= 0.0))
    if up.size == 0:
        return np.nan
    return brentq(residual, grid[up[0]], grid[up[0] + 1], args=(g,), xtol=1e-14 * scale)
