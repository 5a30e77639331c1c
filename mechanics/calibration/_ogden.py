r"""Pure hyperelastic (Ogden) fits to uniaxial tension or compression data (Eq. 5.10)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mechanics._errors import MechanicsError
from mechanics.calibration._calibrate import calibrate
from mechanics.calibration._data import CalibrationTest
from mechanics.calibration._result import CalibrationResult


def ogden_test(
    stretch: ArrayLike, nominal_stress: ArrayLike, *, weight: float = 1.0, name: str = ""
) -> CalibrationTest:
    r"""A uniaxial test given as stretch and tension-positive nominal stress.

    Converts to the compax convention (compression positive):
    :math:`\varepsilon = 1 - \lambda`, :math:`\sigma = -P`.

    Parameters
    ----------
    stretch : (n,) array_like of float
        Axial stretch :math:`\lambda > 0` (> 1 in tension, < 1 in compression).
    nominal_stress : (n,) array_like of float
        Nominal (first Piola–Kirchhoff) stress :math:`P`, MPa, positive in tension.
    weight, name
        As in :class:`CalibrationTest`.
    """
    stretch = np.asarray(stretch, dtype=float)
    if np.any(stretch <= 0.0):
        raise MechanicsError("stretch: every stretch must be positive")
    return CalibrationTest(
        1.0 - stretch, -np.asarray(nominal_stress, dtype=float), weight, name, "ogden"
    )


def fit_ogden(
    tests: Sequence[CalibrationTest | tuple[ArrayLike, ArrayLike]],
    *,
    n_ogden: int = 1,
    alpha_signs: Sequence[int] | None = None,
    seed: int = 0,
    **options: Any,
) -> CalibrationResult:
    r"""Fit an incompressible Ogden material, keeping :math:`\mu_k\alpha_k > 0` (Eq. 5.11).

    The same call as :func:`calibrate` with ``n_branches=0``, ``damage=False`` and no
    strain offset; build tension tests with :func:`ogden_test`.

    Parameters
    ----------
    tests : sequence of CalibrationTest or (strain, stress) pairs
        Compax convention (compression positive); see :func:`ogden_test`.
    n_ogden : int, default 1
        Number M of Ogden terms.
    alpha_signs : sequence of {+1, -1}, optional
        Sign of each :math:`\alpha_k` (default all +1; e.g. ``(1, 1, -1)`` for Treloar-type
        rubber fits).
    seed : int, default 0
    **options
        Further options of :func:`calibrate` (``n_starts``, ``bounds``, ``workers``, …).

    Notes
    -----
    With :math:`\lambda_1 = \lambda_2 = \lambda^{-1/2}` (Eq. 5.35) the uniaxial nominal
    stress of :math:`\Psi^e = \sum_k \frac{\mu_k}{\alpha_k}(\lambda_1^{\alpha_k} +
    \lambda_2^{\alpha_k} + \lambda_3^{\alpha_k} - 3)` (Eq. 5.36) is

    .. math:: P = \sum_{k=1}^M \mu_k \left(\lambda^{\alpha_k - 1}
              - \lambda^{-\alpha_k/2 - 1}\right)
    """
    if "search" not in options:
        options.setdefault("n_starts", 8)
    return calibrate(
        tests,
        n_ogden=n_ogden,
        n_branches=0,
        n_branch_terms=0,
        fit_offset=False,
        damage=False,
        alpha_signs=alpha_signs,
        seed=seed,
        **options,
    )
