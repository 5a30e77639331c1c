r"""Refit the material-function constants of the semi-mechanistic law to FE curves (Ch. 3.4).

The law's constants (:class:`~contact.MaterialConstants`) were fitted by the thesis to its 51
single-particle FE simulations (Table 3.2).  The functions here refit them to a user's own
FE curves, contact radius *a* and normalized hardness :math:`\bar H` against the contact
displacement :math:`\gamma`, one curve per material and loading configuration, starting from
(and defaulting to) the thesis's values.  The stages follow the thesis's calibration order;
each refits one group of constants and leaves the others as given:

* :func:`fit_radius`: :math:`\alpha_i, \beta_i, \delta_i` (Eq. 3.19, Table 3.3) from the
  per-curve :math:`\mathcal{D}_i` of the simple-compression (SC) radii, then
  :math:`b_i^\mathrm{DC}, b_i^\mathrm{HC}` (Eq. 3.19, Table 3.4) from the DC and HC radii.
* :func:`fit_peak`: ``h_max`` (Eq. 3.24) and ``gamma_h_max`` (Eq. 3.25) from the hardness of
  all curves up to their first sampled maximum.
* :func:`fit_softening`: ``q`` (Eq. 3.44) and ``r`` (Eq. 3.45) from the SC hardness.
* :func:`fit_compressibility`: ``l`` (Eq. 3.52) from the DC and HC hardness beyond the
  minimum.

:func:`refit` runs the four stages in this order.  The radius stage is linear in
:math:`\mathcal{D}_i` for each curve (Eq. 3.17) and in :math:`(b_i^\mathrm{LC})^{i/2}` for each
loading; the material functions :math:`\alpha_i\tanh(\beta_i\lambda^{\delta_i})` are then
fitted to the per-curve :math:`\mathcal{D}_i` of simple compression, as in Fig. 3.12.  The
hardness stages minimise, with :func:`scipy.optimize.least_squares`, the misfit of the full
law's :math:`\bar H(\gamma)` (every curve weighted equally), so each constant is fitted
through the C¹ relations that propagate it (c1, c2, p, s, u, :math:`V_\mathrm{el}`, ...).
``Gamma`` (Eq. 3.33), the yield hardness 1.1 (Eq. 3.22) and the secondary die contact
constants (Eqs 3.55-3.56) are not refitted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares, lsq_linear

from ._constants import LOADINGS, THESIS_CONSTANTS, MaterialConstants
from ._errors import ContactError
from .semimechanistic import SemiMechanisticLaw

__all__ = [
    "ContactCurve",
    "calibrate_radius_parameters",
    "fit_compressibility",
    "fit_peak",
    "fit_radius",
    "fit_softening",
    "law_curve",
    "refit",
]

# residual of a trial constant set for which the law cannot be built (lambda < lambda_min,
# regimes out of order): large against any hardness misfit, so the optimiser steps back
_INVALID = 1.0e3
# each evaluation builds the law of every curve; noise-free data converge in ~10 evaluations,
# noisy data stop at this cap with the misfit at the noise level
_MAX_NFEV = 40


@dataclass(frozen=True)
class ContactCurve:
    r"""One single-particle FE curve: radius and hardness against contact displacement.

    Parameters
    ----------
    E, nu, sigma_y : float
        Young's modulus (MPa), Poisson's ratio and yield stress (MPa) of the particle.
    R : float
        Particle radius, mm.
    loading : {"SC", "DC", "HC"}
        Loading configuration.
    gamma : (n,) array_like
        Two-particle contact displacement :math:`\gamma`, mm, in (0, 2R); for a particle
        pressed by a rigid wall by :math:`\delta`, :math:`\gamma = 2\delta`.
    radius : (n,) array_like
        Contact radius *a*, mm.
    hardness : (n,) array_like
        Normalized hardness :math:`\bar H = P/(\sigma_y\pi a^2)`.
    """

    E: float
    nu: float
    sigma_y: float
    R: float
    loading: str
    gamma: NDArray
    radius: NDArray
    hardness: NDArray

    def __post_init__(self) -> None:
        if self.loading not in LOADINGS:
            raise ContactError(f"loading must be one of {LOADINGS}, got {self.loading!r}")
        arrays = {}
        for name in ("gamma", "radius", "hardness"):
            arrays[name] = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            object.__setattr__(self, name, arrays[name])
        if not arrays["gamma"].shape == arrays["radius"].shape == arrays["hardness"].shape:
            raise ContactError(
                "gamma, radius and hardness must have the same length, got "
                f"{[a.size for a in arrays.values()]}"
            )
        g = arrays["gamma"]
        if g.size < 4 or np.any(np.diff(g) <= 0) or g[0] <= 0 or g[-1] >= 2 * self.R:
            raise ContactError("gamma must hold >= 4 increasing values inside (0, 2R)")

    @property
    def lam(self) -> float:
        r""":math:`\lambda = E/((1-\nu^2)\sigma_y)`."""
        return self.E / ((1.0 - self.nu**2) * self.sigma_y)

    def law(self, constants: MaterialConstants) -> SemiMechanisticLaw:
        """The semi-mechanistic law of this curve's material and loading."""
        return SemiMechanisticLaw(self.E, self.nu, self.sigma_y, self.R, self.loading, constants)


