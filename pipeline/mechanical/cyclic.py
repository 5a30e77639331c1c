"""Mechanical test reduction: reversals, per-cycle metrics and the Ch. 4.3-4.4 analyses.

Pure functions on arrays of nominal strain (compression positive, a fraction) and nominal
stress (MPa, compression positive); no file I/O. Bad input raises
:class:`pipeline.InputError` without a path, so that the caller can add the file name.

Cyclic tests (Ch. 4.4, DESIGN.md): cycle i runs from the start of loading path i to the
end of unloading path i; :func:`reduce_cycles` gives the peak and valley stresses, the
apparent stiffness and the dissipated energy of every cycle (Figs 4.11, 4.13, 4.14).
Monotonic and loading-unloading tests give the ultimate strength and the residual strain
from which :func:`recommend_strain_levels` chooses the cyclic strain levels (Ch. 4.3).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from pipeline._errors import InputError
from pipeline.mechanical._levels import recommend_strain_levels
from pipeline.mechanical._monotonic import (
    compensate_toe,
    detect_toe,
    residual_strain,
    ultimate_strength,
)
from pipeline.mechanical._signal import (
    as_curve,
    as_signal,
    plateau_start,
    reversal_settings,
    reversals,
)

__all__ = [
    "CYCLE_COLUMNS",
    "METRICS",
    "compare_states",
    "compensate_toe",
    "detect_toe",
    "recommend_strain_levels",
    "reduce_cycles",
    "residual_strain",
    "stabilization_cycle",
    "turning_points",
    "ultimate_strength",
]

METRICS: tuple[str, ...] = (
    "peak_stress_MPa",
    "valley_stress_MPa",
    "apparent_stiffness_MPa",
    "dissipated_energy_MJ_m3",
    "cumulative_energy_MJ_m3",
)
"""The per-cycle metrics of Ch. 4.4 (Fig. 4.11), as columns of :func:`reduce_cycles`."""

CYCLE_COLUMNS: tuple[str, ...] = (
    "cycle",
    *METRICS,
    "peak_strain_1",
    "valley_strain_1",
    "start_index",
    "peak_index",
    "valley_index",
)
"""Columns of :func:`reduce_cycles`, in order."""

# Median peak (valley) strains farther than this fraction of the cyclic amplitude from
# the declared levels mean the levels (or the strain units) do not match the record.
_LEVEL_FRACTION = 0.25


def turning_points(
    strain: ArrayLike, *, threshold: float | None = None, hold_tol: float | None = None
) -> np.ndarray:
    r"""Indices of the strain reversals (peaks and valleys, alternating) of a test record.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain (the controlled variable), compression positive.
    threshold : float, optional
        Retreat from the running extreme (strain) that confirms a reversal. Default: the
        larger of 5 % of the strain range of the record and ten times the strain noise.
    hold_tol : float, optional
        Strain tolerance of a hold at a reversal: five or more samples within
        ``hold_tol`` of the extreme make a hold, reported by its first sample. Default:
        three times the strain noise (0 for noise-free data). Must be below
        ``threshold``.

    Returns
    -------
    (r,) int64 ndarray
        Sample indices of the confirmed reversals in time order; peaks and valleys
        alternate (the first is a peak when the record starts with loading). The first
        and the last sample are never reversals.

    Notes
    -----
    Hysteresis (zig-zag) detection: after a rise, the running maximum
    :math:`\epsilon_{hi}` is a peak once :math:`\epsilon_{hi} - \epsilon_k > \Delta`; the
    running minimum after a fall is a valley once :math:`\epsilon_k - \epsilon_{lo} >
    \Delta`. Noise and wiggles smaller than :math:`\Delta` never make a reversal. The
    reported sample is the extreme itself (its first sample on a tie) or, at a hold, the
    **first sample of the hold**: when at least five samples between the previous
    reversal and the confirmation lie within ``hold_tol`` of the extreme, the first of
    them. The hold then belongs to the following path, where it adds no area in strain.
    (Taking the first near-extreme sample also at a sharp reversal would, with noise,
    sometimes pick the sample before the extreme.) The noise level is estimated from
    second differences (median absolute deviation), so that ramps and reversals do not
    count as noise.
    """
    x = as_signal("strain_1", strain)
    threshold, hold_tol = reversal_settings(x, threshold, hold_tol)
    return reversals(x, threshold, hold_tol)[0]


def reduce_cycles(
    strain: ArrayLike,
    stress: ArrayLike,
    strain_max: float,
    strain_min: float,
    *,
    threshold: float | None = None,
    hold_tol: float | None = None,
    n_cycles: int | None = None,
) -> pd.DataFrame:
    r"""Per-cycle metrics of a strain-controlled cyclic test (Ch. 4.4, Fig. 4.11).

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain, compression positive, from the first sample of the test.
    stress : (n,) array_like of float
        Nominal stress (MPa), compression positive.
    strain_max, strain_min : float
        Nominal strain levels :math:`\epsilon_\mathrm{max,cyclic}`,
        :math:`\epsilon_\mathrm{min,cyclic}` of the test (fractions: 0.09, 0.05).
    threshold, hold_tol : float, optional
        Reversal detection settings of :func:`turning_points`.
    n_cycles : int, optional
        Number of cycles declared for the test; a different number of complete cycles
        raises :class:`~pipeline.InputError`.

    Returns
    -------
    pandas.DataFrame
        One row per complete cycle with the columns of :data:`CYCLE_COLUMNS`:
        ``cycle`` (1, 2, ...), ``peak_stress_MPa``, ``valley_stress_MPa``,
        ``apparent_stiffness_MPa``, ``dissipated_energy_MJ_m3``,
        ``cumulative_energy_MJ_m3``, then ``peak_strain_1``, ``valley_strain_1`` and the
        sample indices ``start_index``, ``peak_index``, ``valley_index``.

    Raises
    ------
    InputError
        For bad arrays or levels, a record that starts by unloading, no complete cycle,
        reversal strains that do not match the declared levels (e.g. strain in percent),
        or a cycle count different from ``n_cycles``. The message names no file.

    Notes
    -----
    With the reversals of :func:`turning_points`, cycle :math:`i` starts at
    :math:`s_i` (the first sample for :math:`i = 1`, the valley ending cycle
    :math:`i-1` otherwise), peaks at :math:`p_i` and ends at the valley :math:`v_i`.
    The last unloading path also ends at the end of the record when its minimum is within
    the reversal threshold of ``strain_min`` (a test stopped at the minimum level); an
    unloading path that does not come back to the minimum level, or a final loading path,
    is an incomplete cycle and is dropped. Per cycle (Ch. 4.4):

    .. math:: \sigma_{\max,i} = \sigma(p_i), \qquad \sigma_{\min,i} = \sigma(v_i)

    .. math:: E_{\mathrm{apparent},i} = \frac{\sigma_{\max,i} - \sigma_{\min,i}}
              {\epsilon_\mathrm{max,cyclic} - \epsilon_\mathrm{min,cyclic}}

    .. math:: W_i = \int_{s_i}^{p_i} \sigma\, d\epsilon
              - \int_{v_i}^{p_i} \sigma\, d\epsilon
              = \int_{s_i \to p_i \to v_i} \sigma\, d\epsilon, \qquad
              W^\mathrm{cum}_i = \sum_{j \le i} W_j

    (area under loading path i minus area under unloading path i, the second integral
    taken along the unloading in time order; trapezoid rule in strain; MPa = MJ/m³).
    """
    strain, stress = as_curve(strain, stress)
    eps_max, eps_min = float(strain_max), float(strain_min)
    if not (np.isfinite(eps_max) and np.isfinite(eps_min) and eps_max > eps_min):
        raise InputError(
            f"strain_max, strain_min: expected finite levels with strain_max > strain_min, "
            f"got {strain_max!r} and {strain_min!r}"
        )
    threshold, hold_tol = reversal_settings(strain, threshold, hold_tol)
    idx, kinds = reversals(strain, threshold, hold_tol)
    if idx.size and kinds[0] != 1:
        raise InputError(
            f"strain_1: expected the test to start with a loading path, but the first "
            f"reversal (sample {int(idx[0])}) is a valley"
        )
    peaks, valleys = idx[kinds == 1], idx[kinds == -1]
    if peaks.size > valleys.size:
        # the record may end on the last unloading path, at the minimum level
        tail = strain[peaks[-1] :]
        if abs(float(tail.min()) - eps_min) <= threshold:
            end = peaks[-1] + int(np.argmin(tail))
            valley = plateau_start(strain, peaks[-1], end, strain.size, hold_tol, -1)
            valleys = np.append(valleys, valley)
        else:
            peaks = peaks[:-1]
    if peaks.size == 0:
        raise InputError(
            f"strain_1: expected at least one complete cycle between {eps_min:g} and "
            f"{eps_max:g}, found none"
        )
    _check_levels(strain[peaks], strain[valleys], eps_max, eps_min)
    if n_cycles is not None and peaks.size != int(n_cycles):
        raise InputError(
            f"strain_1: found {peaks.size} complete cycles between strains {eps_min:g} and "
            f"{eps_max:g}, but the test declares n_cycles = {int(n_cycles)}"
        )

    starts = np.concatenate(([0], valleys[:-1]))
    energy = np.array(
        [
            np.trapezoid(stress[s : v + 1], strain[s : v + 1])
            for s, v in zip(starts, valleys, strict=True)
        ]
    )
    peak_stress, valley_stress = stress[peaks], stress[valleys]
    frame = pd.DataFrame(
        {
            "cycle": np.arange(1, peaks.size + 1, dtype=np.int64),
            "peak_stress_MPa": peak_stress,
            "valley_stress_MPa": valley_stress,
            "apparent_stiffness_MPa": (peak_stress - valley_stress) / (eps_max - eps_min),
            "dissipated_energy_MJ_m3": energy,
            "cumulative_energy_MJ_m3": np.cumsum(energy),
            "peak_strain_1": strain[peaks],
            "valley_strain_1": strain[valleys],
            "start_index": starts.astype(np.int64),
            "peak_index": peaks.astype(np.int64),
            "valley_index": valleys.astype(np.int64),
        }
    )
    return frame[list(CYCLE_COLUMNS)]


def _check_levels(
    peak_strains: np.ndarray, valley_strains: np.ndarray, eps_max: float, eps_min: float
) -> None:
    """InputError when the reversal strains do not sit at the declared levels."""
    tol = _LEVEL_FRACTION * (eps_max - eps_min)
    for name, found, level in (
        ("strain_max", np.median(peak_strains), eps_max),
        ("strain_min", np.median(valley_strains), eps_min),
    ):
        if abs(found - level) > tol:
            raise InputError(
                f"{name}: the record reverses at a median strain of {found:g}, expected "
                f"{level:g} within {tol:g} (strain given in percent, or wrong levels?)"
            )


def stabilization_cycle(peaks: ArrayLike, tolerance: float = 0.01) -> int | None:
    r"""First cycle whose peak stress changed by less than ``tolerance`` (Ch. 4.4).

    Parameters
    ----------
    peaks : (n,) array_like of float
        Peak stresses :math:`\sigma_{\max,i}` of cycles 1..n.
    tolerance : float
        Relative change regarded as stabilized (0.01: less than 1 % of the previous peak).

    Returns
    -------
    int or None
        The cycle number :math:`i \ge 2` (1-based), or None if no cycle qualifies.

    Notes
    -----
    .. math:: i^* = \min\{\, i \ge 2 : |\sigma_{\max,i} - \sigma_{\max,i-1}|
              < \mathrm{tol}\, |\sigma_{\max,i-1}| \,\}

    The thesis observes stabilization at the 20th cycle for all formulations (Ch. 4.4).
    """
    p = as_signal("peak_stress_MPa", peaks)
    tolerance = float(tolerance)
    if not (np.isfinite(tolerance) and tolerance > 0.0):
        raise InputError(f"stabilization_tolerance: expected a positive number, got {tolerance}")
    hits = np.flatnonzero(np.abs(np.diff(p)) < tolerance * np.abs(p[:-1]))
    return int(hits[0]) + 2 if hits.size else None


def compare_states(virgin: pd.DataFrame, aged: pd.DataFrame) -> pd.DataFrame:
    r"""Per-cycle percentage change of every cycle metric from virgin to aged (Ch. 4.4.2).

    Parameters
    ----------
    virgin, aged : pandas.DataFrame
        Outputs of :func:`reduce_cycles` (or ``cycles.csv`` read back) for the same
        specimen before and after the time-recovery period.

    Returns
    -------
    pandas.DataFrame
        Column ``cycle`` then ``<metric>_change_pct`` for each metric of :data:`METRICS`
        (e.g. ``peak_stress_MPa_change_pct``). One row per cycle present in both inputs,
        then a last row with ``cycle = "mean"`` holding the mean change over those cycles
        (the figure quoted in the thesis, e.g. ~+45 % peak stress of 85-00).

    Notes
    -----
    .. math:: \Delta_i = 100\,\frac{m_i^\mathrm{aged} - m_i^\mathrm{virgin}}
              {m_i^\mathrm{virgin}}, \qquad \bar\Delta = \frac{1}{n}\sum_i \Delta_i

    A change relative to a zero virgin value is undefined (NaN) and is left out of the
    mean.
    """
    for name, frame in (("virgin", virgin), ("aged", aged)):
        missing = [c for c in ("cycle", *METRICS) if c not in frame.columns]
        if missing:
            raise InputError(f"{name} cycles: missing columns {missing}")
    merged = pd.merge(
        virgin[["cycle", *METRICS]],
        aged[["cycle", *METRICS]],
        on="cycle",
        suffixes=("_virgin", "_aged"),
    ).sort_values("cycle")
    if merged.empty:
        raise InputError("virgin and aged cycles: expected at least one common cycle number")
    rows: dict[str, list] = {"cycle": [int(c) for c in merged["cycle"]] + ["mean"]}
    for metric in METRICS:
        before = merged[f"{metric}_virgin"].to_numpy(dtype=float)
        after = merged[f"{metric}_aged"].to_numpy(dtype=float)
        change = np.full(before.shape, np.nan)
        np.divide(100.0 * (after - before), before, out=change, where=before != 0.0)
        finite = change[np.isfinite(change)]
        mean = float(finite.mean()) if finite.size else float("nan")
        rows[f"{metric}_change_pct"] = [*change.tolist(), mean]
    return pd.DataFrame(rows)
