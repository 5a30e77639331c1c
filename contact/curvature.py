r"""Curvature-corrected nonlocal contact law (thesis Eqs 2.16-2.35, Appendix B).

The Hertz law replaces the sphere profile :math:`R - \sqrt{R^2 - r^2}` by the first term of
its Taylor series.  Keeping *n* terms, the gap between two spheres is

.. math:: h(r) = \sum_{k=1}^{n} c_k\,\mathbb{A}_k\, r^{2k},\qquad
          c_k = \frac{\binom{2k}{k}}{(2k-1)\,4^k},\qquad
          \mathbb{A}_k = R_i^{1-2k} + R_j^{1-2k}

(:math:`c = 1/2, 1/8, 1/16, 5/128` and :math:`\mathbb{A}_k = \mathbb{A}, \mathbb{B},
\mathbb{C}, \mathbb{D}` of Eq. 2.21).  Solving the Boussinesq compatibility equation
(Eq. 2.23) term by term (Sneddon's solution for a punch :math:`r^{2k}`, equivalent to the
coefficient matching of Appendix B) gives, for any *n*,

.. math:: \gamma + \gamma_\mathrm{NL} = \sum_{k=1}^n \frac{\mathbb{A}_k a^{2k}}{2k-1},\qquad
          P = \int_0^a p\,2\pi r\,\mathrm{d}r
            = 4E^*\sum_{k=1}^n \frac{k\,\mathbb{A}_k\,a^{2k+1}}{(2k-1)(2k+1)}

which reproduces Eqs 2.25, 2.29, 2.33 and the forces of Eqs 2.27, 2.31, 2.35.  The thesis
prints those forces as ":math:`a(\gamma+\gamma_\mathrm{NL})^3[\mathbb{A} +
2a(\gamma+\gamma_\mathrm{NL})^2\mathbb{B}/5 + \dots]`"; the integral shows that this means
:math:`[a(\gamma+\gamma_\mathrm{NL})]^3`, the cube of the contact radius, and
:math:`[a(\gamma+\gamma_\mathrm{NL})]^2`, etc.  With a single term every expression reduces
to Hertz.
"""

from __future__ import annotations

from math import comb

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "contact_energy",
    "contact_force",
    "contact_radius",
    "corrected_contact",
    "curvature_coefficients",
    "displacement_from_radius",
    "four_term_contact",
    "pressure",
    "profile_coefficients",
    "radius_four_term",
    "radius_three_term",
    "radius_two_term",
]

# Below this value of (gamma + gamma_NL) * A, i.e. a/R below about 0.005, the radicals of
# Eqs 2.30 and 2.34 lose most digits to cancellation; the Hertz radius is then a better start.
_HERTZ_START = 1.0e-4
_NEWTON_POLISH = 2
_HALLEY_STEPS = 3


def profile_coefficients(terms: int) -> NDArray:
    r"""Taylor coefficients :math:`c_k` of the sphere profile (Eqs 2.19-2.20).

    Parameters
    ----------
    terms : int
        Number of terms *n* >= 1.

    Returns
    -------
    c : (n,) ndarray
        :math:`R - \sqrt{R^2-r^2} = \sum_k c_k r^{2k}/R^{2k-1}`; 1/2, 1/8, 1/16, 5/128, ...

    Notes
    -----
    .. math:: c_k = \frac{1}{(2k-1)\,4^k}\binom{2k}{k}
    """
    k = np.arange(1, terms + 1)
    return np.array([comb(2 * j, j) for j in k], dtype=float) / ((2 * k - 1) * 4.0**k)


def curvature_coefficients(R1: ArrayLike, R2: ArrayLike, terms: int) -> NDArray:
    r"""Curvature sums :math:`\mathbb{A}, \mathbb{B}, \mathbb{C}, \mathbb{D}, \dots` (Eq. 2.21).

    Parameters
    ----------
    R1, R2 : float or (...) ndarray
        Radii of the two spheres, mm; ``numpy.inf`` for a flat wall.
    terms : int
        Number of Taylor terms *n*.

    Returns
    -------
    coeffs : (..., n) ndarray
        :math:`\mathbb{A}_k = R_1^{1-2k} + R_2^{1-2k}`, units mm^(1-2k).
    """
    k = np.arange(1, terms + 1)
    R1 = np.asarray(R1, dtype=float)[..., None]
    R2 = np.asarray(R2, dtype=float)[..., None]
    return (1.0 / R1) ** (2 * k - 1) + (1.0 / R2) ** (2 * k - 1)


