r"""Uniaxial, incompressible, unconfined loading of the endochronic-damage model
(thesis Ch. 5.3–5.4.1)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from mechanics._errors import MechanicsError
from mechanics._kernel import HISTORY_ROWS, uniaxial_history, uniaxial_stress
from mechanics._parameters import EndochronicParameters

InitialInternalStress = Literal["zero", "elastic"]


@dataclass(frozen=True)
class UniaxialHistory:
    r"""Response and internal variables along a uniaxial strain path, one entry per point.

    Attributes
    ----------
    strain : (n,) ndarray
        Nominal strain :math:`\varepsilon` (compression positive).
    stress : (n,) ndarray
        Nominal stress :math:`\sigma = -\lambda_3 S_{33}`, MPa (compression positive).
    damage : (n,) ndarray
        Damage variable :math:`D` (Eq. 5.13).
    z, z_ref : (n,) ndarray
        Intrinsic time :math:`z` (Eq. 5.33) and its value at the last reversal (Eq. 5.34).
    f : (n,) ndarray
        Scale function :math:`f(z)` (Eq. 5.27).
    phi, phi_max : (n,) ndarray
        Deformation measure :math:`\phi = |\mathbf C|` (Eq. 5.37) and its running
        maximum (Eq. 5.15).
    """

    strain: np.ndarray
    stress: np.ndarray
    damage: np.ndarray
    z: np.ndarray
    z_ref: np.ndarray
    f: np.ndarray
    phi: np.ndarray
    phi_max: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        """The arrays keyed by attribute name (e.g. for a DataFrame)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def model_stretch(strain: ArrayLike) -> np.ndarray:
    """Model stretch λ3 = 1 − ε of a checked 1-D path of nominal strains (Ch. 5.4.1)."""
    strain = np.asarray(strain, dtype=float)
    if strain.ndim != 1:
        raise MechanicsError(
            f"strain: expected a 1-D array of nominal strains, got shape {strain.shape}"
        )
    if not np.all(np.isfinite(strain)):
        raise MechanicsError("strain: every value must be finite")
    if strain.size and strain.max() >= 1.0:
        raise MechanicsError(
            f"strain: nominal strain must stay below 1 (lambda_3 = 1 - strain > 0), "
            f"got max {strain.max()}"
        )
    return np.ascontiguousarray(1.0 - strain)


def _elastic_start(initial_internal_stress: str) -> bool:
    if initial_internal_stress not in ("zero", "elastic"):
        raise MechanicsError(
            f"initial_internal_stress: expected 'zero' or 'elastic', "
            f"got {initial_internal_stress!r}"
        )
    return initial_internal_stress == "elastic"


