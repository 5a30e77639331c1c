r"""Hertz contact of two elastic spheres (thesis Eqs 1.1-1.2).

The thesis prints the effective compliance of Eq. 1.1 as :math:`(1-\nu_1)/E_1 + (1-\nu_2)/E_2`,
without the squares.  The Hertz limit of its own curvature-corrected law (Eq. 2.27 with
:math:`\mathbb{B} = 0`) and the Boussinesq kernel of Eq. 2.22 both carry
:math:`(1-\nu^2)/E`, which is also the classical result (Johnson 1985, Eq. 4.22); the squares
are restored here and the tests check Eq. 1.1 against the :math:`a/R \to 0` limit of Eq. 2.27.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["effective_modulus", "geometric_factor", "hertz_force", "hertz_radius"]


def effective_modulus(E1: ArrayLike, nu1: ArrayLike, E2: ArrayLike, nu2: ArrayLike) -> NDArray:
    r"""Effective contact modulus :math:`E^*` of two elastic bodies (Eqs 1.1, 2.27).

    Parameters
    ----------
    E1, E2 : float or ndarray
        Young's moduli, MPa.  ``E2 = numpy.inf`` models a rigid wall.
    nu1, nu2 : float or ndarray
        Poisson's ratios.

    Returns
    -------
    E_star : ndarray
        Effective modulus, MPa.

    Notes
    -----
    .. math:: \frac{1}{E^*} = \frac{1-\nu_1^2}{E_1} + \frac{1-\nu_2^2}{E_2}

    Eq. 1.1 of the thesis drops the squares (a typo, see the module docstring).
    """
    E1, nu1, E2, nu2 = (np.asarray(v, dtype=float) for v in (E1, nu1, E2, nu2))
    return 1.0 / ((1.0 - nu1**2) / E1 + (1.0 - nu2**2) / E2)


def geometric_factor(R1: ArrayLike, R2: ArrayLike) -> NDArray:
    r"""Geometric parameter :math:`\mathbb{A} = 1/R_1 + 1/R_2` (Eqs 2.21, 3.7).

    Parameters
    ----------
    R1, R2 : float or ndarray
        Sphere radii, mm.  ``R2 = numpy.inf`` models a flat wall.

    Returns
    -------
    A : ndarray
        Sum of curvatures, 1/mm.
    """
    return 1.0 / np.asarray(R1, dtype=float) + 1.0 / np.asarray(R2, dtype=float)


def hertz_force(gamma: ArrayLike, E_star: ArrayLike, A: ArrayLike) -> NDArray:
    r"""Hertz contact force :math:`P = \eta_\mathrm{H}\gamma^{3/2}` (Eq. 1.1).

    Parameters
    ----------
    gamma : float or ndarray
        Contact displacement (approach of the centres), mm.  Negative values (no contact)
        give zero force.
    E_star : float or ndarray
        Effective modulus from :func:`effective_modulus`, MPa.
    A : float or ndarray
        Geometric parameter from :func:`geometric_factor`, 1/mm.

    Returns
    -------
    P : ndarray
        Contact force, N.

    Notes
    -----
    .. math:: P = \eta_\mathrm{H}\gamma^{3/2},\qquad
              \eta_\mathrm{H} = \frac{4}{3} E^* \mathbb{A}^{-1/2}
    """
    g = np.maximum(np.asarray(gamma, dtype=float), 0.0)
    return 4.0 / 3.0 * np.asarray(E_star) * np.asarray(A) ** -0.5 * g**1.5


def hertz_radius(gamma: ArrayLike, A: ArrayLike) -> NDArray:
    r"""Hertz contact radius :math:`a = \mathbb{A}^{-1/2}\gamma^{1/2}` (Eq. 1.2).

    Parameters
    ----------
    gamma : float or ndarray
        Contact displacement, mm; negative values give zero radius.
    A : float or ndarray
        Geometric parameter, 1/mm.

    Returns
    -------
    a : ndarray
        Contact radius, mm.

    Notes
    -----
    .. math:: a = \left(\frac{1}{R_1} + \frac{1}{R_2}\right)^{-1/2}\gamma^{1/2}
    """
    g = np.maximum(np.asarray(gamma, dtype=float), 0.0)
    return np.sqrt(g / np.asarray(A))