def displacement_from_radius(a: ArrayLike, coeffs: ArrayLike) -> NDArray:
    r"""Effective contact displacement for a given contact radius (Eqs 2.25, 2.29, 2.33, B.19).

    Parameters
    ----------
    a : float or (...) ndarray
        Contact radius, mm.
    coeffs : (..., n) ndarray
        Curvature sums from :func:`curvature_coefficients`.

    Returns
    -------
    gamma_eff : (...) ndarray
        :math:`\gamma + \gamma_\mathrm{NL}`, mm.

    Notes
    -----
    .. math:: \gamma + \gamma_\mathrm{NL} = \sum_{k=1}^n \frac{\mathbb{A}_k a^{2k}}{2k-1}
    """
    coeffs = np.asarray(coeffs, dtype=float)
    k = np.arange(1, coeffs.shape[-1] + 1)
    a = np.asarray(a, dtype=float)[..., None]
    return np.sum(coeffs * a ** (2 * k) / (2 * k - 1), axis=-1)


def contact_force(a: ArrayLike, coeffs: ArrayLike, E_star: ArrayLike) -> NDArray:
    r"""Contact force of the *n*-term curvature-corrected law (Eqs 2.27, 2.31, 2.35).

    Parameters
    ----------
    a : float or (...) ndarray
        Contact radius, mm.
    coeffs : (..., n) ndarray
        Curvature sums.
    E_star : float or (...) ndarray
        Effective modulus (Eq. 2.27), MPa.

    Returns
    -------
    P : (...) ndarray
        :math:`\int_0^a p(r)\,2\pi r\,\mathrm{d}r`, N.

    Notes
    -----
    .. math:: P = 4E^*\sum_{k=1}^n \frac{k\,\mathbb{A}_k a^{2k+1}}{(2k-1)(2k+1)}
              = \frac{4E^*}{3}a^3\left[\mathbb{A} + \frac{2a^2\mathbb{B}}{5}
              + \frac{9a^4\mathbb{C}}{35} + \frac{4a^6\mathbb{D}}{21} + \dots\right]
    """
    coeffs = np.asarray(coeffs, dtype=float)
    k = np.arange(1, coeffs.shape[-1] + 1)
    a = np.asarray(a, dtype=float)[..., None]
    terms = k * coeffs * a ** (2 * k + 1) / ((2 * k - 1) * (2 * k + 1))
    return 4.0 * np.asarray(E_star) * np.sum(terms, axis=-1)


def contact_energy(a: ArrayLike, coeffs: ArrayLike, E_star: ArrayLike) -> NDArray:
    r"""Elastic energy stored in a contact of the *n*-term law, :math:`\int P\,\mathrm{d}\gamma`.

    Parameters
    ----------
    a : float or (...) ndarray
        Contact radius, mm.
    coeffs : (..., n) ndarray
        Curvature sums.
    E_star : float or (...) ndarray
        Effective modulus, MPa.

    Returns
    -------
    W : (...) ndarray
        N mm; :math:`\mathrm{d}W/\mathrm{d}(\gamma+\gamma_\mathrm{NL}) = P` (Eqs 2.25-2.35).

    Notes
    -----
    With :math:`\gamma(a) = \sum_m \mathbb{A}_m a^{2m}/(2m-1)` and *P(a)* of
    :func:`contact_force`, :math:`W = \int_0^a P(b)\,\gamma'(b)\,\mathrm{d}b`:

    .. math:: W = 4E^*\sum_{k,m=1}^{n}
              \frac{2km\,\mathbb{A}_k\mathbb{A}_m\,a^{2k+2m+1}}
                   {(2k-1)(2k+1)(2m-1)(2k+2m+1)}

    which for one term is the Hertz energy :math:`\tfrac25 P\gamma`.
    """
    coeffs = np.asarray(coeffs, dtype=float)
    n = coeffs.shape[-1]
    a = np.asarray(a, dtype=float)
    W = np.zeros(np.broadcast_shapes(a.shape, coeffs.shape[:-1]))
    for k in range(1, n + 1):
        for m in range(1, n + 1):
            weight = 2.0 * k * m / ((2 * k - 1) * (2 * k + 1) * (2 * m - 1) * (2 * k + 2 * m + 1))
            W = W + weight * coeffs[..., k - 1] * coeffs[..., m - 1] * a ** (2 * k + 2 * m + 1)
    return 4.0 * np.asarray(E_star) * W


