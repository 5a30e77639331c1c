"""The strain-level rule of Ch. 4.3 for cyclic tests."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from pipeline._errors import InputError


def _percent(x: float) -> float:
    # 9 decimals absorb the binary representation error of e.g. 2/3 * 0.09 = 0.06
    return round(100.0 * x, 9)


def _nearest_percent(x: float) -> int:
    """Nearest whole percent, halves rounded up (⌊x⌉ of Ch. 4.3)."""
    return math.floor(_percent(x) + 0.5)


def _strain_fraction(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise InputError(
            f"{name}: expected a strain as a fraction in (0, 1] (0.1014 for 10.14 %), "
            f"got {value!r}"
        )
    return value


def recommend_strain_levels(
    ultimate_strains: ArrayLike | None = None,
    residual_strain: float | None = None,
    *,
    strain_max: float | None = None,
    ultimate_fraction: float = 0.8,
    min_fraction: float = 2.0 / 3.0,
) -> dict:
    r"""Strain levels of a cyclic test from monotonic and loading-unloading tests (Ch. 4.3).

    Parameters
    ----------
    ultimate_strains : (k,) array_like of float
        Strains at the ultimate compressive strength of the monotonic tests of one
        formulation (fractions: 0.1014 for 10.14 %). Omit when the ultimate strength is
        not reached (85-30) and give ``strain_max`` instead.
    residual_strain : float, optional
        Residual strain after unloading from :math:`\epsilon_\mathrm{max,cyclic}` (the
        lower bound of the minimum level); 0 when not given.
    strain_max : float, optional
        Maximum level chosen otherwise (85-30: 9 % or 15 %), in place of the 80 % rule.
    ultimate_fraction : float
        Fraction of the mean ultimate strain taken as the maximum level (0.8).
    min_fraction : float
        Upper bound of the minimum level as a fraction of the maximum level (2/3).

    Returns
    -------
    dict
        ``mean_ultimate_strain`` (None when ``strain_max`` is given), ``strain_max``,
        ``strain_min_upper_bound`` (:math:`2\epsilon_\mathrm{max}/3`),
        ``strain_min_lower_bound`` (the residual strain), ``strain_min`` (the suggested
        minimum level; None when infeasible) and ``feasible`` (False when no whole
        percent lies above the residual strain and within the upper bound, as for 85-30
        unloaded from 30 %). Strains are fractions.

    Notes
    -----
    Principle 1 (maximum level):

    .. math:: \epsilon_\mathrm{max,cyclic} = \lfloor 0.8\, \bar\epsilon_\mathrm{ultimate}
              \rceil

    with :math:`\lfloor\cdot\rceil` the nearest whole percent (halves up). Table 4.6:
    10.14 and 12.00 % give 9 % (85-00); 19.98 and 19.18 % give 16 % (85-15).

    Principle 2 (minimum level): :math:`\epsilon_\mathrm{res} < \epsilon_\mathrm{min,cyclic}
    \le 2\epsilon_\mathrm{max,cyclic}/3`. The thesis picks a value in this interval by
    judgement (5 % for 85-00, 8 % for 85-15, 6 % and 10 % for 85-30 at 9 % and 15 %). The
    suggestion here reproduces all four: the nearest whole percent to the middle of the
    cyclic range from zero, clipped to the interval in whole percents,

    .. math:: \epsilon_\mathrm{min} = \min\bigl(\max(\lfloor \epsilon_\mathrm{max}/2
              \rceil,\ \lfloor \epsilon_\mathrm{res} \rfloor + 1),\
              \lfloor 2\epsilon_\mathrm{max}/3 \rfloor\bigr)

    (the lower end strictly above the residual strain, so that the specimen stays in
    compression at the minimum level).
    """
    ultimate_fraction = float(ultimate_fraction)
    min_fraction = float(min_fraction)
    if not (0.0 < ultimate_fraction <= 1.0):
        raise InputError(f"ultimate_fraction: expected a value in (0, 1], got {ultimate_fraction}")
    if not (0.0 < min_fraction < 1.0):
        raise InputError(f"min_fraction: expected a value in (0, 1), got {min_fraction}")

    mean_ultimate = None
    if strain_max is None:
        if ultimate_strains is None:
            raise InputError("ultimate_strains: expected at least one strain (or strain_max)")
        values = np.atleast_1d(np.asarray(ultimate_strains, dtype=float))
        if values.ndim != 1 or values.size == 0:
            raise InputError("ultimate_strains: expected a non-empty 1-D array of strains")
        for value in values:
            _strain_fraction("ultimate_strains", value)
        mean_ultimate = float(values.mean())
        eps_max_pct = _nearest_percent(ultimate_fraction * mean_ultimate)
        if eps_max_pct < 1:
            raise InputError(
                f"ultimate_strains: {ultimate_fraction:g} x mean {mean_ultimate:g} rounds to "
                "0 %; expected strains as fractions (0.1014 for 10.14 %)"
            )
    else:
        if ultimate_strains is not None:
            raise InputError("strain_max: give either ultimate_strains or strain_max, not both")
        eps_max_pct = _nearest_percent(_strain_fraction("strain_max", strain_max))

    residual = 0.0
    if residual_strain is not None:
        residual = float(residual_strain)
        if not (math.isfinite(residual) and 0.0 <= residual < eps_max_pct / 100.0):
            raise InputError(
                f"residual_strain: expected a strain in [0, {eps_max_pct / 100:g}), "
                f"got {residual!r}"
            )

    eps_max = eps_max_pct / 100.0
    upper = min_fraction * eps_max
    lowest_pct = math.floor(_percent(residual)) + 1
    highest_pct = math.floor(_percent(upper))
    feasible = lowest_pct <= highest_pct
    suggested = None
    if feasible:
        suggested = min(max(_nearest_percent(eps_max / 2.0), lowest_pct), highest_pct) / 100.0
    return {
        "mean_ultimate_strain": mean_ultimate,
        "strain_max": eps_max,
        "strain_min_upper_bound": upper,
        "strain_min_lower_bound": residual,
        "strain_min": suggested,
        "feasible": feasible,
    }
