"""Formulations and mass balance of the mock energetic specimens (thesis Ch. 4.2.1, 4.5).

A formulation is named by its solids loading and additive content (85-15: 85 % solids,
15 % of the solids aluminium). From the mass fractions, the phase densities and a
specimen's weight and volume, the mass balance gives the measured porosity and volume
fractions of Table 4.7, which fix the grey-value thresholds of the micro-CT segmentation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from pipeline._errors import InputError

__all__ = [
    "PHASES",
    "THESIS_DENSITIES_G_CM3",
    "THESIS_H_VOI_MM",
    "mass_fractions",
    "specimen_volume",
    "volume_fractions",
]

PHASES: tuple[str, ...] = ("binder", "sucrose", "aluminium")
"""Solid phases in order of increasing density (and CT attenuation)."""

THESIS_DENSITIES_G_CM3: Mapping[str, float] = {"binder": 0.907, "sucrose": 1.59, "aluminium": 2.7}
"""Phase densities quoted in Ch. 4.5 (g/cm³)."""

THESIS_H_VOI_MM = 9.54
"""Analysed height of the scanned volume of interest, h_VOI (Ch. 4.5, mm)."""

# Mass fractions given to 4-6 decimals in a sheet sum to 1 well within this.
_SUM_TOLERANCE = 1e-6


def _fraction(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise InputError(f"{name}: expected a mass fraction between 0 and 1, got {value!r}")
    return value


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"{name}: expected a positive finite number, got {value!r}")
    return value


def mass_fractions(solids_loading: float, additive_content: float) -> dict[str, float]:
    r"""Mass fractions of binder, sucrose and aluminium of a formulation (Ch. 4.2.1).

    Parameters
    ----------
    solids_loading : float
        Mass fraction :math:`s` of solids (sucrose + aluminium) in the mixture, 0-1
        (0.85 for all thesis formulations).
    additive_content : float
        Mass fraction :math:`a` of aluminium powder in the solids, 0-1 (0, 0.15, 0.30).

    Returns
    -------
    dict of str to float
        ``binder``, ``sucrose`` and ``aluminium`` mass fractions; they sum to 1.

    Raises
    ------
    pipeline.InputError (a ValueError)
        If an argument is not a finite number in [0, 1]; the message names it.

    Notes
    -----
    .. math:: w_\mathrm{binder} = 1 - s, \quad w_\mathrm{sucrose} = s\,(1 - a),
              \quad w_\mathrm{aluminium} = s\,a

    so that 85-15 gives 0.15, 0.7225 and 0.1275 (12.75 % aluminium in total, Ch. 4.2.1).

    Examples
    --------
    >>> {k: round(v, 6) for k, v in mass_fractions(0.85, 0.15).items()}
    {'binder': 0.15, 'sucrose': 0.7225, 'aluminium': 0.1275}
    """
    s = _fraction("solids_loading", solids_loading)
    a = _fraction("additive_content", additive_content)
    return {"binder": 1.0 - s, "sucrose": s * (1.0 - a), "aluminium": s * a}


def volume_fractions(
    weight_g: float,
    volume_cm3: float,
    mass_fractions: Mapping[str, float],
    densities: Mapping[str, float],
) -> dict[str, float]:
    r"""Porosity and phase volume fractions from a specimen's weight and volume (Ch. 4.5).

    Parameters
    ----------
    weight_g : float
        Specimen weight W (g).
    volume_cm3 : float
        Specimen volume V (cm³), e.g. from :func:`specimen_volume`.
    mass_fractions : mapping of str to float
        Mass fraction :math:`w_k` of each phase (e.g. from :func:`mass_fractions`);
        non-negative and summing to 1 (within 1e-6).
    densities : mapping of str to float
        Density :math:`\rho_k` of each phase with a non-zero mass fraction (g/cm³), e.g.
        :data:`THESIS_DENSITIES_G_CM3`. A phase of zero mass fraction needs no density.

    Returns
    -------
    dict of str to float
        ``porosity`` followed by the volume fraction of each phase of ``mass_fractions``
        in its order; all between 0 and 1 and summing to 1.

    Raises
    ------
    pipeline.InputError (a ValueError)
        For a non-positive weight or volume, a negative mass fraction, mass fractions not
        summing to 1, a missing or non-positive density, or a negative porosity (the
        solids alone would occupy more than V: physically impossible, so the weight, the
        volume or a density is wrong).

    Notes
    -----
    .. math:: \phi_k = \frac{W\, w_k}{\rho_k\, V}, \qquad
              \phi_\mathrm{pore} = 1 - \sum_k \phi_k

    Table 4.7 is reproduced from its weight and volume columns: 85-30-07 to 1e-4
    percentage points, 85-15-05 within the rounding of its printed inputs (4 decimals
    of W and V move the fractions by up to 4e-4 points; V = 13.96737 cm³, which prints
    as 13.9674, reproduces every printed digit). The printed 85-00-05 row is not
    consistent with its own inputs: W = 15.7524 g, V = 13.6560 cm³ give binder 19.0769 %
    and sucrose 61.6659 % against the printed 19.0790 % and 61.6729 %, both high by the
    same factor 1.000114, i.e. the volume fractions were computed with a weight of
    15.7542 g (the printed weight with two digits transposed), which reproduces binder,
    sucrose and porosity to 1e-4 points.
    """
    weight = _positive("weight_g", weight_g)
    volume = _positive("volume_cm3", volume_cm3)
    fractions = {str(k): float(v) for k, v in mass_fractions.items()}
    for phase, w in fractions.items():
        if not (math.isfinite(w) and w >= 0.0):
            raise InputError(
                f"mass_fractions[{phase!r}]: expected a non-negative mass fraction, got {w!r}"
            )
    total = math.fsum(fractions.values())
    if abs(total - 1.0) > _SUM_TOLERANCE:
        raise InputError(f"mass_fractions: expected fractions summing to 1, they sum to {total!r}")

    result = {"porosity": 0.0}
    for phase, w in fractions.items():
        if w == 0.0:
            result[phase] = 0.0
            continue
        if phase not in densities:
            raise InputError(
                f"densities: missing the density of phase {phase!r} (g/cm³); "
                f"given: {sorted(densities)}"
            )
        rho = _positive(f"densities[{phase!r}]", densities[phase])
        result[phase] = weight * w / rho / volume
    porosity = 1.0 - math.fsum(v for k, v in result.items() if k != "porosity")
    if porosity < -1e-12:
        raise InputError(
            f"porosity would be {porosity:.6g} < 0, which is physically impossible: the solids "
            f"of {weight:g} g occupy more than volume_cm3 = {volume:g} cm³; check the weight, "
            "the volume and the densities"
        )
    result["porosity"] = max(porosity, 0.0)
    return result


def specimen_volume(
    v_voi_mm3: float, height_mm: float, h_voi_mm: float = THESIS_H_VOI_MM
) -> float:
    r"""Specimen volume from the shrink-wrapped CT volume of interest (Ch. 4.5).

    Parameters
    ----------
    v_voi_mm3 : float
        Volume of the volume of interest, :math:`V_\mathrm{VOI}` (mm³).
    height_mm : float
        Measured specimen height h (mm).
    h_voi_mm : float
        Height of the volume of interest, :math:`h_\mathrm{VOI}` (mm); 9.54 mm in the
        thesis (1092 − 68 − 70 slices of 10 µm).

    Returns
    -------
    float
        Specimen volume V in **cm³** (the unit of Table 4.7 and :func:`volume_fractions`).

    Notes
    -----
    .. math:: V = V_\mathrm{VOI}\, \frac{h}{h_\mathrm{VOI}}
    """
    v_voi = _positive("v_voi_mm3", v_voi_mm3)
    h = _positive("height_mm", height_mm)
    h_voi = _positive("h_voi_mm", h_voi_mm)
    return v_voi * h / h_voi / 1000.0
