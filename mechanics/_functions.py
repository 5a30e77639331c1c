"""Scalar functions of the model, vectorised with NumPy (thesis Eqs 5.13, 5.27, 5.37, 5.38)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def scale_function(
    z: ArrayLike, z_ref: ArrayLike, c: float, s: float, beta_c: float, beta_s: float
) -> np.ndarray:
    r"""Material scale function :math:`f(z)` with fading memory (thesis Eq. 5.27).

    Parameters
    ----------
    z, z_ref : array_like
        Intrinsic time and its value at the last reversal, :math:`z \ge z_\mathrm{ref} \ge 0`.
    c, s, beta_c, beta_s : float
        Scale function parameters.

    Returns
    -------
    ndarray
        :math:`f`; equals 1 at :math:`z = z_\mathrm{ref}`, tends to :math:`f_\infty` as
        :math:`z - z_\mathrm{ref} \to \infty`; :math:`f_\infty = c` at
        :math:`z_\mathrm{ref} = 0` and :math:`f_\infty \to c/s` as
        :math:`z_\mathrm{ref} \to \infty`.

    Notes
    -----
    .. math:: f = f_\infty - (f_\infty - 1)\, e^{-\beta_c (z - z_\mathrm{ref})},
              \quad f_\infty = \frac{c}{s - (s - 1) e^{-\beta_s z_\mathrm{ref}}}
    """
    z, z_ref = np.asarray(z, dtype=float), np.asarray(z_ref, dtype=float)
    f_inf = c / (s - (s - 1.0) * np.exp(-beta_s * z_ref))
    return f_inf - (f_inf - 1.0) * np.exp(-beta_c * (z - z_ref))


def damage_variable(phi: ArrayLike, phi_max: ArrayLike, m: float, p: float) -> np.ndarray:
    r"""Scalar damage variable :math:`D` (thesis Eq. 5.13).

    Parameters
    ----------
    phi, phi_max : array_like
        Deformation measure :math:`\phi = |\mathbf C|` and its running maximum (Eq. 5.15),
        :math:`\phi \le \phi^\mathrm{max}`.
    m, p : float
        Damage parameters, both > 0.

    Returns
    -------
    ndarray
        :math:`D \in [0, 1)`; 0 while :math:`\phi = \phi^\mathrm{max}`.

    Notes
    -----
    .. math:: D = \tanh^p\!\left(\frac{\phi^\mathrm{max} - \phi}{m}\right)
    """
    phi, phi_max = np.asarray(phi, dtype=float), np.asarray(phi_max, dtype=float)
    return np.tanh((phi_max - phi) / m) ** p


def deformation_measure(lam3: ArrayLike) -> np.ndarray:
    r"""Deformation measure :math:`\phi = |\mathbf C|` in uniaxial incompressible loading
    (thesis Eqs 5.14, 5.37).

    Parameters
    ----------
    lam3 : array_like
        Axial stretch :math:`\lambda_3 > 0`.

    Notes
    -----
    .. math:: \phi = \sqrt{\lambda_3^4 + 2/\lambda_3^2}, \qquad
              \lambda_1 = \lambda_2 = \lambda_3^{-1/2} \quad (5.35)
    """
    lam3 = np.asarray(lam3, dtype=float)
    return np.sqrt(lam3**4 + 2.0 / lam3**2)