def pressure(r: ArrayLike, a: ArrayLike, coeffs: ArrayLike, E_star: ArrayLike) -> NDArray:
    r"""Contact pressure of the *n*-term correction (Eqs 2.24, 2.28, 2.32, B.20).

    Parameters
    ----------
    r : float or (...) ndarray
        Radial coordinate, mm; zero pressure outside :math:`r \le a`.
    a : float or (...) ndarray
        Contact radius, mm.
    coeffs : (..., n) ndarray
        Curvature sums.
    E_star : float or (...) ndarray
        Effective modulus, MPa.

    Returns
    -------
    p : (...) ndarray
        MPa.

    Notes
    -----
    Term *k* acts as a punch of equivalent one-dimensional profile
    :math:`\mathbb{A}_k x^{2k}/(2k-1)`; its pressure
    :math:`p_k = (E^*/\pi)\int_r^a g_k'(x)(x^2-r^2)^{-1/2}\mathrm{d}x` is, in closed form,

    .. math:: p(r) = \frac{E^*}{\pi}\sum_{k=1}^n \frac{2k\,\mathbb{A}_k}{2k-1}
              \sum_{j=0}^{k-1}\binom{k-1}{j}\frac{r^{2(k-1-j)}(a^2-r^2)^{j+1/2}}{2j+1}

    For :math:`n \le 4` this equals the expressions of the thesis, e.g. Eq. 2.24
    :math:`p = \frac{2a}{\pi}E^*\sqrt{1-r^2/a^2}\,[\mathbb{A}
    + \frac{2a^2\mathbb{B}}{9}(1 + 2r^2/a^2)]`.
    """
    coeffs = np.asarray(coeffs, dtype=float)
    r = np.asarray(r, dtype=float)
    a = np.asarray(a, dtype=float)
    s2 = np.maximum(a**2 - r**2, 0.0)
    total = np.zeros(np.broadcast_shapes(r.shape, a.shape, coeffs.shape[:-1]))
    for k in range(1, coeffs.shape[-1] + 1):
        inner = sum(
            comb(k - 1, j) * r ** (2 * (k - 1 - j)) * s2 ** (j + 0.5) / (2 * j + 1)
            for j in range(k)
        )
        total = total + 2 * k * coeffs[..., k - 1] / (2 * k - 1) * inner
    return np.asarray(E_star) / np.pi * total


def radius_two_term(gamma_eff: ArrayLike, A: ArrayLike, B: ArrayLike) -> NDArray:
    r"""Contact radius of the two-term correction (Eq. 2.26).

    Parameters
    ----------
    gamma_eff : float or ndarray
        :math:`\gamma + \gamma_\mathrm{NL}` >= 0, mm.
    A, B : float or ndarray
        Curvature sums :math:`\mathbb{A}, \mathbb{B}`.

    Returns
    -------
    a : ndarray
        mm.

    Notes
    -----
    .. math:: a = \left[\frac{3}{2\mathbb{B}}\left(\sqrt{\tfrac{4\mathbb{B}}{3}
              (\gamma+\gamma_\mathrm{NL}) + \mathbb{A}^2} - \mathbb{A}\right)\right]^{1/2}
              = \left[\frac{2(\gamma+\gamma_\mathrm{NL})}
              {\mathbb{A} + \sqrt{\mathbb{A}^2 + 4\mathbb{B}(\gamma+\gamma_\mathrm{NL})/3}}
              \right]^{1/2}

    The second, algebraically identical form avoids the cancellation of the first as
    :math:`\gamma \to 0`.
    """
    g, A, B = (np.asarray(v, dtype=float) for v in (gamma_eff, A, B))
    return np.sqrt(2.0 * g / (A + np.sqrt(A**2 + 4.0 * B * g / 3.0)))