def simulate_uniaxial(
    params: EndochronicParameters,
    strain: ArrayLike,
    *,
    initial_internal_stress: InitialInternalStress = "zero",
) -> np.ndarray:
    r"""Nominal stress of the endochronic-damage model along a uniaxial strain path.

    Uniaxial, incompressible, laterally unconfined loading with frictionless platens
    (thesis Ch. 5.4.1), integrated step by step with the incremental procedure of Ch. 5.3.
    Any path works: compression and tension, any number of reversals, holds.

    Parameters
    ----------
    params : EndochronicParameters
        Material parameters (any M, N, P; N = 0 and ``damage=False`` allowed).
    strain : (n,) array_like of float
        Nominal strain :math:`\varepsilon = (h_0 - h)/h_0`, compression positive, < 1.
        The material starts virgin at :math:`\varepsilon = 0`; a path that does not
        start at 0 begins with one increment from 0 to ``strain[0]``.
    initial_internal_stress : {"zero", "elastic"}, default "zero"
        Start of the stress-like internal variables: ``"zero"``,
        :math:`\tilde{\mathbf S}_j(0) = \mathbf 0` (the compax convention, DESIGN.md), or
        ``"elastic"``, :math:`\zeta_j(0) = \mathbf 0`, i.e.
        :math:`\tilde{\mathbf S}_j(0) = \mathbf S^e_{\mathrm{iso},j}(\mathbf I)`
        (= :math:`\sum_i \mu_{ij}` in both components of the uniaxial Eq. 5.39).

    Returns
    -------
    (n,) ndarray of float64
        Nominal (first Piola–Kirchhoff) stress :math:`\sigma = -\lambda_3 S_{33}`, MPa,
        compression positive.

    Notes
    -----
    With :math:`\lambda_3 = 1 - \varepsilon`, step :math:`n \to n+1`:

    .. math::
        \lambda_1 = \lambda_2 = \lambda_3^{-1/2} \quad (5.35), \qquad
        \phi = \sqrt{\lambda_3^4 + 2\lambda_3^{-2}} \quad (5.37), \qquad
        \phi^\mathrm{max}_{n+1} = \max(\phi^\mathrm{max}_n, \phi_{n+1}) \quad (5.15)

        D = \tanh^p\!\left(\frac{\phi^\mathrm{max} - \phi}{m}\right) \quad (5.13), \qquad
        |\Delta\bar{\mathbf C}| = \sqrt{2(\lambda_{3,n+1}^{-1} - \lambda_{3,n}^{-1})^2
        + (\lambda_{3,n+1}^2 - \lambda_{3,n}^2)^2} \quad (5.38)

        \Delta z\, f\!\left(z_n + \tfrac{\Delta z}{2}\right) = |\Delta\bar{\mathbf C}|
        \quad (5.33, 5.27), \qquad
        \tilde S_{j,n+1} = \frac{(1 - \Delta z/2\gamma_j)\tilde S_{j,n}
        + S^e_{\mathrm{iso},j,n+1} - S^e_{\mathrm{iso},j,n}}{1 + \Delta z/2\gamma_j}
        \quad (5.31)

        S_{33} = (1 - D)\Big[-p_o\lambda_3^{-2} + S^e_{33,\mathrm{iso}}
        + \sum_j S^e_{33,\mathrm{iso},j}
        - \sum_j \tfrac{1}{2\mu_j}\bar{\mathbb C}_{3333,j}
        (S^e_{33,\mathrm{iso},j} - \tilde S_{33,j})\Big] \quad (5.29, 5.39)

    with :math:`p_o` from :math:`S_{11} = 0` (5.40) and the components of Eq. 5.39.
    :math:`\tilde{\mathbf S}_j` is updated for both the 11 and the 33 component.

    Decisions where the thesis is open:

    - :math:`z_\mathrm{ref}` (Eq. 5.34) is set to :math:`z_n` when the increment of
      :math:`\phi` changes sign with respect to the last *nonzero* increment. Eq. 5.34 as
      printed compares with the immediately preceding increment and so misses a reversal
      right after a hold (zero increment); on paths without holds both are identical.
      Since :math:`\phi` has its minimum at :math:`\lambda_3 = 1`, a path passing from
      compression to tension also reverses :math:`\phi`.
    - :math:`\Delta z = 0` when :math:`|\Delta\bar{\mathbf C}| = 0`; otherwise Eq. 5.33 is
      solved by Newton's method with a bisection safeguard, started from the root of
      Eq. 5.33 with :math:`e^{-\beta_c \Delta z/2}` linearised (one Newton step closer
      than :math:`|\Delta\bar{\mathbf C}|/f(z_n)`).
    - With the full DEV operator of Eq. 5.20, :math:`\mathbf S^e_{\mathrm{iso},j}(\mathbf I)
      = \mathbf 0` and both starts would coincide; the uniaxial Eq. 5.39 drops the
      deviator (its spherical part is absorbed by :math:`p_o`), which makes them differ.

    Examples
    --------
    >>> from mechanics import presets, simulate_uniaxial, strain_path
    >>> stress = simulate_uniaxial(presets.load("85-15"), strain_path([0.16, 0.08, 0.16]))
    """
    lam3 = model_stretch(strain)
    out = np.empty_like(lam3)
    uniaxial_stress(
        lam3,
        *params.kernel_arguments(),
        params.damage,
        _elastic_start(initial_internal_stress),
        out,
    )
    return out


def simulate_uniaxial_history(
    params: EndochronicParameters,
    strain: ArrayLike,
    *,
    initial_internal_stress: InitialInternalStress = "zero",
) -> UniaxialHistory:
    r"""Stress and internal variables along a uniaxial strain path.

    Same model, arguments and conventions as :func:`simulate_uniaxial`; also returns the
    damage :math:`D`, the intrinsic time :math:`z`, :math:`z_\mathrm{ref}`, the scale
    function :math:`f(z)` (e.g. for Fig. 6.3), :math:`\phi` and :math:`\phi^\mathrm{max}`
    after each step.

    Parameters
    ----------
    params : EndochronicParameters
    strain : (n,) array_like of float
        Nominal strain path (see :func:`simulate_uniaxial`).
    initial_internal_stress : {"zero", "elastic"}, default "zero"

    Returns
    -------
    UniaxialHistory
        Arrays of length n; ``stress`` equals :func:`simulate_uniaxial` exactly.
    """
    strain = np.array(strain, dtype=float)
    lam3 = model_stretch(strain)
    out = np.empty_like(lam3)
    history = np.empty((len(HISTORY_ROWS), lam3.size))
    uniaxial_history(
        lam3,
        *params.kernel_arguments(),
        params.damage,
        _elastic_start(initial_internal_stress),
        out,
        history,
    )
    return UniaxialHistory(
        strain=strain,
        stress=out,
        **{name: history[row] for row, name in enumerate(HISTORY_ROWS)},
    )
