r"""Contact-radius correction of the nonlocal formulation (thesis Eqs 2.6-2.15, Appendix A).

The contact of particles *i* and *j* is flattened to an effective radius :math:`a'` that adds
to the reference radius *a* the radial displacement of the contact boundary caused by the
contact's own pressure (local, Eq. 2.7) and by the forces on the other contacts of both
particles (nonlocal, Eqs 2.8-2.10, exact by quadrature over the boundary, or by the
closed-form piecewise approximation of Eqs 2.13-2.15).

Each compliance here is the radial boundary displacement per unit force of **one** particle
(properties ``E``, ``nu``, ``R`` of the particle that carries the force); Eq. 2.7 is the sum of
:func:`local_radial_compliance` over both particles.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "boundary_angle",
    "critical_angle",
    "effective_radius",
    "local_radial_compliance",
    "nonlocal_radial_compliance",
    "nonlocal_radial_compliance_exact",
    "nonlocal_radial_compliance_pi",
    "nonlocal_radial_compliance_point",
]


def _as_float(*values: ArrayLike) -> tuple[NDArray, ...]:
    return tuple(np.asarray(v, dtype=float) for v in values)


def local_radial_compliance(a: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike) -> NDArray:
    r"""One particle's term of the local radial compliance :math:`1/m^\mathrm{L}` (Eq. 2.7).

    Parameters
    ----------
    a : float or ndarray
        Reference contact radius, mm, :math:`0 < a \le R`.
    E, nu, R : float or ndarray
        Young's modulus (MPa), Poisson's ratio and radius (mm) of the particle.

    Returns
    -------
    compliance : ndarray
        Radial displacement of the contact boundary per unit contact force, mm/N.

    Notes
    -----
    Tatara's radial displacement (Eq. 2.4) at :math:`r = a`; Eq. 2.7 sums it over
    :math:`l = i, j`:

    .. math:: \frac{1}{m^\mathrm{L}} = \sum_{l=i,j}\frac{1+\nu_l}{4\pi E_l R_l}
              \left[\frac{1}{\sqrt2}\sqrt{1+\sqrt{1-a^2/R_l^2}}
              - 2(1-2\nu_l)\frac{R_l}{a}
                \left(1-\frac{1}{\sqrt2}\sqrt{1-\sqrt{1-a^2/R_l^2}}\right)\right]
    """
    a, E, nu, R = _as_float(a, E, nu, R)
    c = np.sqrt(1.0 - (a / R) ** 2)
    bracket = np.sqrt(0.5 * (1.0 + c)) - 2.0 * (1.0 - 2.0 * nu) * (R / a) * (
        1.0 - np.sqrt(0.5 * (1.0 - c))
    )
    return (1.0 + nu) / (4.0 * np.pi * E * R) * bracket


def boundary_angle(phi: ArrayLike, theta: ArrayLike, a: ArrayLike, R: ArrayLike) -> NDArray:
    r"""Angle :math:`\beta_Q` between a boundary point *Q* and the other force (Eqs 2.10, A.1).

    Parameters
    ----------
    phi : float or ndarray
        Angular position of *Q* on the contact boundary, rad.
    theta : float or ndarray
        Angular distance between the contact centre and the force, rad.
    a, R : float or ndarray
        Reference contact radius and particle radius, mm.

    Returns
    -------
    beta : ndarray
        rad.

    Notes
    -----
    .. math:: \beta_Q = \cos^{-1}\left[\cos\left|\theta - \sin^{-1}(a/R)\right|
              - (a/R)(1-\cos\phi)\sin\theta\right]
    """
    phi, theta, a, R = _as_float(phi, theta, a, R)
    x = a / R
    cos_beta = np.cos(np.abs(theta - np.arcsin(x))) - x * (1.0 - np.cos(phi)) * np.sin(theta)
    return np.arccos(np.clip(cos_beta, -1.0, 1.0))


def nonlocal_radial_compliance_point(
    phi: ArrayLike, theta: ArrayLike, a: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike
) -> NDArray:
    r"""Radial compliance :math:`1/m^\mathrm{NL}_Q` of one boundary point (Eqs 2.9, A.14).

    Parameters
    ----------
    phi : float or ndarray
        Angular position of the boundary point from the plane of the three centres, rad.
    theta : float or ndarray
        Angular distance :math:`\theta_{jih}` of the other force from the contact, rad.
    a : float or ndarray
        Reference contact radius, mm.
    E, nu, R : float or ndarray
        Properties of the particle that carries the other force.

    Returns
    -------
    compliance : ndarray
        mm/N.

    Notes
    -----
    With :math:`s_\theta = \sin(\theta/2)`, :math:`s_\beta = \sin(\beta_Q/2)`:

    .. math:: \frac{1}{m^\mathrm{NL}_Q} = \frac{1+\nu}{2\pi E R}\Bigg[
              \frac{\sin\theta\cos\phi\,(s_\theta - s_\beta)(s_\theta s_\beta - 2 + 2\nu)}
                   {2 s_\theta s_\beta}
              + \sqrt{1-\sin^2\theta\cos^2\phi}\,\Big[
                \tfrac12\big(\cos\tfrac{\beta_Q}{2} - \cos\tfrac{\theta}{2}\big)
              - (1-2\nu)\Big\{\frac{1-s_\beta}{\sin\beta_Q}
                - \frac{\cos(\theta/2)}{2 s_\theta (1+s_\theta)}\Big\}\Big]\Bigg]
    """
    phi, theta, a, E, nu, R = _as_float(phi, theta, a, E, nu, R)
    beta = boundary_angle(phi, theta, a, R)
    s_t, s_b = np.sin(0.5 * theta), np.sin(0.5 * beta)
    normal = (
        np.sin(theta)
        * np.cos(phi)
        * (s_t - s_b)
        * (s_t * s_b - 2.0 + 2.0 * nu)
        / (2.0 * s_t * s_b)
    )
    radial = np.sqrt(1.0 - (np.sin(theta) * np.cos(phi)) ** 2) * (
        0.5 * (np.cos(0.5 * beta) - np.cos(0.5 * theta))
        - (1.0 - 2.0 * nu)
        * ((1.0 - s_b) / np.sin(beta) - np.cos(0.5 * theta) / (2.0 * s_t * (1.0 + s_t)))
    )
    return (1.0 + nu) / (2.0 * np.pi * E * R) * (normal + radial)


def nonlocal_radial_compliance_exact(
    theta: ArrayLike,
    a: ArrayLike,
    E: ArrayLike,
    nu: ArrayLike,
    R: ArrayLike,
    n_phi: int = 256,
) -> NDArray:
    r"""Nonlocal radial compliance :math:`1/m^\mathrm{NL}` by quadrature (Eq. 2.8).

    Parameters
    ----------
    theta : float or ndarray
        Angular distance of the other force, rad, in :math:`(\sin^{-1}(a/R), \pi]`.
    a : float or ndarray
        Reference contact radius, mm.
    E, nu, R : float or ndarray
        Properties of the particle that carries the other force.
    n_phi : int
        Number of midpoint nodes on :math:`[0, 2\pi)`.  The integrand is smooth and periodic,
        so the midpoint rule converges geometrically; near the lower end of the admissible
        :math:`\theta` the boundary approaches the force and more nodes are needed.

    Returns
    -------
    compliance : ndarray
        mm/N, broadcast shape of the inputs.

    Notes
    -----
    .. math:: \frac{1}{m^\mathrm{NL}} = \frac{1}{2\pi}\int_0^{2\pi}
              \frac{\mathrm{d}\phi}{m^\mathrm{NL}_Q(\phi)}
    """
    theta, a, E, nu, R = np.broadcast_arrays(*_as_float(theta, a, E, nu, R))
    phi = (np.arange(n_phi) + 0.5) * (2.0 * np.pi / n_phi)
    values = nonlocal_radial_compliance_point(
        phi, theta[..., None], a[..., None], E[..., None], nu[..., None], R[..., None]
    )
    return values.mean(axis=-1)


def nonlocal_radial_compliance_pi(
    a: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike
) -> NDArray:
    r"""Exact :math:`1/m^\mathrm{NL}_\pi` for a diametrically opposite force (Eq. 2.13).

    Parameters
    ----------
    a : float or ndarray
        Reference contact radius, mm.
    E, nu, R : float or ndarray
        Properties of the particle.

    Returns
    -------
    compliance : ndarray
        mm/N.

    Notes
    -----
    Eq. 2.9 at :math:`\theta = \pi`, where :math:`\beta_Q = \pi - \sin^{-1}(a/R)` for every
    boundary point (Eq. A.3):

    .. math:: \frac{1}{m^\mathrm{NL}_\pi} = \frac{1+\nu}{4\pi E R}
              \left[\frac{1}{\sqrt2}\sqrt{1-\sqrt{1-a^2/R^2}}
              - 2(1-2\nu)\frac{R}{a}\left(1-\frac{1}{\sqrt2}\sqrt{1+\sqrt{1-a^2/R^2}}\right)\right]
    """
    a, E, nu, R = _as_float(a, E, nu, R)
    c = np.sqrt(1.0 - (a / R) ** 2)
    bracket = np.sqrt(0.5 * (1.0 - c)) - 2.0 * (1.0 - 2.0 * nu) * (R / a) * (
        1.0 - np.sqrt(0.5 * (1.0 + c))
    )
    return (1.0 + nu) / (4.0 * np.pi * E * R) * bracket


def critical_angle(a: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike) -> NDArray:
    r"""Angle :math:`\theta^c` where the approximate :math:`1/m^\mathrm{NL}` vanishes (Eq. 2.15).

    Parameters
    ----------
    a : float or ndarray
        Reference contact radius, mm.
    E, nu, R : float or ndarray
        Properties of the particle.

    Returns
    -------
    theta_c : ndarray
        rad.

    Notes
    -----
    .. math:: \theta^c = \pi - \frac{16\pi E R}{(1+\nu)(1+2\nu)\, m^\mathrm{NL}_\pi}
    """
    a, E, nu, R = _as_float(a, E, nu, R)
    slope = (1.0 + nu) * (1.0 + 2.0 * nu) / (16.0 * np.pi * E * R)
    return np.pi - nonlocal_radial_compliance_pi(a, E, nu, R) / slope


def nonlocal_radial_compliance(
    theta: ArrayLike, a: ArrayLike, E: ArrayLike, nu: ArrayLike, R: ArrayLike
) -> NDArray:
    r"""Closed-form piecewise approximation of :math:`1/m^\mathrm{NL}` (Eqs 2.11-2.15).

    Parameters
    ----------
    theta : float or ndarray
        Angular distance of the other force, rad.
    a : float or ndarray
        Reference contact radius, mm.
    E, nu, R : float or ndarray
        Properties of the particle that carries the other force.

    Returns
    -------
    compliance : ndarray
        mm/N.

    Notes
    -----
    With :math:`f(\theta) = \cos^2(\theta/2)(4\nu-3-\cos\theta)/\sin(\theta/2)` (the
    :math:`a/R \to 0` expansion, Eq. 2.11):

    .. math:: \frac{1}{m^\mathrm{NL}} \simeq \begin{cases}
              \dfrac{1+\nu}{16\pi E R}\left[f(\theta) - f(\theta^c)\right]\dfrac{a}{R}
              & \theta \le \theta^c \\[1ex]
              \dfrac{1}{m^\mathrm{NL}_\pi} - \dfrac{(1+\nu)(1+2\nu)}{16\pi E R}(\pi-\theta)
              & \theta > \theta^c \end{cases}

    The two branches meet at zero at :math:`\theta^c` (Eq. 2.15), so the approximation is
    continuous.
    """
    theta, a, E, nu, R = _as_float(theta, a, E, nu, R)

    def f(t: NDArray) -> NDArray:
        return np.cos(0.5 * t) ** 2 * (4.0 * nu - 3.0 - np.cos(t)) / np.sin(0.5 * t)

    theta_c = critical_angle(a, E, nu, R)
    prefactor = (1.0 + nu) / (16.0 * np.pi * E * R)
    small = prefactor * (f(theta) - f(theta_c)) * (a / R)
    near_pi = nonlocal_radial_compliance_pi(a, E, nu, R) - prefactor * (1.0 + 2.0 * nu) * (
        np.pi - theta
    )
    return np.where(theta <= theta_c, small, near_pi)


def effective_radius(
    a: ArrayLike,
    P: ArrayLike,
    local_compliance: ArrayLike,
    nonlocal_forces: ArrayLike,
    nonlocal_compliances: ArrayLike,
) -> NDArray:
    r"""Effective (deformed) contact radius :math:`a'` (Eq. 2.6).

    Parameters
    ----------
    a : float or (...) ndarray
        Reference contact radius, mm.
    P : float or (...) ndarray
        Contact force, N.
    local_compliance : float or (...) ndarray
        :math:`1/m^\mathrm{L}` of the contact, both particles summed (Eq. 2.7), mm/N.
    nonlocal_forces : (..., N) ndarray
        Forces on the other contacts of both particles, N.
    nonlocal_compliances : (..., N) ndarray
        Their :math:`1/m^\mathrm{NL}` (exact or closed form), mm/N.

    Returns
    -------
    a_prime : (...) ndarray
        mm.

    Notes
    -----
    .. math:: a' = a + \frac12\left[\frac{P}{m^\mathrm{L}}
              + \sum_{h\in\mathcal{N}_i, h\ne j}\frac{P_{ih}}{m^\mathrm{NL}_{jih}}
              + \sum_{k\in\mathcal{N}_j, k\ne i}\frac{P_{jk}}{m^\mathrm{NL}_{ijk}}\right]
    """
    nonlocal_sum = np.sum(np.asarray(nonlocal_forces) * np.asarray(nonlocal_compliances), axis=-1)
    return np.asarray(a) + 0.5 * (np.asarray(P) * np.asarray(local_compliance) + nonlocal_sum)
