"""Bias of the homogeneous assumption: per-cycle metrics, homogeneous vs FE."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.cyclic import reduce_cycles

#: Per-cycle metrics of :func:`pipeline.cyclic.reduce_cycles` compared by the bias table.
METRICS = (
    "peak_stress_MPa",
    "valley_stress_MPa",
    "apparent_stiffness_MPa",
    "dissipated_energy_MJ_m3",
)


def bias_table(
    strain: np.ndarray,
    homogeneous: np.ndarray,
    fe: np.ndarray,
    strain_max: float,
    strain_min: float,
) -> pd.DataFrame:
    r"""Per-cycle metrics of the homogeneous and the FE response and their difference.

    Parameters
    ----------
    strain : (n,) float ndarray
        Nominal strain path of the cyclic test programme (compression positive).
    homogeneous, fe : (n,) float ndarray
        Nominal stress (MPa) of the homogeneous model and of the FE specimen model on
        ``strain``.
    strain_max, strain_min : float
        Nominal strain levels of the test (for the apparent stiffness).

    Returns
    -------
    pandas.DataFrame
        One row per cycle: ``cycle``, and for each metric ``m`` of :data:`METRICS`
        ``m_homogeneous``, ``m_fe`` and ``m_difference_pct``
        :math:`= 100\,(m_\mathrm{FE} - m_\mathrm{hom}) / m_\mathrm{hom}`.
    """
    hom = reduce_cycles(strain, homogeneous, strain_max, strain_min).set_index("cycle")
    fem = reduce_cycles(strain, fe, strain_max, strain_min).set_index("cycle")
    table = pd.DataFrame({"cycle": hom.index.to_numpy()})
    for metric in METRICS:
        a, b = hom[metric].to_numpy(), fem[metric].to_numpy()
        table[f"{metric}_homogeneous"] = a
        table[f"{metric}_fe"] = b
        with np.errstate(invalid="ignore", divide="ignore"):
            table[f"{metric}_difference_pct"] = 100.0 * (b - a) / np.abs(a)
    return table