def _radius_basis(gamma: NDArray, R: float) -> NDArray:
    """Columns of Eq. 3.17 multiplying D1, D3, D5 (with the signs) for R1 = R2 = R."""
    A, B = 2.0 / R, 2.0 / R**3
    return np.column_stack(
        [
            gamma**0.5 / np.sqrt(A),
            -(B / A**2.5) * gamma**1.5,
            (B**2 / A**4.5) * gamma**2.5,
        ]
    )


def calibrate_radius_parameters(curve: ContactCurve) -> NDArray:
    r"""Radius parameters :math:`\mathcal{D}_1, \mathcal{D}_3, \mathcal{D}_5` of one curve.

    Parameters
    ----------
    curve : ContactCurve

    Returns
    -------
    D : (3,) ndarray
        Linear least-squares solution of Eq. 3.17 for the curve's (:math:`\gamma`, *a*).

    Notes
    -----
    .. math:: a = \mathcal{D}_1\mathbb{A}^{-1/2}\gamma^{1/2}
              - \mathcal{D}_3\frac{\mathbb{B}}{\mathbb{A}^{5/2}}\gamma^{3/2}
              + \mathcal{D}_5\frac{\mathbb{B}^2}{\mathbb{A}^{9/2}}\gamma^{5/2},
              \quad \mathbb{A} = 2/R,\ \mathbb{B} = 2/R^3 \qquad (3.17)
    """
    basis = _radius_basis(curve.gamma, curve.R)
    scale = np.linalg.norm(basis, axis=0)
    D, *_ = np.linalg.lstsq(basis / scale, curve.radius, rcond=None)
    return D / scale


def _material_function(params: NDArray, lam: NDArray) -> NDArray:
    alpha, beta, delta = params
    return alpha * np.tanh(beta * lam**delta)


