r"""Semi-mechanistic law for elastic-perfectly plastic spheres (thesis Ch. 3.4-3.6, App. C-E).

Two spheres of equal radius *R* (:math:`\mathbb{A} = 2/R`, :math:`\mathbb{B} = 2/R^3`) under
simple ("SC"), die ("DC", primary contacts) or hydrostatic ("HC") compaction.  The force is
:math:`P = \bar H\sigma_y\pi a^2` (Eq. 3.16) with the contact radius of Eq. 3.17 and the
normalized hardness :math:`\bar H` in five C¹-joined regimes: elastic, elasto-plastic, fully
plastic, low compressibility and elastic volumetric (the last two for DC and HC only).
Material parameters: :math:`\lambda = E/((1-\nu^2)\sigma_y)`, :math:`\zeta = B/\sigma_y` with
the bulk modulus :math:`B = E/(3(1-2\nu))`.

Decisions where the thesis text is ambiguous or wrong (each one is tested):

* Eq. 3.29 says :math:`\mathbb{A} = 1/2R`; for equal spheres :math:`\mathbb{A} = 2/R`, so
  :math:`\mathbb{A}(R_1+R_2) = 4` (not 1), and the exponential reads
  :math:`\exp(0.7073/\lambda^{0.6547}) - 1` as in Eq. 3.25 (the printed
  :math:`\exp(\dots - 1)` is a misplaced parenthesis).  With these, :math:`c_2 = 1` at
  :math:`\lambda_\mathrm{min} = 22.09`, the thesis's 22.08 (:func:`minimum_lambda` solves
  Eq. 3.27 with the unrounded constants).
* Eq. 3.40 as printed lost the exponent *r* of its second bracket; equating the slopes of
  Eq. 3.32 at the two inflection points requires it, and it is applied here.
* The summary after Eq. 3.52 gives the elastic volumetric regime the interval of the low
  compressibility regime; it applies beyond the zero porosity limit,
  :math:`\gamma > \gamma_\mathrm{zp}`.
* C¹ continuity at :math:`\gamma|_{\bar H_\mathrm{max}}` needs :math:`c_2 > 1` strictly (at
  :math:`c_2 = 1` Eq. 3.26 gives the slope :math:`c_1/\gamma`); the law accepts
  :math:`\lambda \ge \lambda_\mathrm{min}` as the thesis does.
* Eqs 3.54-3.56 (secondary die contacts) are fitted in millimetres for *R* = 10 mm and are
  used as printed.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from ._constants import LOADINGS, THESIS_CONSTANTS, MaterialConstants
from ._errors import ContactError

__all__ = [
    "REGIMES",
    "SemiMechanisticLaw",
    "inflection_offset",
    "inverse_density",
    "minimum_hardness_displacement",
    "minimum_lambda",
    "radius_coefficients",
    "secondary_density_product",
    "secondary_displacement",
    "softening_shift",
    "zero_porosity_limit",
]

REGIMES = (
    "elastic",
    "elasto-plastic",
    "fully plastic",
    "low compressibility",
    "elastic volumetric",
)


def radius_coefficients(
    lam: ArrayLike, loading: str, constants: MaterialConstants = THESIS_CONSTANTS
) -> tuple[NDArray, NDArray, NDArray]:
    r"""Radius parameters :math:`\mathcal{D}_1, \mathcal{D}_3, \mathcal{D}_5` (Eq. 3.19).

    Parameters
    ----------
    lam : float or ndarray
        :math:`\lambda = E/((1-\nu^2)\sigma_y)`.
    loading : {"SC", "DC", "HC"}
        Loading configuration.
    constants : MaterialConstants
        Tables 3.3-3.4 by default.

    Returns
    -------
    D1, D3, D5 : ndarray

    Notes
    -----
    .. math:: \mathcal{D}_i = \left(b_i^\mathrm{LC}\right)^{i/2}
              \alpha_i\tanh\left(\beta_i\lambda^{\delta_i}\right),\quad i = 1, 3, 5
    """
    _check_loading(loading)
    lam = np.asarray(lam, dtype=float)
    D = tuple(
        b ** (i / 2) * alpha * np.tanh(beta * lam**delta)
        for i, b, alpha, beta, delta in zip(
            (1, 3, 5),
            constants.b[loading],
            constants.alpha,
            constants.beta,
            constants.delta,
            strict=True,
        )
    )
    return D[0], D[1], D[2]


def _check_loading(loading: str) -> None:
    if loading not in LOADINGS:
        raise ContactError(f"loading must be one of {LOADINGS}, got {loading!r}")


def _c2(lam: ArrayLike, A_sum: float, constants: MaterialConstants) -> NDArray:
    """Eq. 3.27 with Eqs 3.22, 3.24, 3.25; ``A_sum`` is A (R1 + R2) (= 4 for equal spheres)."""
    lam = np.asarray(lam, dtype=float)
    h0, h1, h2 = constants.h_max
    g0, g1 = constants.gamma_h_max
    hy = constants.yield_hardness
    h_max = h0 * np.tanh(h1 * lam**h2)
    # gamma|Hmax / gamma_y with gamma_y = (3 hy pi / (2 lam))^2 / A (Eq. 3.22)
    ratio = A_sum * (np.exp(g0 / lam**g1) - 1.0) * (2.0 * lam / (3.0 * hy * np.pi)) ** 2
    # lam A^(1/2) gamma_y^(1/2) / (3 pi) = hy / 2
    return np.log(ratio) * (0.5 * hy) / (h_max - hy)


def minimum_lambda(constants: MaterialConstants = THESIS_CONSTANTS) -> float:
    r"""Lower validity bound of :math:`\lambda`, the root of :math:`c_2 = 1` (Eq. 3.29).

    Parameters
    ----------
    constants : MaterialConstants
        Fitted constants (thesis values by default).

    Returns
    -------
    lam_min : float
        About 22.09 for the thesis's constants (the thesis reports 22.08).

    Notes
    -----
    For equal spheres :math:`\mathbb{A}(R_1+R_2) = 4` and

    .. math:: c_2 = \frac{\bar H_y}{2(\bar H_\mathrm{max} - \bar H_y)}
              \ln\left[\frac{16\lambda^2}{(3\bar H_y\pi)^2}
              \left(e^{0.7073/\lambda^{0.6547}} - 1\right)\right] = 1,
              \quad \bar H_y = 1.1

    (Eq. 3.29: :math:`0.1774 = 0.55/3.101`, :math:`0.0372 = 4/(3.3\pi)^2`,
    :math:`0.3547 = 1.1/3.101`).  :math:`c_2` is not monotonic (it also exceeds 1 at tiny
    :math:`\lambda`, where the fits are meaningless), so the admissible range starts at the
    last upward crossing of :math:`c_2 = 1` on a logarithmic scan, refined by Brent's method.
    """
    h0, h1, h2 = constants.h_max
    # Hmax > Hy  <=>  lam > (artanh(Hy/h0)/h1)^(1/h2)
    lam_low = (np.arctanh(constants.yield_hardness / h0) / h1) ** (1.0 / h2) * 1.001
    grid = np.geomspace(lam_low, 1.0e6, 400)
    with np.errstate(over="ignore"):
        f = _c2(grid, 4.0, constants) - 1.0
    up = np.flatnonzero((f[:-1] < 0.0) & (f[1:] >= 0.0))
    if up.size == 0:
        raise ContactError("c2 = 1 has no root for these constants")
    i = up[-1]
    return float(brentq(lambda x: _c2(x, 4.0, constants) - 1.0, grid[i], grid[i + 1], xtol=1e-13))


def softening_shift(x_min: ArrayLike, q: ArrayLike) -> NDArray:
    r"""Phase :math:`s(\gamma|_{\bar H_\mathrm{min}}, q)` of the fully plastic law (Eq. 3.31).

    Parameters
    ----------
    x_min : float or ndarray
        :math:`(\gamma|_{\bar H_\mathrm{min}} - \gamma|_{\bar H_\mathrm{max}})/(R_1+R_2)`.
    q : float or ndarray
        Softening rate (Eq. 3.44).

    Returns
    -------
    s : ndarray
        rad.

    Notes
    -----
    .. math:: s = x_\mathrm{min} - \tan^{-1}\left[2q\,\mathrm{csch}(2q\,x_\mathrm{min})\right]

    which puts the stationary point of :math:`\tanh(qx)\cos(x - s)` at
    :math:`x = x_\mathrm{min}`.
    """
    x_min, q = np.asarray(x_min, dtype=float), np.asarray(q, dtype=float)
    return x_min - np.arctan(2.0 * q / np.sinh(2.0 * q * x_min))


def inflection_offset(s: ArrayLike, q: ArrayLike, r: ArrayLike) -> NDArray:
    r"""Approximate inflection point of the fully plastic hardness (Eqs 3.39, E.5-E.6).

    Parameters
    ----------
    s : float or ndarray
        Phase from :func:`softening_shift`, rad.
    q, r : float or ndarray
        Softening parameters (Eqs 3.44-3.45).

    Returns
    -------
    x : ndarray
        :math:`(\gamma|_{\bar H''=0} - \gamma|_{\bar H_\mathrm{max}})/2R`, the positive root of
        the quadratic truncation (Eq. E.4) of :math:`\bar H'' = 0` (Eq. E.3).

    Notes
    -----
    .. math:: x = \frac{3r\tan s + \left[3(2q^2+3)(r-1)(2r+1) + 9(2r^2-1)\tan^2 s\right]^{1/2}}
              {(2q^2+3)(2r+1) + 3(r+1)\tan^2 s}
    """
    s, q, r = (np.asarray(v, dtype=float) for v in (s, q, r))
    t = np.tan(s)
    den = (2.0 * q**2 + 3.0) * (2.0 * r + 1.0) + 3.0 * (r + 1.0) * t**2
    disc = 3.0 * (2.0 * q**2 + 3.0) * (r - 1.0) * (2.0 * r + 1.0) + 9.0 * (2.0 * r**2 - 1.0) * t**2
    return (3.0 * r * t + np.sqrt(disc)) / den


def quintic_coefficients(
    D1: float, D3: float, D5: float, R: float, Gamma: float, loading: str
) -> NDArray:
    r"""Coefficients of the quintics for :math:`\gamma|_{\bar H_\mathrm{min}}` (Eqs D.2, D.4).

    Parameters
    ----------
    D1, D3, D5 : float
        Radius parameters (Eq. 3.19).
    R : float
        Particle radius, mm.
    Gamma : float
        Density product at the minimum (Eq. 3.33).
    loading : {"DC", "HC"}

    Returns
    -------
    coefficients : (6,) ndarray
    """
    pi2 = np.pi**2
    if loading == "DC":
        return np.array(
            [
                pi2 * D5**2 / (32.0 * R**3),
                -pi2 * D3 * D5 / (8.0 * R**2),
                pi2 * D3**2 / (8.0 * R) + pi2 * D1 * D5 / (4.0 * R),
                -pi2 * D1 * D3 / 2.0,
                pi2 * D1**2 * R / 2.0 + 72.0 * R * Gamma,
                -144.0 * R**2 * Gamma,
            ]
        )
    if loading == "HC":
        return np.array(
            [
                pi2 * D5**2 / 32.0 + 4.5 * Gamma,
                -(pi2 * D3 * D5 * R / 8.0 + 45.0 * R * Gamma),
                pi2 * D3**2 * R**2 / 8.0 + pi2 * D1 * D5 * R**2 / 4.0 + 180.0 * R**2 * Gamma,
                -(pi2 * D1 * D3 * R**3 / 2.0 + 360.0 * R**3 * Gamma),
                pi2 * D1**2 * R**4 / 2.0 + 360.0 * R**4 * Gamma,
                -144.0 * R**5 * Gamma,
            ]
        )
    raise ContactError(f"the minimum-hardness quintic exists for 'DC' and 'HC', got {loading!r}")


def minimum_hardness_displacement(
    lam: float, R: float, loading: str, constants: MaterialConstants = THESIS_CONSTANTS
) -> float:
    r"""Displacement :math:`\gamma^\mathrm{LC}|_{\bar H_\mathrm{min}}` at the minimum hardness.

    Parameters
    ----------
    lam : float
        :math:`\lambda`.
    R : float
        Particle radius, mm.
    loading : {"SC", "DC", "HC"}
    constants : MaterialConstants

    Returns
    -------
    gamma_min : float
        mm.  SC: :math:`R_1 + R_2 = 2R` (the particle flattens to a disc).  DC, HC: the single
        positive real root of the quintic of Eq. D.2 or D.4, i.e. of
        :math:`\rho_V^\mathrm{LC,contact}\rho_S^\mathrm{LC,contact} = \Gamma` (Eq. 3.33,
        Table 3.5) with *a* from Eq. 3.17.
    """
    _check_loading(loading)
    if loading == "SC":
        return 2.0 * R
    D1, D3, D5 = (float(d) for d in radius_coefficients(lam, loading, constants))
    roots = np.roots(quintic_coefficients(D1, D3, D5, R, constants.Gamma, loading))
    real = roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots)].real
    positive = real[real > 0.0]
    if positive.size != 1:
        raise ContactError(
            f"expected one positive real root of the {loading} quintic, got {roots}"
        )
    return float(positive[0])


def inverse_density(gamma: ArrayLike, R: float, loading: str) -> NDArray:
    r"""Inverse relative density :math:`\chi = V_\mathrm{voro}/V_\mathrm{particle}` (Eq. 3.47).

    Parameters
    ----------
    gamma : float or ndarray
        Contact displacement, mm.
    R : float
        Particle radius, mm.
    loading : {"DC", "HC"}

    Returns
    -------
    chi : ndarray

    Notes
    -----
    .. math:: \chi^\mathrm{DC} = \frac{6}{\pi}\left(1 - \frac{\gamma}{2R}\right),\quad
              \chi^\mathrm{HC} = \frac{6}{\pi}\left(1 - \frac{\gamma}{2R}\right)^3
    """
    x = 1.0 - np.asarray(gamma, dtype=float) / (2.0 * R)
    if loading == "DC":
        return 6.0 / np.pi * x
    if loading == "HC":
        return 6.0 / np.pi * x**3
    raise ContactError(f"the Voronoi cell is defined for 'DC' and 'HC', got {loading!r}")


def _displacement_from_chi(chi: float, R: float, loading: str) -> float:
    """Eq. 3.47."""
    if loading == "DC":
        return 2.0 * R * (1.0 - np.pi * chi / 6.0)
    return 2.0 * R * (1.0 - np.cbrt(np.pi * chi / 6.0))


def zero_porosity_limit(loading: str) -> float:
    r"""Zero porosity limit :math:`\gamma/2R` at :math:`V_\mathrm{voro} = V_p` (Eqs 3.12-3.13).

    Parameters
    ----------
    loading : {"DC", "HC"}

    Returns
    -------
    limit : float
        :math:`1 - \pi/6 \simeq 0.476` (DC), :math:`1 - (\pi/6)^{1/3} \simeq 0.194` (HC).
    """
    return _displacement_from_chi(1.0, 0.5, loading)


def secondary_displacement(
    gamma: ArrayLike, lam: float, constants: MaterialConstants = THESIS_CONSTANTS
) -> NDArray:
    r"""Secondary die contact displacement :math:`\gamma_s = \tau\gamma^\omega` (Eqs 3.54-3.56).

    Parameters
    ----------
    gamma : float or ndarray
        Primary contact displacement, **mm** (fit for R = 10 mm, :math:`\gamma/2R \le 0.1`).
    lam : float
        :math:`\lambda`.
    constants : MaterialConstants

    Returns
    -------
    gamma_s : ndarray
        mm.

    Notes
    -----
    .. math:: \tau = \left[1480.8863\tanh\left(5.0261\times10^{-5}\lambda^{1.2889}\right)
              \right]^{-1},\quad \omega = 5.7775\tanh\left(0.0159\lambda^{0.6146}\right)
    """
    t0, t1, t2 = constants.tau
    w0, w1, w2 = constants.omega
    tau = 1.0 / (t0 * np.tanh(t1 * lam**t2))
    omega = w0 * np.tanh(w1 * lam**w2)
    return tau * np.maximum(np.asarray(gamma, dtype=float), 0.0) ** omega


def secondary_density_product(contact_area: ArrayLike, gamma: ArrayLike, R: float) -> NDArray:
    r"""Density product :math:`\rho_V\rho_S` of a secondary die contact (Eq. 3.57).

    Parameters
    ----------
    contact_area : float or ndarray
        Area of the secondary contact, mm².
    gamma : float or ndarray
        Primary contact displacement, mm.
    R : float
        Particle radius, mm.

    Returns
    -------
    product : ndarray
        The low compressibility regime of the secondary contacts starts where it equals
        :math:`\Gamma` (Eq. 3.33).

    Notes
    -----
    .. math:: \rho_V^\mathrm{DC,contact}\rho_S^\mathrm{DC,contact}
              = \frac{\pi S_\mathrm{contact}}{144R^2(1-\gamma/2R)^2}
    """
    x = 1.0 - np.asarray(gamma, dtype=float) / (2.0 * R)
    return np.pi * np.asarray(contact_area) / (144.0 * R**2 * x**2)


# Layout of the parameter vector handed to the compiled kernel.
(
    _LAM, _SQRT_A, _G_Y, _H_MAX, _G_HMAX, _C1, _C2, _TWO_R, _Q, _R_EXP, _S, _P, _G_HMIN,
    _H_MIN, _U, _L, _CHI_MIN, _CHI_ZP, _G_ZP, _ZETA, _LC, _K1, _K3, _K5, _SIGMA_Y,
) = range(25)  # fmt: skip


@numba.njit(cache=True)
def _chi(g, w):
    x = 1.0 - g / w[_TWO_R]
    if w[_LC] == 1.0:
        return 6.0 / np.pi * x, -6.0 / np.pi / w[_TWO_R]
    return 6.0 / np.pi * x**3, -18.0 / np.pi * x**2 / w[_TWO_R]


@numba.njit(cache=True)
def _branch(k, g, w):
    """Hardness and its slope dH/dgamma of regime k at displacement g."""
    if k == 0:
        c = 2.0 / (3.0 * np.pi) * w[_LAM] * w[_SQRT_A]
        return c * np.sqrt(g), 0.5 * c / np.sqrt(g)
    if k == 1:
        L = np.log(w[_G_HMAX] / g)
        c1, c2 = w[_C1], w[_C2]
        return w[_H_MAX] - c1 * L**c2, c1 * c2 * L ** (c2 - 1.0) / g
    if k == 2:
        x = (g - w[_G_HMAX]) / w[_TWO_R]
        q, r = w[_Q], w[_R_EXP]
        T = np.tanh(q * x)
        C = np.cos(x - w[_S])
        base = T * C
        dbase = q * (1.0 - T * T) * C - T * np.sin(x - w[_S])
        H = w[_H_MAX] - w[_P] * base**r
        return H, -w[_P] * r * base ** (r - 1.0) * dbase / w[_TWO_R]
    chi, dchi = _chi(g, w)
    if k == 3:
        span = w[_CHI_ZP] - w[_CHI_MIN]
        t = (chi - w[_CHI_MIN]) / span
        inner = 1.0 - w[_L] * t * t
        H = w[_H_MIN] - w[_U] * np.log(inner)
        return H, w[_U] * 2.0 * w[_L] * t / (inner * span) * dchi
    return w[_ZETA] * (1.0 - chi), -w[_ZETA] * dchi


@numba.njit(cache=True)
def _regime(g, w):
    if g <= w[_G_Y]:
        return 0
    if g <= w[_G_HMAX]:
        return 1
    if g <= w[_G_HMIN]:
        return 2
    if g <= w[_G_ZP]:
        return 3
    return 4


@numba.njit(cache=True)
def _evaluate(gamma, w, a_out, H_out, P_out, regime_out):
    for i in range(gamma.shape[0]):
        g = gamma[i]
        if g > w[_TWO_R] or g != g:
            a_out[i] = np.nan
            H_out[i] = np.nan
            P_out[i] = np.nan
            regime_out[i] = -1
            continue
        if g <= 0.0:
            a_out[i] = 0.0
            H_out[i] = 0.0
            P_out[i] = 0.0
            regime_out[i] = 0
            continue
        k = _regime(g, w)
        H = _branch(k, g, w)[0]
        a = np.sqrt(g) * (w[_K1] - g * (w[_K3] - g * w[_K5]))
        a_out[i] = a
        H_out[i] = H
        P_out[i] = H * w[_SIGMA_Y] * np.pi * a * a
        regime_out[i] = k


@numba.njit(cache=True)
def _branch_array(k, gamma, w, H_out, dH_out):
    for i in range(gamma.shape[0]):
        H_out[i], dH_out[i] = _branch(k, gamma[i], w)


class SemiMechanisticLaw:
    r"""Semi-mechanistic contact law of two equal elastic-perfectly plastic spheres (Ch. 3.4).

    Parameters
    ----------
    E : float
        Young's modulus, MPa.
    nu : float
        Poisson's ratio, in (0, 0.5).
    sigma_y : float
        Yield stress, MPa.
    R : float
        Particle radius, mm (:math:`R_1 = R_2 = R`).
    loading : {"SC", "DC", "HC"}
        Simple, die (primary contacts) or hydrostatic compaction.
    constants : MaterialConstants, optional
        Fitted constants; the thesis's by default.

    Raises
    ------
    ContactError
        If :math:`\lambda < \lambda_\mathrm{min}` (Eq. 3.29), for an unknown loading, or
        if the regime boundaries come out of order for the given constants.

    Attributes
    ----------
    lam, zeta : float
        :math:`\lambda = E/((1-\nu^2)\sigma_y)` and :math:`\zeta = E/(3(1-2\nu)\sigma_y)`.
    gamma_y, gamma_h_max, gamma_h_min, gamma_zp : float
        Transition displacements (mm): first yield (Eq. 3.22), maximum hardness (Eq. 3.25),
        minimum hardness (2R for SC, Appendix D otherwise) and zero porosity (Eqs 3.47-3.48;
        ``inf`` for SC).
    h_max, h_min : float
        :math:`\bar H_\mathrm{max}` (Eq. 3.24) and :math:`\bar H_\mathrm{min}` (1 for SC,
        Eq. 3.42 otherwise).
    c1, c2, q, r, s, p : float
        Elasto-plastic and fully plastic parameters (Eqs 3.27-3.28, 3.44-3.45, 3.31,
        3.37/3.43).
    p_sc, p_o, h_min_1, h_min_2 : float
        Intermediate values of Eqs 3.37, 3.40, 3.38 and 3.41 (``nan`` for SC).
    l, u, v_el, chi_min, chi_zp : float
        Low compressibility parameters (Eqs 3.52, 3.50), :math:`V_\mathrm{el}/V_\mathrm{particle}`
        (Eq. 3.51), :math:`\chi` at the minimum and at zero porosity (Eq. 3.48).
    D1, D3, D5 : float
        Radius parameters (Eq. 3.19).

    Notes
    -----
    With :math:`x = (\gamma - \gamma|_{\bar H_\mathrm{max}})/2R`:

    .. math:: \bar H = \begin{cases}
              \frac{2}{3\pi}\lambda\mathbb{A}^{1/2}\gamma^{1/2} & \gamma \le \gamma_y \\
              \bar H_\mathrm{max} - c_1[\ln(\gamma|_{\bar H_\mathrm{max}}/\gamma)]^{c_2}
              & \gamma_y < \gamma \le \gamma|_{\bar H_\mathrm{max}} \\
              \bar H_\mathrm{max} - p^\mathrm{LC}[\tanh(qx)\cos(x - s)]^r
              & \gamma|_{\bar H_\mathrm{max}} < \gamma \le \gamma|_{\bar H_\mathrm{min}} \\
              \bar H_\mathrm{min} - u\ln\{1 - l[(\chi-\chi_\mathrm{min})/
              (\chi_\mathrm{zp}-\chi_\mathrm{min})]^2\}
              & \gamma|_{\bar H_\mathrm{min}} < \gamma \le \gamma_\mathrm{zp} \\
              \zeta(1-\chi) & \gamma > \gamma_\mathrm{zp}
              \end{cases}

    .. math:: a = \mathcal{D}_1\mathbb{A}^{-1/2}\gamma^{1/2}
              - \mathcal{D}_3\frac{\mathbb{B}}{\mathbb{A}^{5/2}}\gamma^{3/2}
              + \mathcal{D}_5\frac{\mathbb{B}^2}{\mathbb{A}^{9/2}}\gamma^{5/2},\qquad
              P = \bar H\sigma_y\pi a^2

    Displacements :math:`\gamma > 2R` give ``nan``; :math:`\gamma \le 0` gives zero.
    """

    def __init__(
        self,
        E: float,
        nu: float,
        sigma_y: float,
        R: float,
        loading: str,
        constants: MaterialConstants = THESIS_CONSTANTS,
    ) -> None:
        _check_loading(loading)
        if not (E > 0 and sigma_y > 0 and R > 0 and 0.0 < nu < 0.5):
            raise ContactError(
                f"need E > 0, sigma_y > 0, R > 0 and 0 < nu < 0.5; got E={E}, nu={nu}, "
                f"sigma_y={sigma_y}, R={R}"
            )
        self.E, self.nu, self.sigma_y, self.R, self.loading = E, nu, sigma_y, R, loading
        self.constants = constants
        self.lam = E / ((1.0 - nu**2) * sigma_y)
        self.zeta = E / (3.0 * (1.0 - 2.0 * nu) * sigma_y)
        lam_min = minimum_lambda(constants)
        if self.lam < lam_min:
            raise ContactError(
                f"lambda = E/((1 - nu^2) sigma_y) = {self.lam:.6g} is below the validity limit "
                f"lambda_min = {lam_min:.4f} of the semi-mechanistic law (c2 >= 1, Eq. 3.29)"
            )
        self._setup()

    # -- parameters ---------------------------------------------------------------------------
    def _setup(self) -> None:
        k, lam, R, two_R = self.constants, self.lam, self.R, 2.0 * self.R
        self.A, self.B = 2.0 / R, 2.0 / R**3
        self.D1, self.D3, self.D5 = (float(d) for d in radius_coefficients(lam, self.loading, k))
        hy = k.yield_hardness
        self.gamma_y = (3.0 * hy * np.pi / (2.0 * lam)) ** 2 / self.A
        self.h_max = k.h_max[0] * np.tanh(k.h_max[1] * lam ** k.h_max[2])
        self.gamma_h_max = two_R * (np.exp(k.gamma_h_max[0] / lam ** k.gamma_h_max[1]) - 1.0)
        log_ratio = np.log(self.gamma_h_max / self.gamma_y)
        self.c2 = (
            log_ratio * lam * np.sqrt(self.A * self.gamma_y) / (3.0 * np.pi * (self.h_max - hy))
        )
        self.c1 = (self.h_max - hy) * log_ratio ** (-self.c2)
        self.q = k.q[0] * np.tanh(k.q[1] * lam ** k.q[2])
        self.r = np.exp(k.r[0] / lam ** k.r[1])

        q = self.q
        x_sc = 1.0 - self.gamma_h_max / two_R
        s_sc = float(softening_shift(x_sc, q))
        self.p_sc = (self.h_max - 1.0) / self._bracket(x_sc, s_sc)
        if self.loading == "SC":
            self.gamma_h_min, self.s, self.p, self.h_min = two_R, s_sc, self.p_sc, 1.0
            self.p_o = self.h_min_1 = self.h_min_2 = np.nan
            self.l = self.u = self.v_el = self.chi_min = self.chi_zp = np.nan
            self.gamma_zp = np.inf
        else:
            self._setup_confined(x_sc, s_sc)
        self._check_order()
        self._w = self._parameter_vector()

    def _bracket(self, x: float, s: float) -> float:
        return float((np.tanh(self.q * x) * np.cos(x - s)) ** self.r)

    def _slope_factor(self, x: float, s: float) -> float:
        """d/dx of [tanh(qx) cos(x - s)]^r divided by r [.]^r (Eq. 3.32 rearranged)."""
        return float(2.0 * self.q / np.sinh(2.0 * self.q * x) - np.tan(x - s))

    def _setup_confined(self, x_sc: float, s_sc: float) -> None:
        k, lam, R, two_R, q, r = self.constants, self.lam, self.R, 2.0 * self.R, self.q, self.r
        self.gamma_h_min = minimum_hardness_displacement(lam, R, self.loading, k)
        x_min = (self.gamma_h_min - self.gamma_h_max) / two_R
        self.s = float(softening_shift(x_min, q))
        # Eq. 3.38: the simple-compression curve evaluated at the confined minimum
        self.h_min_1 = self.h_max - self.p_sc * float(
            (np.tanh(q * x_min) * np.cos(x_min - s_sc)) ** r
        )
        # Eq. 3.40: equal slopes at the two inflection points (Eq. 3.39)
        xi_sc = float(inflection_offset(s_sc, q, r))
        xi_lc = float(inflection_offset(self.s, q, r))
        self.p_o = (
            self.p_sc
            * self._slope_factor(xi_sc, s_sc)
            / self._slope_factor(xi_lc, self.s)
            * self._bracket(xi_sc, s_sc)
            / self._bracket(xi_lc, self.s)
        )
        self.h_min_2 = self.h_max - self.p_o * self._bracket(x_min, self.s)  # Eq. 3.41
        self.h_min = 0.5 * (self.h_min_1 + self.h_min_2)  # Eq. 3.42
        self.p = (self.h_max - self.h_min) / self._bracket(x_min, self.s)  # Eq. 3.43
        # low compressibility and elastic volumetric regimes (Eqs 3.46-3.52)
        zeta = self.zeta
        self.l = 1.0 - 1.0 / (1.0 + k.l[0] * zeta ** k.l[1])
        log_1ml = np.log1p(-self.l)
        self.chi_min = float(inverse_density(self.gamma_h_min, R, self.loading))
        self.v_el = (
            2.0 * self.l * self.h_min + zeta * (1.0 - self.chi_min) * (1.0 - self.l) * log_1ml
        ) / (zeta * (2.0 * self.l + (1.0 - self.l) * log_1ml))
        self.u = (self.h_min - zeta * self.v_el) / log_1ml
        self.chi_zp = 1.0 - self.v_el
        self.gamma_zp = _displacement_from_chi(self.chi_zp, R, self.loading)

    def _check_order(self) -> None:
        bounds = (0.0, self.gamma_y, self.gamma_h_max, self.gamma_h_min)
        if self.loading != "SC":
            bounds = (*bounds, self.gamma_zp, 2.0 * self.R)
        if not all(b0 < b1 for b0, b1 in zip(bounds[:-1], bounds[1:], strict=True)):
            raise ContactError(
                f"regime boundaries out of order for lambda={self.lam:.6g}, "
                f"zeta={self.zeta:.6g}, loading={self.loading}: {bounds}"
            )

    def _parameter_vector(self) -> NDArray:
        w = np.empty(25)
        A, B = self.A, self.B
        w[_LAM], w[_SQRT_A], w[_G_Y], w[_H_MAX] = self.lam, np.sqrt(A), self.gamma_y, self.h_max
        w[_G_HMAX], w[_C1], w[_C2], w[_TWO_R] = self.gamma_h_max, self.c1, self.c2, 2.0 * self.R
        w[_Q], w[_R_EXP], w[_S], w[_P] = self.q, self.r, self.s, self.p
        w[_G_HMIN], w[_H_MIN], w[_U], w[_L] = self.gamma_h_min, self.h_min, self.u, self.l
        w[_CHI_MIN], w[_CHI_ZP], w[_G_ZP] = self.chi_min, self.chi_zp, self.gamma_zp
        w[_ZETA], w[_LC], w[_SIGMA_Y] = (
            self.zeta,
            float(LOADINGS.index(self.loading)),
            self.sigma_y,
        )
        w[_K1] = self.D1 / np.sqrt(A)
        w[_K3] = self.D3 * B / A**2.5
        w[_K5] = self.D5 * B**2 / A**4.5
        return w

    # -- evaluation ---------------------------------------------------------------------------
    @property
    def boundaries(self) -> dict[str, float]:
        """Transition displacements (mm) keyed by the regime that starts there."""
        out = {
            "elasto-plastic": self.gamma_y,
            "fully plastic": self.gamma_h_max,
        }
        if self.loading != "SC":
            out["low compressibility"] = self.gamma_h_min
            out["elastic volumetric"] = self.gamma_zp
        return out

    def evaluate(self, gamma: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        r"""Radius, normalized hardness, force and regime index in one compiled pass.

        Parameters
        ----------
        gamma : float or ndarray
            Contact displacement, mm.

        Returns
        -------
        a, H, P : ndarray
            Contact radius (mm, Eq. 3.17), :math:`\bar H` and force (N, Eq. 3.16).
        regime : int ndarray
            Index into :data:`REGIMES` (-1 outside :math:`[0, 2R]`).
        """
        g = np.asarray(gamma, dtype=float)
        flat = np.ascontiguousarray(g.reshape(-1))
        a, H, P = (np.empty(flat.shape) for _ in range(3))
        regime = np.empty(flat.shape, dtype=np.int64)
        _evaluate(flat, self._w, a, H, P, regime)
        return a.reshape(g.shape), H.reshape(g.shape), P.reshape(g.shape), regime.reshape(g.shape)

    def radius(self, gamma: ArrayLike) -> NDArray:
        """Contact radius *a*, mm (Eq. 3.17)."""
        return self.evaluate(gamma)[0]

    def hardness(self, gamma: ArrayLike) -> NDArray:
        r"""Normalized hardness :math:`\bar H = P/(\sigma_y\pi a^2)` (Eqs 3.20-3.53)."""
        return self.evaluate(gamma)[1]

    def force(self, gamma: ArrayLike) -> NDArray:
        r"""Contact force :math:`P = \bar H\sigma_y\pi a^2`, N (Eq. 3.16)."""
        return self.evaluate(gamma)[2]

    def regime(self, gamma: ArrayLike) -> NDArray:
        """Name of the regime at each displacement (``""`` outside [0, 2R])."""
        index = self.evaluate(gamma)[3]
        names = np.array((*REGIMES, ""))
        return names[index]

    def branch(self, regime: str, gamma: ArrayLike) -> tuple[NDArray, NDArray]:
        r"""Hardness formula of one regime and its slope :math:`\partial\bar H/\partial\gamma`.

        Parameters
        ----------
        regime : str
            One of :data:`REGIMES`.
        gamma : float or ndarray
            Displacement, mm, where the formula is evaluated (it need not lie in the regime).

        Returns
        -------
        H, dH_dgamma : ndarray
            Eqs 3.20/3.21, 3.23/3.26, 3.30/3.32, 3.46, 3.49 and their analytic derivatives.
        """
        k = REGIMES.index(regime)
        if k >= 3 and self.loading == "SC":
            raise ContactError(f"regime {regime!r} does not exist for simple compression")
        g = np.ascontiguousarray(np.asarray(gamma, dtype=float).reshape(-1))
        H, dH = np.empty(g.shape), np.empty(g.shape)
        _branch_array(k, g, self._w, H, dH)
        shape = np.shape(gamma)
        return H.reshape(shape), dH.reshape(shape)

    def secondary(self, gamma: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        r"""Secondary (lateral) die contacts in the small-deformation regime (Ch. 3.6).

        Parameters
        ----------
        gamma : float or ndarray
            Primary contact displacement, mm; :math:`\gamma/2R \le 0.1` (``nan`` beyond).

        Returns
        -------
        a, H, P : ndarray
            Radius (Eq. 3.17), hardness (Eqs 3.20, 3.23) and force (Eq. 3.16) evaluated at
            the secondary displacement :math:`\gamma_s = \tau\gamma^\omega` (Eq. 3.54).
        """
        if self.loading != "DC":
            raise ContactError("secondary contacts exist for die compaction ('DC') only")
        g = np.asarray(gamma, dtype=float)
        gamma_s = secondary_displacement(g, self.lam, self.constants)
        a, H, P, _ = self.evaluate(gamma_s)
        outside = g > 0.1 * 2.0 * self.R
        return tuple(np.where(outside, np.nan, v) for v in (a, H, P))