def radius_three_term(gamma_eff: ArrayLike, A: ArrayLike, B: ArrayLike, C: ArrayLike) -> NDArray:
    r"""Contact radius of the three-term correction, Cardano form (Eq. 2.30).

    Parameters
    ----------
    gamma_eff : float or ndarray
        :math:`\gamma + \gamma_\mathrm{NL}` >= 0, mm.
    A, B, C : float or ndarray
        Curvature sums.

    Returns
    -------
    a : ndarray
        mm.  Evaluated literally; loses relative accuracy as :math:`a/R \to 0` (use
        :func:`contact_radius` for a polished value).

    Notes
    -----
    .. math:: a = \left[\frac{[(\mathbb{Q}^2+4\mathbb{R}^3)^{1/2}+\mathbb{Q}]^{1/3}}
              {9\cdot 2^{1/3}\mathbb{C}}
              - \frac{2^{1/3}\mathbb{R}}{9\mathbb{C}[(\mathbb{Q}^2+4\mathbb{R}^3)^{1/2}
              +\mathbb{Q}]^{1/3}} - \frac{5\mathbb{B}}{9\mathbb{C}}\right]^{1/2}

    with :math:`\mathbb{Q} = 2025\mathbb{ABC} - 250\mathbb{B}^3
    + 3645\mathbb{C}^2(\gamma+\gamma_\mathrm{NL})` and
    :math:`\mathbb{R} = 135\mathbb{AC} - 25\mathbb{B}^2` (> 0 by Cauchy-Schwarz, so the
    radicals are real).
    """
    g, A, B, C = (np.asarray(v, dtype=float) for v in (gamma_eff, A, B, C))
    Q = 2025.0 * A * B * C - 250.0 * B**3 + 3645.0 * C**2 * g
    Rc = 135.0 * A * C - 25.0 * B**2
    W = np.cbrt(np.sqrt(Q**2 + 4.0 * Rc**3) + Q)
    c2 = 2.0 ** (1.0 / 3.0)
    y = W / (9.0 * c2 * C) - c2 * Rc / (9.0 * C * W) - 5.0 * B / (9.0 * C)
    return np.sqrt(np.maximum(y, 0.0))


def radius_four_term(
    gamma_eff: ArrayLike, A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike
) -> NDArray:
    r"""Contact radius of the four-term correction, Ferrari form (Eq. 2.34).

    Parameters
    ----------
    gamma_eff : float or ndarray
        :math:`\gamma + \gamma_\mathrm{NL}` >= 0, mm.
    A, B, C, D : float or ndarray
        Curvature sums.

    Returns
    -------
    a : ndarray
        mm, evaluated literally (see :func:`radius_three_term` on accuracy).

    Notes
    -----
    .. math:: a = \left[\frac12\sqrt{\frac{147\mathbb{C}^2}{100\mathbb{D}^2}
              - \frac{14\mathbb{B}}{3\mathbb{D}} - \mathbb{S}
              - \frac{1}{4\sqrt{\mathbb{S}}}\left(\frac{196\mathbb{BC}}{15\mathbb{D}^2}
              - \frac{343\mathbb{C}^3}{125\mathbb{D}^3} - \frac{56\mathbb{A}}{\mathbb{D}}\right)}
              - \frac{\sqrt{\mathbb{S}}}{2} - \frac{7\mathbb{C}}{20\mathbb{D}}\right]^{1/2}

    .. math:: \mathbb{S} = \frac{7\cdot 2^{1/3}\mathbb{S}^{(1)}}{9\mathbb{D}W}
              + \frac{W}{45\cdot 2^{1/3}\mathbb{D}} + \frac{49\mathbb{C}^2}{100\mathbb{D}^2}
              - \frac{14\mathbb{B}}{9\mathbb{D}},\quad
              W = \left[\mathbb{S}^{(2)} + \sqrt{\mathbb{S}^{(2)2}
              - 171500\,\mathbb{S}^{(1)3}}\right]^{1/3}

    .. math:: \mathbb{S}^{(1)} = 35\mathbb{B}^2 - 189\mathbb{AC}
              - 540\mathbb{D}(\gamma+\gamma_\mathrm{NL}),\quad
              \mathbb{S}^{(2)} = 4465125\mathbb{A}^2\mathbb{D} - 694575\mathbb{ABC}
              + 85750\mathbb{B}^3 + (3969000\mathbb{BD} - 1250235\mathbb{C}^2)
              (\gamma+\gamma_\mathrm{NL})

    :math:`\mathbb{S}^{(1)} < 0` because :math:`\mathbb{AC} \ge \mathbb{B}^2`, so all radicals
    are real.
    """
    g, A, B, C, D = (np.asarray(v, dtype=float) for v in (gamma_eff, A, B, C, D))
    return np.sqrt(np.maximum(_four_term_y(g, A, B, C, D), 0.0))