def fit_radius(
    curves: Sequence[ContactCurve], base: MaterialConstants = THESIS_CONSTANTS
) -> MaterialConstants:
    r"""Refit :math:`\alpha_i, \beta_i, \delta_i` and :math:`b_i^\mathrm{LC}` (Eq. 3.19).

    Parameters
    ----------
    curves : sequence of ContactCurve
        The (:math:`\gamma`, *a*) data are used.
    base : MaterialConstants
        Starting values and the constants kept when a group cannot be fitted.

    Returns
    -------
    MaterialConstants
        ``alpha``, ``beta``, ``delta`` refitted from the simple-compression curves
        (kept from ``base`` if there are none; at least 3 distinct :math:`\lambda` are
        needed), ``b["DC"]``, ``b["HC"]`` refitted from the curves of that loading (kept if
        there are none); ``b["SC"]`` stays 1 by definition.

    Notes
    -----
    .. math:: \mathcal{D}_i = \left(b_i^\mathrm{LC}\right)^{i/2}
              \alpha_i\tanh\left(\beta_i\lambda^{\delta_i}\right),\quad i = 1, 3, 5
              \qquad (3.19)

    Step 1 (SC, :math:`b_i^\mathrm{SC} = 1`): :math:`\mathcal{D}_i` of every curve by
    :func:`calibrate_radius_parameters`, then :math:`(\alpha_i, \beta_i, \delta_i)` by
    least squares on :math:`\mathcal{D}_i(\lambda)` (Fig. 3.12).  Step 2 (DC, HC): with the
    material functions fixed, Eq. 3.17 is linear in :math:`c_i = (b_i^\mathrm{LC})^{i/2}`
    over all curves of the loading; :math:`c_i \ge 0` by bounded linear least squares and
    :math:`b_i^\mathrm{LC} = c_i^{2/i}`.
    """
    sc = [c for c in curves if c.loading == "SC"]
    alpha, beta, delta = base.alpha, base.beta, base.delta
    if sc:
        lam = np.array([c.lam for c in sc])
        if np.unique(lam).size < 3:
            raise ContactError(
                "fitting alpha, beta, delta needs SC curves of >= 3 distinct lambda"
            )
        D = np.array([calibrate_radius_parameters(c) for c in sc])
        fitted = []
        for i in range(3):
            start = np.array([base.alpha[i], base.beta[i], base.delta[i]])
            result = least_squares(
                lambda p, i=i: (_material_function(p, lam) - D[:, i]) / np.abs(D[:, i]).max(),
                start,
                bounds=(0.0, np.inf),
                x_scale="jac",
                xtol=1e-14,
                ftol=1e-14,
                gtol=1e-14,
            )
            fitted.append(result.x)
        alpha, beta, delta = (tuple(float(p[j]) for p in fitted) for j in range(3))
    b = dict(base.b)
    for loading in ("DC", "HC"):
        confined = [c for c in curves if c.loading == loading]
        if not confined:
            continue
        rows = []
        for c in confined:
            m = np.array(
                [
                    _material_function(np.array(p), c.lam)
                    for p in zip(alpha, beta, delta, strict=True)
                ]
            )
            rows.append(_radius_basis(c.gamma, c.R) * m)
        basis = np.vstack(rows)
        scale = np.linalg.norm(basis, axis=0)
        target = np.concatenate([c.radius for c in confined])
        c_i = lsq_linear(basis / scale, target, bounds=(0.0, np.inf), tol=1e-14).x / scale
        b[loading] = tuple(float(ci ** (2.0 / i)) for ci, i in zip(c_i, (1, 3, 5), strict=True))
    return replace(base, alpha=alpha, beta=beta, delta=delta, b=b)


def _fit_hardness(
    curves: Sequence[ContactCurve],
    base: MaterialConstants,
    fields: tuple[str, ...],
    masks: Sequence[NDArray],
) -> MaterialConstants:
    """Least squares of the law's hardness over ``masks`` for the named constant groups."""
    sizes = [len(getattr(base, f)) for f in fields]
    split = np.cumsum(sizes)[:-1]

    def constants(p: NDArray) -> MaterialConstants:
        groups = zip(fields, np.split(p, split), strict=True)
        return replace(base, **{f: tuple(float(v) for v in g) for f, g in groups})

    data = [
        (c, c.gamma[m], c.hardness[m] / np.sqrt(m.sum()))
        for c, m in zip(curves, masks, strict=True)
    ]
    n_res = sum(d[1].size for d in data)

    def residuals(p: NDArray) -> NDArray:
        k = constants(p)
        out = []
        try:
            for c, g, h in data:
                out.append(c.law(k).hardness(g) / np.sqrt(g.size) - h)
        except ValueError:
            return np.full(n_res, _INVALID)
        r = np.concatenate(out)
        return np.where(np.isfinite(r), r, _INVALID)

    start = np.concatenate([np.asarray(getattr(base, f), dtype=float) for f in fields])
    result = least_squares(
        residuals,
        start,
        bounds=(0.0, np.inf),
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=_MAX_NFEV,
    )
    return constants(result.x)


