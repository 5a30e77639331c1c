r"""Contact impingement of two contacts on one particle (thesis Eq. 2.37, Fig. 2.8).

Once two contact discs touch, the contacts stop being circular and the nonlocal formulation
no longer applies; the check flags that state.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["impingement_angle", "is_impinged"]


def impingement_angle(
    a1: ArrayLike, gamma1: ArrayLike, a2: ArrayLike, gamma2: ArrayLike, R: ArrayLike
) -> NDArray:
    r"""Angle :math:`\theta_{12}` between two contacts at the onset of impingement (Eq. 2.37).

    Parameters
    ----------
    a1, a2 : float or ndarray
        Effective contact radii :math:`a'_1, a'_2`, mm.
    gamma1, gamma2 : float or ndarray
        Contact displacements of the two contacts, mm; the contact plane lies at
        :math:`R - \gamma/2` from the particle centre.
    R : float or ndarray
        Particle radius, mm.

    Returns
    -------
    theta_12 : ndarray
        rad.

    Notes
    -----
    .. math:: \theta_{12} = \tan^{-1}\left(\frac{a'_1}{R - \gamma_1/2}\right)
              + \tan^{-1}\left(\frac{a'_2}{R - \gamma_2/2}\right)
    """
    R = np.asarray(R, dtype=float)
    return np.arctan(np.asarray(a1) / (R - 0.5 * np.asarray(gamma1))) + np.arctan(
        np.asarray(a2) / (R - 0.5 * np.asarray(gamma2))
    )


def is_impinged(
    theta: ArrayLike,
    a1: ArrayLike,
    gamma1: ArrayLike,
    a2: ArrayLike,
    gamma2: ArrayLike,
    R: ArrayLike,
) -> NDArray:
    r"""Whether two contacts separated by the angle ``theta`` have impinged (Eq. 2.37).

    Parameters
    ----------
    theta : float or ndarray
        Actual angle between the two contact normals, rad.
    a1, gamma1, a2, gamma2, R : float or ndarray
        As in :func:`impingement_angle`.

    Returns
    -------
    impinged : bool ndarray
        ``theta <= theta_12``: the two contact discs touch or overlap.
    """
    return np.asarray(theta) <= impingement_angle(a1, gamma1, a2, gamma2, R)
