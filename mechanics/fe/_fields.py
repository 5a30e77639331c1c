"""Mechanical fields at the quadrature points of the axisymmetric specimen model."""

from __future__ import annotations

import numpy as np

__all__ = ["FIELD_ATTRS", "point_fields"]

FIELD_ATTRS = {
    "damage": {"units": "1", "long_name": "damage variable D (thesis Eq. 5.13)"},
    "intrinsic_time": {"units": "1", "long_name": "intrinsic time z (thesis Eq. 5.33)"},
    "equivalent_strain": {
        "units": "1",
        "long_name": "von Mises equivalent of the Hencky strain, sqrt(2/3 dev(ln U):dev(ln U))",
    },
    "stress_rr_MPa": {
        "units": "MPa",
        "long_name": "radial Cauchy stress sigma_rr (compression positive)",
    },
    "stress_zz_MPa": {
        "units": "MPa",
        "long_name": "axial Cauchy stress sigma_zz (compression positive)",
    },
    "stress_tt_MPa": {
        "units": "MPa",
        "long_name": "hoop Cauchy stress sigma_theta_theta (compression positive)",
    },
    "stress_rz_MPa": {
        "units": "MPa",
        "long_name": "shear Cauchy stress sigma_rz (sign of -sigma_rz, compression positive)",
    },
    "von_mises_MPa": {"units": "MPa", "long_name": "von Mises equivalent Cauchy stress"},
}
"""Names, units and long names of the fields returned by :func:`point_fields`."""


def point_fields(F: np.ndarray, P: np.ndarray, damage: np.ndarray, z: np.ndarray) -> dict:
    r"""Mechanical fields from the deformation gradient and the first Piola–Kirchhoff stress.

    Parameters
    ----------
    F, P : (3, 3, ...) float ndarray
        Deformation gradient and total first Piola–Kirchhoff stress (MPa, tension
        positive) in FElupe's axisymmetric component order: axial :math:`z`, radial
        :math:`r`, hoop :math:`\theta`.
    damage, z : (...) float ndarray
        Damage :math:`D` and intrinsic time :math:`z` of the material.

    Returns
    -------
    dict of (...) float ndarrays
        The fields of :data:`FIELD_ATTRS`.

    Notes
    -----
    .. math::
        \boldsymbol\sigma = J^{-1} \mathbf P \mathbf F^T, \qquad
        \sigma_\mathrm{vM} = \sqrt{\tfrac32\, \operatorname{dev}\boldsymbol\sigma :
        \operatorname{dev}\boldsymbol\sigma}, \qquad
        \varepsilon_\mathrm{eq} = \sqrt{\tfrac23\, \operatorname{dev}(\ln\mathbf U) :
        \operatorname{dev}(\ln\mathbf U)}

    with :math:`\ln\mathbf U` from the eigenvalues :math:`\lambda_a^2` of
    :math:`\mathbf C = \mathbf F^T\mathbf F` (its invariants equal those of the spatial
    Hencky strain :math:`\ln\mathbf V`). Under incompressible uniaxial stretch
    :math:`\lambda`, :math:`\varepsilon_\mathrm{eq} = |\ln\lambda|`. The stress
    components are reported compression positive, the compax convention (DESIGN.md).
    """
    Fm = np.moveaxis(F, (0, 1), (-2, -1))
    Pm = np.moveaxis(P, (0, 1), (-2, -1))
    J = np.linalg.det(Fm)
    sigma = Pm @ np.swapaxes(Fm, -1, -2) / J[..., None, None]
    s = sigma - np.trace(sigma, axis1=-2, axis2=-1)[..., None, None] / 3.0 * np.eye(3)
    von_mises = np.sqrt(1.5 * np.sum(s * s, axis=(-2, -1)))
    log_stretch = 0.5 * np.log(np.linalg.eigvalsh(np.swapaxes(Fm, -1, -2) @ Fm))
    e = log_stretch - log_stretch.mean(axis=-1, keepdims=True)
    return {
        "damage": np.asarray(damage, dtype=float),
        "intrinsic_time": np.asarray(z, dtype=float),
        "equivalent_strain": np.sqrt(2.0 / 3.0 * np.sum(e * e, axis=-1)),
        "stress_rr_MPa": -sigma[..., 1, 1],
        "stress_zz_MPa": -sigma[..., 0, 0],
        "stress_tt_MPa": -sigma[..., 2, 2],
        "stress_rz_MPa": -sigma[..., 0, 1],
        "von_mises_MPa": von_mises,
    }
