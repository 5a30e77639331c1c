r"""Similarity solution for rigid-plastic power-law spheres (thesis Eqs 3.3-3.8, 3.14-3.15).

Storåkers, Biwa & Larsson (1997): two spheres of radii :math:`R_1, R_2` and Hollomon
strengths :math:`\kappa_1, \kappa_2` with a common hardening exponent *m*
(:math:`\sigma = \kappa\epsilon^{1/m}`, Eq. 3.3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "ideally_plastic_force",
    "ideally_plastic_hardness",
    "plastic_law_coefficient",
    "similarity_c2",
    "similarity_force",
    "similarity_k",
    "similarity_radius",
]


def similarity_c2(m: ArrayLike) -> NDArray:
    r"""Eigenvalue :math:`c^2 = 1.43\,e^{-0.97/m}` (Storåkers & Larsson 1994; Eq. 3.8).

    Parameters
    ----------
    m : float or ndarray
        Hardening exponent; ``numpy.inf`` for ideal plasticity (:math:`c^2 = 1.43`).

    Returns
    -------
    c2 : ndarray
    """
    return 1.43 * np.exp(-0.97 / np.asarray(m, dtype=float))


def similarity_k(m: ArrayLike) -> NDArray:
    r"""Coefficient :math:`k = 3\cdot 6^{-1/m}` (Eq. 3.8).

    Parameters
    ----------
    m : float or ndarray
        Hardening exponent.

    Returns
    -------
    k : ndarray
    """
    return 3.0 * 6.0 ** (-1.0 / np.asarray(m, dtype=float))


def plastic_law_coefficient(
    m: ArrayLike, kappa1: ArrayLike, kappa2: ArrayLike, A: ArrayLike
) -> NDArray:
    r"""Plastic law coefficient :math:`\eta_\mathrm{P}` (Eq. 3.8).

    Parameters
    ----------
    m : float or ndarray
        Hardening exponent.
    kappa1, kappa2 : float or ndarray
        Representative strengths, MPa.
    A : float or ndarray
        :math:`1/R_1 + 1/R_2` (Eq. 3.7), 1/mm.

    Returns
    -------
    eta_P : ndarray
        N mm^-(2 + 1/m).

    Notes
    -----
    .. math:: \eta_\mathrm{P} = \pi k\,\mathbb{A}^{1/m}
              \left(\kappa_1^{-m} + \kappa_2^{-m}\right)^{-1/m}

    The effective strength is evaluated as
    :math:`\kappa_- (1 + (\kappa_-/\kappa_+)^m)^{-1/m}` with
    :math:`\kappa_- \le \kappa_+`, so that large *m* does not overflow and
    :math:`m \to \infty` gives the weaker strength.
    """
    m, k1, k2, A = (np.asarray(v, dtype=float) for v in (m, kappa1, kappa2, A))
    k_lo, k_hi = np.minimum(k1, k2), np.maximum(k1, k2)
    kappa_bar = k_lo * (1.0 + (k_lo / k_hi) ** m) ** (-1.0 / m)
    return np.pi * similarity_k(m) * A ** (1.0 / m) * kappa_bar


def similarity_radius(gamma: ArrayLike, m: ArrayLike, A: ArrayLike) -> NDArray:
    r"""Contact radius of the similarity solution (Eq. 3.5).

    Parameters
    ----------
    gamma : float or ndarray
        Contact displacement (Eq. 3.6), mm; negative values give zero.
    m : float or ndarray
        Hardening exponent.
    A : float or ndarray
        :math:`1/R_1 + 1/R_2`, 1/mm.

    Returns
    -------
    a : ndarray
        mm.

    Notes
    -----
    .. math:: a = \left(\frac{2c^2}{\mathbb{A}}\right)^{1/2}\gamma^{1/2}
    """
    g = np.maximum(np.asarray(gamma, dtype=float), 0.0)
    return np.sqrt(2.0 * similarity_c2(m) / np.asarray(A) * g)


def similarity_force(
    gamma: ArrayLike, m: ArrayLike, kappa1: ArrayLike, kappa2: ArrayLike, A: ArrayLike
) -> NDArray:
    r"""Contact force of the similarity solution (Eq. 3.4 with Eq. 3.5).

    Parameters
    ----------
    gamma : float or ndarray
        Contact displacement, mm.
    m : float or ndarray
        Hardening exponent.
    kappa1, kappa2 : float or ndarray
        Representative strengths, MPa.
    A : float or ndarray
        :math:`1/R_1 + 1/R_2`, 1/mm.

    Returns
    -------
    P : ndarray
        N.

    Notes
    -----
    .. math:: P = \eta_\mathrm{P}\, a^{2 + 1/m}
    """
    a = similarity_radius(gamma, m, A)
    return plastic_law_coefficient(m, kappa1, kappa2, A) * a ** (2.0 + 1.0 / np.asarray(m))


def ideally_plastic_force(a: ArrayLike, sigma_y: ArrayLike) -> NDArray:
    r"""Ideally plastic limit :math:`m \to \infty` of the similarity force (Eq. 3.14).

    Parameters
    ----------
    a : float or ndarray
        Contact radius, mm.
    sigma_y : float or ndarray
        Yield stress, MPa (the common strength of both spheres).

    Returns
    -------
    P : ndarray
        N.

    Notes
    -----
    With :math:`k \to 3`, :math:`\mathbb{A}^{1/m} \to 1` and
    :math:`(\kappa^{-m} + \kappa^{-m})^{-1/m} \to \kappa = \sigma_y`:

    .. math:: P = 3\sigma_y\pi a^2
    """
    return 3.0 * np.asarray(sigma_y) * np.pi * np.asarray(a) ** 2


def ideally_plastic_hardness() -> float:
    r"""Normalized hardness of the ideally plastic similarity solution (Eq. 3.15).

    Returns
    -------
    H_bar : float
        :math:`\bar H = P/(\pi a^2 \sigma_y) = 3`.
    """
    return 3.0
