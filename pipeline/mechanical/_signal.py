"""Signal helpers of the test reduction: input checks, noise level, reversal detection."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pipeline._errors import InputError

REVERSAL_FRACTION = 0.05
"""Default reversal threshold as a fraction of the strain range of the record."""

REVERSAL_NOISE_FACTOR = 10.0
"""The default reversal threshold is at least this many noise standard deviations."""

HOLD_NOISE_FACTOR = 3.0
"""Default hold tolerance in noise standard deviations."""

MIN_HOLD_SAMPLES = 5
"""Samples within the hold tolerance of an extreme that make a hold."""


def as_signal(name: str, values: ArrayLike) -> np.ndarray:
    """``values`` as a 1-D float64 array of finite numbers, or :class:`InputError`."""
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise InputError(
            f"{name}: expected finite values, found {array[bad[0]]} at sample {int(bad[0])}"
        )
    return array


def as_curve(strain: ArrayLike, stress: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Strain and stress of one test as equal-length finite 1-D arrays."""
    strain = as_signal("strain_1", strain)
    stress = as_signal("stress_MPa", stress)
    if strain.size != stress.size:
        raise InputError(
            f"strain_1 and stress_MPa: expected the same number of samples, "
            f"got {strain.size} and {stress.size}"
        )
    return strain, stress


def noise_sigma(x: np.ndarray) -> float:
    r"""Robust estimate of the standard deviation of white noise on a smooth signal.

    Notes
    -----
    Second differences cancel a locally linear (or constant-curvature) signal and turn
    white noise of standard deviation σ into noise of standard deviation σ√6; the median
    absolute deviation ignores the few samples at corners and reversals:

    .. math:: \hat\sigma = \frac{1.4826\, \operatorname{median}|\Delta^2 x -
              \operatorname{median}\,\Delta^2 x|}{\sqrt 6}
    """
    if x.size < 5:
        return 0.0
    d2 = np.diff(x, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def reversal_settings(
    x: np.ndarray, threshold: float | None, hold_tol: float | None
) -> tuple[float, float]:
    """Resolved ``(threshold, hold_tol)`` of :func:`reversals` for the signal ``x``."""
    sigma = noise_sigma(x)
    if threshold is None:
        span = float(x.max() - x.min()) if x.size else 0.0
        threshold = max(REVERSAL_FRACTION * span, REVERSAL_NOISE_FACTOR * sigma)
    if hold_tol is None:
        hold_tol = HOLD_NOISE_FACTOR * sigma
    threshold, hold_tol = float(threshold), float(hold_tol)
    if not (np.isfinite(threshold) and threshold >= 0.0):
        raise InputError(f"threshold: expected a non-negative strain, got {threshold!r}")
    if not (np.isfinite(hold_tol) and 0.0 <= hold_tol):
        raise InputError(f"hold_tol: expected a non-negative strain, got {hold_tol!r}")
    if threshold > 0.0 and hold_tol >= threshold:
        raise InputError(
            f"hold_tol: expected less than the reversal threshold {threshold:g}, got {hold_tol:g}"
        )
    return threshold, hold_tol


def plateau_start(
    x: np.ndarray, start: int, extreme: int, stop: int, hold_tol: float, sign: int
) -> int:
    """Sample reported for the reversal at ``x[extreme]``, a hold taken into account.

    The samples of ``x[start:stop]`` within ``hold_tol`` of the extreme (at or above
    ``x[extreme] - hold_tol`` for a peak, ``sign = +1``; at or below
    ``x[extreme] + hold_tol`` for a valley, ``sign = -1``) form a hold if there are at
    least :data:`MIN_HOLD_SAMPLES` of them; the first of them is the reversal. Otherwise
    the reversal is sharp and is the extreme itself, its first sample on a tie.
    """
    segment = sign * x[start:stop]
    near = np.flatnonzero(segment >= sign * x[extreme] - hold_tol)
    return start + int(near[0]) if near.size >= MIN_HOLD_SAMPLES else extreme


def reversals(x: np.ndarray, threshold: float, hold_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Confirmed reversals of ``x``: indices and kinds (+1 peak, -1 valley), alternating.

    A running extreme becomes a reversal once the signal has retreated from it by more
    than ``threshold`` (hysteresis); the index reported is the extreme or, at a hold,
    the first sample of the hold (:func:`plateau_start`). The first and last samples are
    never reversals.
    """
    values = x.tolist()
    indices: list[int] = []
    kinds: list[int] = []
    hi = lo = 0
    direction = 0  # 0 until the first move larger than the threshold
    last = 0
    for k, v in enumerate(values):
        if direction == 0:
            if v > values[hi]:
                hi = k
            if v < values[lo]:
                lo = k
            if v - values[lo] > threshold:
                direction = 1
            elif values[hi] - v > threshold:
                direction = -1
        elif direction == 1:
            if v > values[hi]:
                hi = k
            elif values[hi] - v > threshold:
                last = plateau_start(x, last, hi, k, hold_tol, +1)
                indices.append(last)
                kinds.append(1)
                direction, lo = -1, k
        else:
            if v < values[lo]:
                lo = k
            elif v - values[lo] > threshold:
                last = plateau_start(x, last, lo, k, hold_tol, -1)
                indices.append(last)
                kinds.append(-1)
                direction, hi = 1, k
    return np.asarray(indices, dtype=np.int64), np.asarray(kinds, dtype=np.int64)


def initial_loading_end(strain: np.ndarray) -> int:
    """Index of the end of the first loading path: its peak reversal, else the maximum."""
    threshold, hold_tol = reversal_settings(strain, None, None)
    idx, kinds = reversals(strain, threshold, hold_tol)
    peaks = idx[kinds == 1]
    if peaks.size and (kinds[0] == 1):
        return int(peaks[0])
    return int(np.argmax(strain))