def _first_peak(hardness: NDArray) -> int:
    """Index of the sampled maximum of H before its first fall by 5 % (the fully plastic dip).

    The global maximum will not do: confined curves rise above it in the low
    compressibility regime; the 5 % margin keeps the search robust to noise.
    """
    running = np.maximum.accumulate(hardness)
    fall = np.flatnonzero(hardness < 0.95 * running)
    end = fall[0] if fall.size else hardness.size
    return int(np.argmax(hardness[:end]))


def fit_peak(
    curves: Sequence[ContactCurve], base: MaterialConstants = THESIS_CONSTANTS
) -> MaterialConstants:
    r"""Refit the maximum hardness and its displacement against λ (Eqs 3.24-3.25).

    Parameters
    ----------
    curves : sequence of ContactCurve
        Curves of any loading (the elastic and elasto-plastic regimes do not depend on it);
        at least 3 distinct :math:`\lambda`.
    base : MaterialConstants

    Returns
    -------
    MaterialConstants
        ``h_max`` and ``gamma_h_max`` refitted, the others as in ``base``.

    Notes
    -----
    .. math:: \bar H_\mathrm{max} = h_0\tanh\left(h_1\lambda^{h_2}\right) \quad (3.24),
              \qquad \gamma|_{\bar H_\mathrm{max}} = (R_1+R_2)
              \left[\exp\left(g_0/\lambda^{g_1}\right) - 1\right] \quad (3.25)

    fitted through Eqs 3.20, 3.22, 3.23, 3.27-3.28 to the samples before each curve's
    sampled maximum of :math:`\bar H` (where the elastic and elasto-plastic regimes hold).
    """
    if np.unique([c.lam for c in curves]).size < 3:
        raise ContactError("fitting h_max and gamma_h_max needs curves of >= 3 distinct lambda")
    masks = [np.arange(c.gamma.size) < _first_peak(c.hardness) for c in curves]
    return _fit_hardness(curves, base, ("h_max", "gamma_h_max"), masks)


def fit_softening(
    curves: Sequence[ContactCurve], base: MaterialConstants = THESIS_CONSTANTS
) -> MaterialConstants:
    r"""Refit the fully plastic softening functions :math:`q(\lambda)`, :math:`r(\lambda)`.

    Parameters
    ----------
    curves : sequence of ContactCurve
        Only the simple-compression curves are used (the thesis calibrates q and r there,
        since the initial softening is fairly independent of the loading); the constants are
        kept from ``base`` if there are none, and at least 3 distinct :math:`\lambda` are
        needed otherwise.
    base : MaterialConstants

    Returns
    -------
    MaterialConstants
        ``q`` and ``r`` refitted, the others as in ``base``.

    Notes
    -----
    .. math:: q = q_0\tanh\left(q_1\lambda^{q_2}\right) \quad (3.44), \qquad
              r = \exp\left(r_0/\lambda^{r_1}\right) \quad (3.45)

    fitted through Eqs 3.30-3.31 and 3.37 (:math:`\gamma^\mathrm{SC}|_{\bar H_\mathrm{min}}
    = 2R`, :math:`\bar H^\mathrm{SC}_\mathrm{min} = 1`) to the whole curves.
    """
    sc = [c for c in curves if c.loading == "SC"]
    if not sc:
        return base
    if np.unique([c.lam for c in sc]).size < 3:
        raise ContactError("fitting q and r needs SC curves of >= 3 distinct lambda")
    masks = [np.ones(c.gamma.size, dtype=bool) for c in sc]
    return _fit_hardness(sc, base, ("q", "r"), masks)


