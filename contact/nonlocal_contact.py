r"""Nonlocal contact formulation of Gonzalez & Cuitiño (2012) (thesis Eqs 1.3-1.5, 2.5, 2.17-2.18).

Each force :math:`P^i_k` acting on particle *k* at an angular distance :math:`\theta^i_k`
from the considered contact adds the Boussinesq displacement :math:`P^i_k/n^\mathrm{NL}` to
the contact displacement; the force follows from the Hertz law evaluated at
:math:`\gamma + \gamma_\mathrm{NL}`.  All functions are vectorised; the neighbour forces and
angles of one particle are laid out along the last axis.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["nonlocal_compliance", "nonlocal_displacement", "nonlocal_force"]


def nonlocal_compliance(theta: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike) -> NDArray:
    r"""Nonlocal normal compliance :math:`1/n^\mathrm{NL}(\theta)` (Eqs 1.3, 2.5, 2.18).

    Parameters
    ----------
    theta : float or ndarray
        Angular distance between the considered contact and the other force, rad, in
        :math:`(0, \pi]`.
    E, nu, R : float or ndarray
        Young's modulus (MPa), Poisson's ratio and radius (mm) of the loaded particle.

    Returns
    -------
    compliance : ndarray
        Displacement per unit force at the contact centre, mm/N.

    Notes
    -----
    .. math:: \frac{1}{n^\mathrm{NL}} = \frac{1+\nu}{4\pi R E}\,
              \frac{-2(1-\nu) - 2(1-2\nu)\sin(\theta/2) + (7-8\nu)\sin^2(\theta/2)}
                   {\sin(\theta/2)}
    """
    t = np.sin(0.5 * np.asarray(theta, dtype=float))
    nu = np.asarray(nu, dtype=float)
    bracket = (-2.0 * (1.0 - nu) - 2.0 * (1.0 - 2.0 * nu) * t + (7.0 - 8.0 * nu) * t**2) / t
    return (1.0 + nu) / (4.0 * np.pi * np.asarray(R) * np.asarray(E)) * bracket


def nonlocal_displacement(
    forces: ArrayLike, theta: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike
) -> NDArray:
    r"""Nonlocal displacement from one particle's other contacts (Eqs 1.4, 2.17).

    Parameters
    ----------
    forces : (..., N) ndarray
        Forces on the particle's other contacts, N.
    theta : (..., N) ndarray
        Their angular distances from the considered contact, rad.
    E, nu, R : float or (...) ndarray
        Properties of that particle (MPa, -, mm).

    Returns
    -------
    gamma_nl : (...) ndarray
        :math:`\sum_i P_i / n^\mathrm{NL}(\theta_i)`, mm.  Add the values of both particles
        of a contact to obtain :math:`\gamma_\mathrm{NL}` of Eq. 1.4.

    Notes
    -----
    .. math:: \gamma_\mathrm{NL} = \sum_{k=1,2}\sum_{i=1}^{N_{P_k}} w_{P_k^i}
              = \sum_{k=1,2}\sum_i \frac{P_k^i}{n^\mathrm{NL}(\theta_k^i)}
    """
    E, nu, R = (np.asarray(v, dtype=float)[..., None] for v in (E, nu, R))
    return np.sum(np.asarray(forces) * nonlocal_compliance(theta, E, nu, R), axis=-1)


def nonlocal_force(
    gamma: ArrayLike, gamma_nl: ArrayLike, E_star: ArrayLike, A: ArrayLike
) -> NDArray:
    r"""Nonlocal force :math:`P = \eta_\mathrm{H}(\gamma + \gamma_\mathrm{NL})^{3/2}` (Eq. 1.5).

    Parameters
    ----------
    gamma, gamma_nl : float or ndarray
        Local and nonlocal contact displacements, mm.  A negative sum means no contact.
    E_star : float or ndarray
        Effective modulus (with the squared Poisson ratios), MPa.
    A : float or ndarray
        :math:`1/R_1 + 1/R_2`, 1/mm.

    Returns
    -------
    P : ndarray
        Contact force, N.

    Notes
    -----
    .. math:: P = \frac{4}{3}E^*\mathbb{A}^{-1/2}\,(\gamma + \gamma_\mathrm{NL})^{3/2}
    """
    g = np.maximum(np.asarray(gamma, dtype=float) + np.asarray(gamma_nl, dtype=float), 0.0)
    return 4.0 / 3.0 * np.asarray(E_star) * np.asarray(A) ** -0.5 * g**1.5
