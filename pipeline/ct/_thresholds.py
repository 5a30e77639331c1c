"""Fraction-constrained multi-phase thresholds (thesis Ch. 4.5, Table 4.7).

The thesis picks gray-scale ranges pore < binder < sucrose < aluminium so that the voxel
fractions of the VOI match the volume fractions implied by the specimen's weight and
volume. With integer gray levels a range boundary can only fall between two levels, so
CT-Analyser's ranges missed the targets by up to 0.2 % absolute (Table 4.7). Here the
voxels of the boundary level are split as well, by a lexicographic key

    (primary gray value, secondary key, tie hash)

where the secondary key is e.g. the unsmoothed gray value and the tie hash is a
deterministic, spatially uniform hash of the voxel's linear index. Voxels whose key is
below the k-th threshold key belong to a phase ≤ k. With the tie hash every voxel has a
distinct key, so any voxel count, and therefore any fraction, can be met exactly.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numba
import numpy as np
import pandas as pd

from pipeline._errors import InputError
from pipeline.ct._kernels import splitmix

_FRACTION_SUM_TOLERANCE = 1e-6


@numba.njit(cache=True, parallel=True)
def _tie_hash_kernel(start: np.uint64, n: int, salt: np.uint64) -> np.ndarray:
    out = np.empty(n, dtype=np.float64)
    for k in numba.prange(n):
        out[k] = splitmix(start + np.uint64(k), salt)
    return out


def tie_hash(start: int, n: int, salt: int = 0) -> np.ndarray:
    """Deterministic tie-break key of voxels ``start … start + n − 1``.

    Parameters
    ----------
    start : int
        Linear (C-order) index of the first voxel in the whole stack.
    n : int
        Number of consecutive voxels.
    salt : int
        Selects an independent hash family (different threshold sets use different salts
        so that their tie splits are independent).

    Returns
    -------
    (n,) float64 ndarray
        Values in [0, 1), uniformly distributed and uncorrelated with position
        (splitmix64 of the index).
    """
    return _tie_hash_kernel(np.uint64(start), int(n), np.uint64(salt))


@dataclass(frozen=True)
class GrayHistogram:
    """Joint voxel histogram over integer primary levels and secondary bins.

    Parameters
    ----------
    counts : (P, S) ndarray
        ``counts[p, s]`` voxels with primary level ``p`` and secondary bin ``s``. Counts may
        be fractional (expected counts after a hash split).
    levels_per_8bit : float
        Primary levels per 8-bit gray level (1 for 8-bit data, 256 for 16-bit data, 4 for
        the 1/4-gray-level quantisation of smoothed data); used for the equivalent 8-bit
        ranges.
    """

    counts: np.ndarray
    levels_per_8bit: float = 1.0

    def __post_init__(self):
        counts = np.asarray(self.counts, dtype=np.float64)
        if counts.ndim == 1:
            counts = counts[:, None]
        if counts.ndim != 2 or np.any(counts < 0) or not np.all(np.isfinite(counts)):
            raise InputError(
                "histogram: expected a (levels,) or (levels, secondary) array of "
                "non-negative counts"
            )
        object.__setattr__(self, "counts", counts)

    @property
    def total(self) -> float:
        return float(self.counts.sum())


@dataclass(frozen=True)
class FractionThresholds:
    """Result of :func:`fraction_thresholds`.

    Unpacks as ``thresholds, achieved = fraction_thresholds(...)``.

    Attributes
    ----------
    phases : tuple of str
        Phase names in order of increasing gray value.
    thresholds : (K-1,) float ndarray
        Ascending effective thresholds in primary units. For integer data a level ``L``
        is read as the interval [L − ½, L + ½), so ``33.5`` means levels ≤ 33 below and
        ``33.8`` means that 30 % of the voxels of level 34 go to the lower phase.
    keys : tuple of (primary, secondary, tie) triples
        Exact lexicographic threshold keys; a voxel with key ≥ ``keys[k]`` belongs to a
        phase > k.
    targets, achieved : dict phase → fraction
        Requested and achieved voxel fractions (achieved fractions of a histogram input
        are expectations of the hash split, exact to ~√n voxels of the split bin).
    ranges_8bit : dict phase → (first, last)
        The nearest integer 8-bit gray ranges (as CT-Analyser would report them).
    achieved_8bit : dict phase → fraction
        Fractions these 8-bit ranges would give.
    n_voxels : float
        Voxels in the VOI.
    """

    phases: tuple[str, ...]
    thresholds: np.ndarray
    keys: tuple[tuple[float, float, float], ...]
    targets: dict[str, float]
    achieved: dict[str, float]
    ranges_8bit: dict[str, tuple[int, int]]
    achieved_8bit: dict[str, float]
    n_voxels: float
    integer_levels: bool = field(default=True)

    def __iter__(self) -> Iterator:
        yield self.thresholds
        yield self.achieved

    def classify(self, primary, secondary=None, tie=None) -> np.ndarray:
        """Phase index 0 … K−1 of voxels from their lexicographic keys.

        Parameters
        ----------
        primary : ndarray
            Primary values, same units as the thresholds' input.
        secondary : ndarray, optional
            Secondary keys (default 0, as when the thresholds were computed without one).
        tie : ndarray of float, optional
            Tie hashes from :func:`tie_hash` (default: hash of the flat index).
        """
        primary = np.asarray(primary)
        secondary = np.zeros(primary.shape) if secondary is None else np.asarray(secondary)
        if tie is None:
            tie = tie_hash(0, primary.size).reshape(primary.shape)
        phase = np.zeros(primary.shape, dtype=np.uint8)
        for p, s, t in self.keys:
            phase += _key_at_least(primary, secondary, tie, p, s, t)
        return phase

    def as_frame(self) -> pd.DataFrame:
        """Table 4.7-like table: target, achieved, 8-bit range and its fraction per phase."""
        return pd.DataFrame(
            {
                "phase": list(self.phases),
                "target_fraction": [self.targets[p] for p in self.phases],
                "achieved_fraction": [self.achieved[p] for p in self.phases],
                "lower_threshold": [-np.inf, *self.thresholds],
                "upper_threshold": [*self.thresholds, np.inf],
                "range_8bit_first": [self.ranges_8bit[p][0] for p in self.phases],
                "range_8bit_last": [self.ranges_8bit[p][1] for p in self.phases],
                "fraction_8bit": [self.achieved_8bit[p] for p in self.phases],
            }
        )


def _key_at_least(primary, secondary, tie, p, s, t) -> np.ndarray:
    """Boolean ``(primary, secondary, tie) ≥ (p, s, t)`` in lexicographic order."""
    return (primary > p) | ((primary == p) & ((secondary > s) | ((secondary == s) & (tie >= t))))


def check_fractions(
    fractions: Mapping[str, float], path: str | None = None, field: str = "fractions"
) -> tuple[tuple[str, ...], np.ndarray]:
    """Phases and values of volume fractions: finite, non-negative, summing to 1 ± 1e-6.

    ``path`` and ``field`` name where the fractions came from (a targets file, an option).

    Raises
    ------
    InputError
        Fewer than two phases, a negative, non-numeric or non-finite fraction, or a sum
        off 1 by more than 1e-6; the message names the file and the field.
    """
    if not isinstance(fractions, Mapping) or len(fractions) < 2:
        raise InputError(
            f"{field}: expected an ordered mapping phase -> fraction with at least two phases",
            path,
        )
    phases = tuple(str(p) for p in fractions)
    try:
        f = np.array([float(v) for v in fractions.values()])
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected numbers, got {dict(fractions)}", path) from None
    if np.any(~np.isfinite(f)) or np.any(f < 0):
        raise InputError(f"{field}: expected non-negative fractions, got {dict(fractions)}", path)
    if abs(f.sum() - 1.0) > _FRACTION_SUM_TOLERANCE:
        raise InputError(
            f"{field}: expected fractions summing to 1 (within {_FRACTION_SUM_TOLERANCE:g}), "
            f"got sum {f.sum():.8g} for {dict(fractions)}",
            path,
        )
    return phases, f / f.sum()


def _target_counts(f: np.ndarray, n: float, integer: bool) -> np.ndarray:
    """Cumulative voxel counts n_k = round(N · Σ_{j≤k} f_j), k = 0 … K−2."""
    cumulative = np.cumsum(f)[:-1] * n
    return np.rint(cumulative) if integer else cumulative


def fraction_thresholds(
    values,
    fractions: Mapping[str, float],
    *,
    secondary=None,
    tie=None,
    levels_per_8bit: float | None = None,
) -> FractionThresholds:
    r"""Thresholds that split the VOI into phases with prescribed voxel fractions.

    Parameters
    ----------
    values : ndarray or GrayHistogram
        Gray values of the voxels inside the VOI (any shape, integer or float dtype), or
        their histogram (1-D counts per integer level or a :class:`GrayHistogram`).
    fractions : ordered mapping phase → fraction
        Target volume fractions in order of increasing gray value (pore, binder, sucrose,
        aluminium), e.g. from :func:`pipeline.formulation.volume_fractions`; they must sum
        to 1. Zero fractions give empty phases.
    secondary : ndarray, optional
        Secondary key for voxels with equal ``values`` (e.g. the unsmoothed gray value):
        among tied voxels the ones with the larger secondary key go to the upper phase.
    tie : ndarray, optional
        Final tie-break key; default :func:`tie_hash` of the flat voxel index.
    levels_per_8bit : float, optional
        Primary units per 8-bit gray level for the 8-bit ranges (default: 1 for float and
        8-bit data, 256 for 16-bit data, the histogram's own value for a histogram).

    Returns
    -------
    FractionThresholds
        Ascending thresholds, exact lexicographic keys, achieved fractions and the
        equivalent 8-bit ranges.

    Notes
    -----
    With the cumulative targets :math:`F_k = \sum_{j \le k} f_j` and :math:`N` VOI voxels,
    threshold :math:`k` is the key of the :math:`n_k`-th smallest voxel,
    :math:`n_k = \mathrm{round}(N F_k)`, in the order of :math:`(g, g', h)` (gray value,
    secondary key, tie hash). Exactly :math:`n_k` voxels lie below it, so the achieved
    fraction of every phase differs from its target by at most :math:`1/N`.

    For a histogram the boundary bin :math:`(L, B)` with :math:`c` voxels of which
    :math:`m` must go below is split at tie hash :math:`q = m / c`; because the hash is
    uniform the split is exact in expectation, with a standard deviation of
    :math:`\sqrt{q (1 - q) c} / N` (below 10⁻⁷ for a full scan).
    """
    phases, f = check_fractions(fractions)
    if isinstance(values, GrayHistogram):
        return _from_histogram(values, phases, f)
    values = np.asarray(values)
    if values.size == 0:
        raise InputError("values: expected at least one voxel inside the VOI, got none")
    if not (np.issubdtype(values.dtype, np.integer) or np.issubdtype(values.dtype, np.floating)):
        raise InputError(f"values: expected integer or float gray values, got {values.dtype}")
    if np.issubdtype(values.dtype, np.floating) and not np.all(np.isfinite(values)):
        raise InputError("values: expected finite gray values")
    if levels_per_8bit is None:
        levels_per_8bit = 256.0 if values.dtype.itemsize >= 2 and _is_int(values) else 1.0
    return _from_values(values, phases, f, secondary, tie, levels_per_8bit)


def _is_int(values: np.ndarray) -> bool:
    return np.issubdtype(values.dtype, np.integer)


def _select(keys: list[np.ndarray], n: int) -> tuple[float, float, float]:
    """Lexicographic key of the n-th smallest (0-based) element; O(N) by partitioning."""
    selected = []
    for level in range(len(keys)):
        key = keys[level]
        v = key if key.size == 1 else np.partition(key, n)[n : n + 1]
        v = v[0]
        selected.append(float(v))
        n -= int(np.count_nonzero(key < v))
        tied = key == v
        keys = [k[tied] for k in keys]
    return tuple(selected)


def _from_values(values, phases, f, secondary, tie, levels_per_8bit) -> FractionThresholds:
    primary = values.ravel()
    n = primary.size
    second = np.zeros(n) if secondary is None else np.asarray(secondary, dtype=float).ravel()
    if second.size != n:
        raise InputError(f"secondary: expected {n} values like `values`, got {second.size}")
    hashes = tie_hash(0, n) if tie is None else np.asarray(tie, dtype=float).ravel()
    if hashes.size != n:
        raise InputError(f"tie: expected {n} values like `values`, got {hashes.size}")

    counts_below = _target_counts(f, n, integer=True).astype(np.int64)
    keys = []
    for n_k in counts_below:
        if n_k >= n:
            keys.append((np.inf, np.inf, np.inf))
        else:
            keys.append(_select([primary, second, hashes], int(n_k)))
    keys = tuple(keys)

    # Achieved fractions: count the classified voxels (exact by construction).
    phase = np.zeros(n, dtype=np.int64)
    for p, s, t in keys:
        phase += _key_at_least(primary, second, hashes, p, s, t)
    achieved_counts = np.bincount(phase, minlength=len(phases))
    integer = _is_int(values)
    thresholds = np.array(
        [
            _effective_threshold(primary, k, integer, n_k)
            for k, n_k in zip(keys, counts_below, strict=True)
        ]
    )
    gray8 = _to_8bit(primary, levels_per_8bit, integer)
    hist8 = np.bincount(gray8, minlength=256).astype(float)
    return _result(
        phases, f, keys, thresholds, achieved_counts / n, hist8, n, levels_per_8bit, integer
    )


def _effective_threshold(primary, key, integer, n_k) -> float:
    """Threshold as a fractional gray level (integer data) or the boundary value (float)."""
    p = key[0]
    if not np.isfinite(p):
        return float(p)
    if not integer:
        return float(p)
    below_level = np.count_nonzero(primary < p)
    in_level = np.count_nonzero(primary == p)
    return float(p - 0.5 + (n_k - below_level) / in_level)


def _to_8bit(primary, levels_per_8bit, integer) -> np.ndarray:
    """8-bit gray level of each voxel: level g covers [g·s − ½, (g+1)·s − ½)."""
    g = np.floor((np.asarray(primary, dtype=np.float64) + 0.5) / levels_per_8bit)
    return np.clip(g, 0, 255).astype(np.int64)


def _ranges_8bit(thresholds, levels_per_8bit, hist8, f, n) -> tuple[list, np.ndarray]:
    """Nearest integer 8-bit ranges to the thresholds and the fractions they give."""
    bounds = [int(np.clip(np.rint((t + 0.5) / levels_per_8bit), 0, 256)) for t in thresholds]
    bounds = list(np.maximum.accumulate(bounds)) if bounds else []
    edges = [0, *bounds, 256]
    ranges = [(edges[k], edges[k + 1] - 1) for k in range(len(edges) - 1)]
    cum = np.concatenate([[0.0], np.cumsum(hist8)])
    fractions = np.array(
        [(cum[b] - cum[a]) / n for a, b in zip(edges[:-1], edges[1:], strict=True)]
    )
    return ranges, fractions


def _result(phases, f, keys, thresholds, achieved, hist8, n, levels_per_8bit, integer):
    ranges, frac8 = _ranges_8bit(thresholds, levels_per_8bit, hist8, f, n)
    return FractionThresholds(
        phases=phases,
        thresholds=thresholds,
        keys=keys,
        targets=dict(zip(phases, map(float, f), strict=True)),
        achieved=dict(zip(phases, map(float, achieved), strict=True)),
        ranges_8bit={p: (int(a), int(b)) for p, (a, b) in zip(phases, ranges, strict=True)},
        achieved_8bit=dict(zip(phases, map(float, frac8), strict=True)),
        n_voxels=float(n),
        integer_levels=integer,
    )


def _from_histogram(hist: GrayHistogram, phases, f) -> FractionThresholds:
    counts = hist.counts
    n = hist.total
    if n <= 0:
        raise InputError("histogram: expected at least one voxel inside the VOI, got none")
    flat = counts.ravel()
    cum = np.cumsum(flat)
    n_secondary = counts.shape[1]
    integer_counts = bool(np.all(flat == np.rint(flat)))
    targets = _target_counts(f, n, integer=integer_counts)
    keys, thresholds, below = [], [], []
    level_totals = counts.sum(axis=1)
    level_cum = np.concatenate([[0.0], np.cumsum(level_totals)])
    for n_k in targets:
        j = int(np.searchsorted(cum, n_k, side="right"))
        if j >= flat.size:
            keys.append((np.inf, np.inf, np.inf))
            thresholds.append(np.inf)
            below.append(n)
            continue
        level, sbin = divmod(j, n_secondary)
        prior = cum[j] - flat[j]
        q = (n_k - prior) / flat[j]
        keys.append((float(level), float(sbin), float(q)))
        # Effective fractional level: level L is read as [L − ½, L + ½).
        thresholds.append(level - 0.5 + (n_k - level_cum[level]) / level_totals[level])
        below.append(n_k)
    phase_counts = np.diff(np.concatenate([[0.0], below, [n]]))
    s = hist.levels_per_8bit
    g8 = np.clip(np.floor((np.arange(counts.shape[0]) + 0.5) / s), 0, 255).astype(np.int64)
    hist8 = np.bincount(g8, weights=level_totals, minlength=256)
    return _result(
        phases, f, tuple(keys), np.array(thresholds), phase_counts / n, hist8, n, s, True
    )