def fit_compressibility(
    curves: Sequence[ContactCurve], base: MaterialConstants = THESIS_CONSTANTS
) -> MaterialConstants:
    r"""Refit the low compressibility function :math:`l(\zeta)` (Eq. 3.52).

    Parameters
    ----------
    curves : sequence of ContactCurve
        Only the die and hydrostatic curves are used (*l* does not depend on the
        loading, Fig. 3.18); kept from ``base`` if there are none, and at least 2 distinct
        :math:`\zeta` are needed otherwise.
    base : MaterialConstants

    Returns
    -------
    MaterialConstants
        ``l`` refitted, the others as in ``base``.

    Notes
    -----
    .. math:: l = 1 - \frac{1}{1 + l_0\zeta^{l_1}} \qquad (3.52)

    fitted through Eqs 3.46-3.51 (u and :math:`V_\mathrm{el}` from C¹ continuity) to the
    samples beyond each curve's sampled minimum of :math:`\bar H` after its maximum.
    """
    confined = [c for c in curves if c.loading in ("DC", "HC")]
    if not confined:
        return base
    zeta = {c.E / (3.0 * (1.0 - 2.0 * c.nu) * c.sigma_y) for c in confined}
    if len(zeta) < 2:
        raise ContactError("fitting l needs DC/HC curves of >= 2 distinct zeta")
    masks = []
    for c in confined:
        peak = _first_peak(c.hardness)
        trough = peak + int(np.argmin(c.hardness[peak:]))
        masks.append(np.arange(c.gamma.size) >= trough)
    return _fit_hardness(confined, base, ("l",), masks)


def refit(
    curves: Sequence[ContactCurve], base: MaterialConstants = THESIS_CONSTANTS
) -> MaterialConstants:
    r"""Refit all material-function constants of the law to single-particle FE curves.

    Parameters
    ----------
    curves : sequence of ContactCurve
        Radius and hardness curves, one per material and loading configuration.
    base : MaterialConstants
        Starting values, and the values of the constants that the curves cannot determine
        (e.g. ``b["HC"]`` without hydrostatic curves); the thesis's by default.

    Returns
    -------
    MaterialConstants
        :func:`fit_radius`, :func:`fit_peak`, :func:`fit_softening` and
        :func:`fit_compressibility` applied in turn (Eqs 3.19, 3.24-3.25, 3.44-3.45, 3.52),
        with, when simple-compression curves are given, a joint refit of ``h_max``,
        ``gamma_h_max``, ``q`` and ``r`` (whole SC curves, confined curves up to their
        maximum) before the last stage.
    """
    constants = fit_radius(curves, base)
    constants = fit_peak(curves, constants)
    constants = fit_softening(curves, constants)
    if any(c.loading == "SC" for c in curves):
        # joint polish: the fully plastic curves also locate the maximum, which the
        # flat top of H leaves poorly determined from the pre-peak samples alone
        masks = [
            np.ones(c.gamma.size, dtype=bool)
            if c.loading == "SC"
            else np.arange(c.gamma.size) < _first_peak(c.hardness)
            for c in curves
        ]
        constants = _fit_hardness(curves, constants, ("h_max", "gamma_h_max", "q", "r"), masks)
    return fit_compressibility(curves, constants)


def law_curve(
    E: float,
    nu: float,
    sigma_y: float,
    R: float,
    loading: str,
    gamma: ArrayLike,
    constants: MaterialConstants = THESIS_CONSTANTS,
) -> ContactCurve:
    r"""The law's own radius and hardness curve, e.g. ground truth for testing a refit.

    Parameters
    ----------
    E, nu, sigma_y, R, loading
        As for :class:`~contact.semimechanistic.SemiMechanisticLaw`.
    gamma : (n,) array_like
        Increasing contact displacements inside (0, 2R), mm.
    constants : MaterialConstants
        Constants of the law (the thesis's by default).

    Returns
    -------
    ContactCurve
        *a* (Eq. 3.17) and :math:`\bar H` (Eqs 3.20-3.53) at ``gamma``.
    """
    law = SemiMechanisticLaw(E, nu, sigma_y, R, loading, constants)
    gamma = np.asarray(gamma, dtype=float)
    a, H, _, _ = law.evaluate(gamma)
    return ContactCurve(E, nu, sigma_y, R, loading, gamma, a, H)