def _four_term_y(g, A, B, C, D):
    c2 = 2.0 ** (1.0 / 3.0)
    S1 = 35.0 * B**2 - 189.0 * A * C - 540.0 * D * g
    S2 = (
        4465125.0 * A**2 * D
        - 694575.0 * A * B * C
        + 85750.0 * B**3
        + (3969000.0 * B * D - 1250235.0 * C**2) * g
    )
    W = np.cbrt(S2 + np.sqrt(S2**2 - 171500.0 * S1**3))
    S = 7.0 * c2 * S1 / (9.0 * D * W) + W / (45.0 * c2 * D) + 49.0 * C**2 / (100.0 * D**2)
    S = S - 14.0 * B / (9.0 * D)
    root_S = np.sqrt(S)
    bracket = 196.0 * B * C / (15.0 * D**2) - 343.0 * C**3 / (125.0 * D**3) - 56.0 * A / D
    inner = 147.0 * C**2 / (100.0 * D**2) - 14.0 * B / (3.0 * D) - S - bracket / (4.0 * root_S)
    return 0.5 * np.sqrt(inner) - 0.5 * root_S - 7.0 * C / (20.0 * D)


def contact_radius(gamma_eff: ArrayLike, coeffs: ArrayLike) -> NDArray:
    r"""Contact radius :math:`a(\gamma + \gamma_\mathrm{NL})` of the *n*-term correction.

    Parameters
    ----------
    gamma_eff : float or (...) ndarray
        :math:`\gamma + \gamma_\mathrm{NL}`, mm; values <= 0 give ``a = 0``.
    coeffs : (..., n) ndarray
        Curvature sums from :func:`curvature_coefficients`.

    Returns
    -------
    a : (...) ndarray
        mm.

    Notes
    -----
    The unique positive root :math:`y = a^2` of
    :math:`F(y) = \sum_k \mathbb{A}_k y^k/(2k-1) - (\gamma+\gamma_\mathrm{NL}) = 0`.
    For :math:`n \le 4` it starts from the closed forms (Hertz, Eqs 2.26, 2.30, 2.34) and
    applies two Newton steps, which remove the round-off of the radicals at small
    :math:`a/R`; for :math:`n > 4` Newton starts from the Hertz value :math:`y_0 =
    (\gamma+\gamma_\mathrm{NL})/\mathbb{A}`, an upper bound of the root of the convex
    increasing *F*, and therefore converges monotonically.
    """
    coeffs = np.asarray(coeffs, dtype=float)
    n = coeffs.shape[-1]
    g = np.asarray(gamma_eff, dtype=float)
    shape = np.broadcast_shapes(g.shape, coeffs.shape[:-1])
    g = np.broadcast_to(g, shape)
    cs = [np.broadcast_to(coeffs[..., k], shape) for k in range(n)]
    gp = np.maximum(g, 0.0)
    hertz = gp / cs[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        if n == 1:
            return np.sqrt(hertz)
        if n == 2:
            y = radius_two_term(gp, cs[0], cs[1]) ** 2
        elif n == 3:
            y = radius_three_term(gp, *cs) ** 2
        elif n == 4:
            y = _four_term_y(gp, *cs)
        else:
            y = hertz
        use_hertz = ~(y > 0.0) | (gp * cs[0] < _HERTZ_START) | (n > 4)
        y = np.where(use_hertz, hertz, y)
        iterations = _NEWTON_POLISH if n <= 4 else 60
        for _ in range(iterations):
            F = -gp
            dF = np.zeros(shape)
            for k in range(n, 0, -1):
                F = F + cs[k - 1] * y**k / (2 * k - 1)
                dF = dF + k * cs[k - 1] * y ** (k - 1) / (2 * k - 1)
            step = np.where(dF > 0.0, F / dF, 0.0)
            y = y - step
            if n > 4 and np.all(np.abs(step) <= 1e-15 * np.abs(y)):
                break
    return np.where(gp > 0.0, np.sqrt(np.maximum(y, 0.0)), 0.0)


def corrected_contact(
    gamma_eff: ArrayLike, coeffs: ArrayLike, E_star: ArrayLike
) -> tuple[NDArray, NDArray]:
    r"""Contact radius and force of the *n*-term curvature-corrected nonlocal law.

    Parameters
    ----------
    gamma_eff : float or (...) ndarray
        :math:`\gamma + \gamma_\mathrm{NL}` (Eqs 2.16-2.18), mm.
    coeffs : (..., n) ndarray
        Curvature sums; ``n = 1`` is the nonlocal law of Eq. 1.5, ``n = 2, 3, 4`` the
        corrections of Chapter 2.4.
    E_star : float or (...) ndarray
        Effective modulus, MPa.

    Returns
    -------
    a, P : (...) ndarray
        Contact radius (mm) and force (N).
    """
    a = contact_radius(gamma_eff, coeffs)
    return a, contact_force(a, coeffs, E_star)


@numba.njit(cache=True, fastmath=True)
def _four_term_kernel(g, A, B, C, D, E_star, a_out, P_out):
    for i in range(g.shape[0]):
        gi = max(g[i], 0.0)
        Ai, Bi, Ci, Di = A[i], B[i], C[i], D[i]
        # The two-term root (Eq. 2.26) bounds the four-term root from above; a fixed number of
        # Halley steps on Eq. 2.33 keeps the loop branch-free so that it vectorises.
        y = 2.0 * gi / (Ai + np.sqrt(Ai * Ai + 4.0 * Bi * gi / 3.0))
        for _ in range(_HALLEY_STEPS):
            F = y * (Ai + y * (Bi / 3.0 + y * (Ci / 5.0 + y * Di / 7.0))) - gi
            dF = Ai + y * (2.0 * Bi / 3.0 + y * (3.0 * Ci / 5.0 + y * 4.0 * Di / 7.0))
            d2F = 2.0 * Bi / 3.0 + y * (6.0 * Ci / 5.0 + y * 12.0 * Di / 7.0)
            y -= 2.0 * F * dF / (2.0 * dF * dF - F * d2F)
        a = np.sqrt(y)
        a_out[i] = a
        P_out[i] = (
            4.0
            * E_star[i]
            * a
            * y
            * (Ai / 3.0 + y * (2.0 * Bi / 15.0 + y * (3.0 * Ci / 35.0 + y * 4.0 * Di / 63.0)))
        )


def four_term_contact(
    gamma_eff: ArrayLike,
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    D: ArrayLike,
    E_star: ArrayLike,
) -> tuple[NDArray, NDArray]:
    r"""Compiled four-term law: radius (Eq. 2.34) and force (Eq. 2.35) for many contacts.

    Parameters
    ----------
    gamma_eff : (N,) ndarray
        :math:`\gamma + \gamma_\mathrm{NL}` per contact, mm.
    A, B, C, D : float or (N,) ndarray
        Curvature sums per contact.
    E_star : float or (N,) ndarray
        Effective modulus per contact, MPa.

    Returns
    -------
    a, P : (N,) ndarray
        Contact radius (mm) and force (N), the same values as
        ``corrected_contact(gamma_eff, coeffs, E_star)`` with four terms.

    Notes
    -----
    One compiled loop over contacts (numba, single thread) for particle-mechanics solvers.
    Instead of the radicals of Eq. 2.34 it finds the same root of Eq. 2.33 by three Halley
    steps from the two-term radius (Eq. 2.26, an upper bound of the root); the result agrees
    with :func:`contact_radius` to round-off for :math:`0 \le \gamma+\gamma_\mathrm{NL} \le
    2\min(R_1, R_2)`, and the loop is faster than the radicals.  Then
    :math:`P = 4E^* a^3(\mathbb{A}/3 + 2\mathbb{B}a^2/15 + 3\mathbb{C}a^4/35
    + 4\mathbb{D}a^6/63)`.
    """
    g = np.ascontiguousarray(gamma_eff, dtype=float).reshape(-1)
    n = g.shape[0]
    A, B, C, D, E_star = (
        np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=float), (n,)))
        for v in (A, B, C, D, E_star)
    )
    a = np.empty(n)
    P = np.empty(n)
    _four_term_kernel(g, A, B, C, D, E_star, a, P)
    return a, P
