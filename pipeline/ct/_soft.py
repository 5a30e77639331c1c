r"""Partial-volume-aware phase fractions for the tessellation (issue 22, item 3).

The hard labels of :mod:`pipeline.ct._segment` (the thesis's fraction-constrained gray
ranges, Ch. 4.5) stay for the pictures; the numbers of the tessellation (Ch. 4.6) come
from a soft estimate: every voxel of the VOI carries expected phase fractions
:math:`f_k \in [0, 1]`, :math:`\sum_k f_k = 1`, and an element's fraction of phase
:math:`k` is :math:`\sum f_k` over its voxels divided by its voxel count. Two things go
beyond CT-Analyser's thresholds:

1. **Air at the specimen surface.** The point-spread function mixes the air outside the
   surface into the outermost voxels, which then look like pore and binder. With the
   surface modelled as the cylinder of the mask's (envelope) area about the fitted
   axis, a voxel at depth :math:`d` below it holds the share
   :math:`a = \Phi(-d/\sigma_b)` of air in its blurred value, so the gray value of its
   material is

   .. math:: g_m = \frac{u - a\,g_\mathrm{air}}{1 - a}, \qquad a \le a_\max,

   with :math:`u` the corrected, unsmoothed gray value. The blur :math:`\sigma_b` and the
   air level :math:`g_\mathrm{air}` are fitted to the edge profile of the survey's
   sample slices (:func:`fit_specimen_edge`); :math:`a_\max` (0.3) keeps the noise of
   :math:`g_m`, which grows as :math:`1/(1 - a)`, within that of the interior voxels
   by a factor 1.4.
2. **Noise-aware soft thresholds.** Each voxel is taken to be one phase seen through
   Gaussian noise of standard deviation :math:`\sigma` (the width of the sucrose peak of
   :math:`g_m`). The thresholds :math:`c_0 < c_1 < c_2` apply to the noise-free value, so
   the expected indicator that a voxel lies above threshold :math:`k` is
   :math:`R_k(g_m) = \Phi((g_m - c_k)/\sigma)`, and

   .. math:: f = (1 - R_0,\; R_0 - R_1,\; R_1 - R_2,\; R_2)

   for pore, binder, sucrose, aluminium (the order of increasing attenuation, DESIGN.md).
   Each :math:`c_k` is the root of a monotone equation that makes the global soft
   fractions equal the mass-balance targets (Ch. 4.5, Table 4.7):
   :math:`\frac{1}{N}\sum_\mathrm{VOI} R_k = \sum_{j > k} F_j`.

Why not the two-phase partial-volume model between adjacent levels
(:math:`f_{k+1} = (g - \mu_k)/(\mu_{k+1} - \mu_k)`): pores and aluminium are only a few
voxels across, so most of their volume lies in mixed voxels with the *non-adjacent* phase
(pore next to sucrose reads as binder, aluminium in binder as sucrose); constrained to
the targets, those ramps end up spanning the level spacing and leak the noise of every
pure voxel into its neighbour phases, so the estimate follows the sucrose content. The
comparison on phantoms is in ``docs/ct-accuracy.md``.

Streaming: the soft fractions are a function of the material gray level (rounded to whole
gray levels, 0–255, as the unsmoothed level of the joint histogram), so the histogram pass
finds their thresholds: its joint histogram gives the unsmoothed levels of the VOI, and the
voxels of the surface band, the only ones whose material level differs, are moved to their
material level in a small correction histogram (:class:`MaterialHistogram`). The labelling
pass adds every voxel's fractions, its level's column of a fixed-point table
(:meth:`SoftFractionModel.fixed_point_table`), per tessellation element in integers, so
that the sums do not depend on the order of the chunks, threads or dask workers. A level
L stands for the gray values [L − ½, L + ½), and its fractions are the soft thresholds
averaged over that interval, which keeps the global constraint exact.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numba
import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.special import ndtr

from pipeline._errors import InputError
from pipeline.ct._kernels import axis_distance2, soft_levels

_PHASES = ("pore", "binder", "sucrose", "aluminium")
_EDGE_BAND_SIGMAS = 6.0
_PROFILE_RANGE_VOX = (-4.0, 6.0)
_PROFILE_BIN_VOX = 0.25


N_LEVELS = 256
"""Material gray levels 0–255 (the unsmoothed levels of the joint histogram)."""
FIXED_POINT = 2**32
"""Fixed-point unit of the per-element sums of the soft fractions (exact integer sums)."""


@dataclass(frozen=True)
class SoftFractionOptions:
    """Settings of the soft phase fractions.

    Attributes
    ----------
    noise_scale : float
        Width of the soft thresholds in units of the measured noise σ (> 0; 1 is the
        noise model; small values approach the hard thresholds on the material gray).
    edge_correction : bool
        Remove the air blurred into the outermost voxels (:func:`material_levels`).
    max_air_fraction : float
        Cap of the air share a of a voxel. The material gray value's noise grows as
        1/(1 − a) and the modelled surface is uncertain by about half a voxel, so the
        correction is limited to the voxels where it is reliable (measured caps in
        ``docs/ct-accuracy.md``).
    n_edge_samples : int
        Sample slices of the edge-profile fit (:func:`fit_specimen_edge`).
    """

    noise_scale: float = 1.0
    edge_correction: bool = True
    max_air_fraction: float = 0.3
    n_edge_samples: int = 12

    def __post_init__(self):
        if not (self.noise_scale > 0 and np.isfinite(self.noise_scale)):
            raise InputError(f"noise_scale: expected a positive number, got {self.noise_scale}")
        if not (0 <= self.max_air_fraction < 1):
            raise InputError(f"max_air_fraction: expected 0 <= a < 1, got {self.max_air_fraction}")
        if self.n_edge_samples < 1:
            raise InputError(f"n_edge_samples: expected >= 1, got {self.n_edge_samples}")

    def as_dict(self) -> dict:
        return {
            "noise_scale": self.noise_scale,
            "edge_correction": self.edge_correction,
            "max_air_fraction": self.max_air_fraction,
            "n_edge_samples": self.n_edge_samples,
        }


@dataclass(frozen=True)
class SpecimenEdge:
    """The blurred air-specimen step of a scan (:func:`fit_specimen_edge`).

    Attributes
    ----------
    air_gray : float
        Gray value of air (corrected 8-bit scale).
    blur_sigma_vox : float
        σ_b of the Gaussian step :math:`g_\\mathrm{air} + (g_s - g_\\mathrm{air})
        \\Phi(d/\\sigma_b)` across the surface (voxels); 0: no edge correction.
    specimen_gray : float
        Mean gray value of the material just inside the surface, g_s.
    """

    air_gray: float
    blur_sigma_vox: float
    specimen_gray: float = float("nan")

    def as_dict(self) -> dict:
        return {
            "air_gray": self.air_gray,
            "blur_sigma_vox": self.blur_sigma_vox,
            "specimen_gray": self.specimen_gray,
        }


def slice_radius(areas: np.ndarray) -> np.ndarray:
    """Radius (voxels) of the circle with each slice's mask area, the modelled surface."""
    return np.sqrt(np.asarray(areas, dtype=np.float64) / np.pi)


def edge_arrays(survey, z0: int, z1: int, edge: SpecimenEdge, options: SoftFractionOptions):
    """Per-slice axis position, surface radius and inner band limit of slices z0 … z1 − 1.

    ``survey`` is anything with the ``axis`` and per-slice mask ``areas`` of a ScanSurvey.

    Returns ``(cy, cx, radius, band_r2)`` float64 arrays: inside ``band_r2`` (the squared
    radius 6σ_b below the surface) voxels hold no air.
    """
    z = np.arange(z0, z1, dtype=np.float64)
    cy = survey.axis.center_yx[0] + survey.axis.slope_yx[0] * z
    cx = survey.axis.center_yx[1] + survey.axis.slope_yx[1] * z
    radius = slice_radius(survey.areas[z0:z1])
    sigma = edge.blur_sigma_vox if options.edge_correction else 0.0
    band = np.maximum(radius - _EDGE_BAND_SIGMAS * sigma, 0.0) ** 2
    if sigma <= 0:
        band = np.full_like(radius, np.inf)
    return cy, cx, radius, band


class SoftBinning:
    """What the labelling pass needs to bin the material gray value (picklable, small).

    Parameters
    ----------
    survey : ScanSurvey
        Its fitted axis and mask area per slice (the modelled surface) are kept.
    edge : SpecimenEdge
    options : SoftFractionOptions
    """

    def __init__(self, survey, edge: SpecimenEdge, options: SoftFractionOptions):
        self.axis = survey.axis
        self.areas = np.asarray(survey.areas)
        self.edge, self.options = edge, options

    def arrays(self, z0: int, z1: int):
        """``(cy, cx, radius, band_r2, params)`` of the fused kernels' ``soft`` input.

        ``params`` = (row slope, column slope, air gray, σ_b, maximum air share).
        """
        cy, cx, radius, band = edge_arrays(self, z0, z1, self.edge, self.options)
        sigma = self.edge.blur_sigma_vox if self.options.edge_correction else 0.0
        params = np.array(
            [
                self.axis.slope_yx[0],
                self.axis.slope_yx[1],
                self.edge.air_gray,
                sigma,
                self.options.max_air_fraction,
            ]
        )
        return cy, cx, radius, band, params


@numba.njit(cache=True)
def _levels_of_slice(u, q, cy, cx, sy, sx, radius, band_r2, edge):
    ny, nx = u.shape
    out = q.copy()
    zeros = np.zeros(nx, np.float32)
    for y in range(ny):
        soft_levels(out[y], u[y], zeros, np.float32(1.0), 0, y - cy, cx, sy, sx, radius,
                    band_r2, edge)  # fmt: skip
    return out


def material_levels(
    u: np.ndarray, z: int, survey, edge: SpecimenEdge, options: SoftFractionOptions
) -> np.ndarray:
    """Material gray level of every pixel of slice ``z`` (the streamed passes' rule).

    Parameters
    ----------
    u : (Y, X) float32 ndarray
        Corrected, unsmoothed gray values of the slice (8-bit scale).
    z : int
        Slice index (axis position and surface radius of the survey).

    Returns
    -------
    (Y, X) int64 ndarray
        Levels 0–255: the rounded, clipped :math:`g_m` (module docstring); ``rint(u)``
        deeper than 6σ_b below the surface.
    """
    u = np.ascontiguousarray(u, dtype=np.float32)
    q = np.clip(np.rint(u), 0, 255).astype(np.float32)
    cy, cx, radius, band = edge_arrays(survey, z, z + 1, edge, options)
    sy, sx = survey.axis.slope_yx
    sigma = edge.blur_sigma_vox if options.edge_correction else 0.0
    levels = _levels_of_slice(
        u, q, cy[0], cx[0], sy, sx, radius[0], band[0],
        (edge.air_gray, sigma, options.max_air_fraction),
    )  # fmt: skip
    return levels.astype(np.int64)


@dataclass(frozen=True)
class MaterialHistogram:
    """Material gray levels of a scan's VOI, from the histogram pass.

    Attributes
    ----------
    counts : (256,) int64 ndarray
        Voxels per material gray level: the joint histogram's unsmoothed levels with the
        surface band's voxels moved to their material level.
    edge : SpecimenEdge
    options : SoftFractionOptions
    """

    counts: np.ndarray
    edge: SpecimenEdge
    options: SoftFractionOptions

    @classmethod
    def from_pass(cls, joint: np.ndarray, delta: np.ndarray, edge, options) -> MaterialHistogram:
        """From the joint histogram (1024, 256) and the band's level changes (256,)."""
        counts = np.asarray(joint, dtype=np.int64).sum(axis=0) + np.asarray(delta, np.int64)
        if np.any(counts < 0):
            raise ValueError("material histogram: negative counts (inconsistent passes)")
        return cls(counts, edge, options)


@numba.njit(cache=True)
def _profile_of_slice(plane, cy, cx, sy, sx, radius, lo, width, sums, counts):
    """Add a slice's pixels with depth ``radius − r`` in [lo, lo + width · bins) to the bins."""
    ny, nx = plane.shape
    n_bins = sums.size
    inv_norm = 1.0 / (1.0 + sy * sy + sx * sx)
    outer = radius - lo + 2.0  # the tilt shortens r by less than two voxels here
    for y in range(ny):
        dy = y - cy
        if abs(dy) >= outer:
            continue
        half = math.sqrt(outer * outer - dy * dy)
        for x in range(max(int(cx - half), 0), min(int(cx + half) + 2, nx)):
            depth = radius - math.sqrt(axis_distance2(dy, x - cx, sy, sx, inv_norm))
            b = int(math.floor((depth - lo) / width))
            if 0 <= b < n_bins:
                sums[b] += plane[y, x]
                counts[b] += 1


def edge_profile(planes, slices, survey) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean gray value against depth below the modelled surface (bins of 1/4 voxel).

    Parameters
    ----------
    planes : iterable of (Y, X) float ndarrays
        Corrected, unsmoothed sample slices.
    slices : sequence of int
        Their slice indices.

    Returns
    -------
    depth, mean, count : (B,) ndarrays
        Bin centres d (voxels, positive inside), mean gray value and pixel count.
    """
    lo, hi = _PROFILE_RANGE_VOX
    n_bins = int(round((hi - lo) / _PROFILE_BIN_VOX))
    sums = np.zeros(n_bins)
    counts = np.zeros(n_bins)
    sy, sx = survey.axis.slope_yx
    radii = slice_radius(survey.areas)
    for plane, z in zip(planes, slices, strict=True):
        cy, cx = survey.axis.at(z)
        plane = np.ascontiguousarray(plane, dtype=np.float64)
        _profile_of_slice(plane, cy, cx, sy, sx, radii[z], lo, _PROFILE_BIN_VOX, sums, counts)
    centres = lo + _PROFILE_BIN_VOX * (np.arange(n_bins) + 0.5)
    with np.errstate(invalid="ignore", divide="ignore"):
        return centres, sums / counts, counts


def fit_edge_profile(depth, mean, count) -> SpecimenEdge:
    r"""Least-squares Gaussian step through an edge profile.

    Notes
    -----
    .. math:: \bar u(d) = g_\mathrm{air} + (g_s - g_\mathrm{air})\,\Phi(d/\sigma_b),

    fitted with weights :math:`\sqrt{n}` of the bin counts. The blur conserves the mean
    gray value, so the same step describes the air share of every voxel near the surface.

    Raises
    ------
    InputError
        Too few pixels on either side of the surface to fit the step.
    """
    ok = np.isfinite(mean) & (count > 0)
    depth, mean, weight = depth[ok], mean[ok], np.sqrt(count[ok])
    if (depth < -1).sum() < 2 or (depth > 2).sum() < 2:
        raise InputError(
            "specimen edge: expected air outside and specimen inside the modelled surface in "
            "the sample slices, found too few pixels to fit the blurred step"
        )
    air0, mat0 = mean[depth < -2].mean(), mean[depth > 3].mean()

    def residual(p):
        air, mat, sigma = p
        return (air + (mat - air) * ndtr(depth / sigma) - mean) * weight

    fit = least_squares(residual, [air0, mat0, 1.0], bounds=([-1e3, -1e3, 0.05], [1e3, 1e3, 8.0]))
    air, mat, sigma = (float(v) for v in fit.x)
    return SpecimenEdge(air_gray=air, blur_sigma_vox=sigma, specimen_gray=mat)


def fit_specimen_edge(engine, survey, options: SoftFractionOptions) -> SpecimenEdge:
    """The blurred air-specimen step of a scan from evenly spaced sample slices.

    Parameters
    ----------
    engine : pipeline.ct._stream.ChunkEngine
        Gives the corrected, unsmoothed slices (:meth:`ChunkEngine.corrected_slice`).
    survey : ScanSurvey
        Fitted axis and mask area per slice (the modelled surface).
    options : SoftFractionOptions
        ``n_edge_samples`` slices; without ``edge_correction`` the blur is 0.
    """
    held = np.flatnonzero(survey.areas > 0)
    spread = np.linspace(0, held.size - 1, options.n_edge_samples).round().astype(np.int64)
    picks = [int(z) for z in held[np.unique(spread)]]
    depth, mean, count = edge_profile((engine.corrected_slice(z) for z in picks), picks, survey)
    edge = fit_edge_profile(depth, mean, count)
    if not options.edge_correction:
        return SpecimenEdge(edge.air_gray, 0.0, edge.specimen_gray)
    return edge


def _bin_ramp(lo: np.ndarray, hi: np.ndarray, c: float, sigma: float) -> np.ndarray:
    r"""Mean of :math:`\Phi((g - c)/\sigma)` over uniform g in each bin [lo, hi).

    :math:`\frac{\sigma}{w}[G(t_\mathrm{hi}) - G(t_\mathrm{lo})]` with
    :math:`G(t) = t\,\Phi(t) + \varphi(t)`, :math:`t = (g - c)/\sigma`, continuous in c.
    """
    if np.isposinf(c):
        return np.zeros_like(lo)
    if np.isneginf(c):
        return np.ones_like(lo)
    ta, tb = (lo - c) / sigma, (hi - c) / sigma
    pdf = 1.0 / np.sqrt(2.0 * np.pi)
    ga = ta * ndtr(ta) + pdf * np.exp(-0.5 * ta * ta)
    gb = tb * ndtr(tb) + pdf * np.exp(-0.5 * tb * tb)
    return np.clip((gb - ga) * sigma / (hi - lo), 0.0, 1.0)


@dataclass(frozen=True)
class SoftFractionModel:
    """Soft phase fractions as a function of the material gray value (module docstring).

    Attributes
    ----------
    thresholds : (3,) float ndarray
        :math:`c_0 < c_1 < c_2` on the material gray value (±inf for an empty phase).
    sigma : float
        Width σ of the soft thresholds (gray levels).
    noise_sigma : float
        Measured noise of the material gray value (sucrose peak).
    edge : SpecimenEdge
    options : SoftFractionOptions
    targets, achieved : dict phase → fraction
        Mass-balance targets and the soft fractions of the whole VOI.
    """

    thresholds: np.ndarray
    sigma: float
    noise_sigma: float
    edge: SpecimenEdge
    options: SoftFractionOptions
    targets: dict
    achieved: dict

    def table(self) -> np.ndarray:
        """(256, 4) fractions of pore, binder, sucrose, aluminium at every material level."""
        levels = np.arange(N_LEVELS, dtype=np.float64)
        return fractions_of_bins(levels - 0.5, levels + 0.5, self.thresholds, self.sigma)

    def fixed_point_table(self) -> np.ndarray:
        """(4, 256) int64 table in units of :data:`FIXED_POINT`, every column summing to it.

        The labelling pass adds the column of every voxel's level per element: integer
        sums are exact and do not depend on the order of the additions.
        """
        table = np.rint(self.table() * FIXED_POINT).astype(np.int64)
        rows = np.arange(N_LEVELS)
        largest = np.argmax(table, axis=1)
        table[rows, largest] += FIXED_POINT - table.sum(axis=1)
        return np.ascontiguousarray(table.T)

    def fractions(self, levels: np.ndarray) -> np.ndarray:
        """(..., 4) fractions of voxels given their material levels (:func:`material_levels`)."""
        return self.table()[np.asarray(levels)]

    def record(self) -> dict:
        return {
            "model": "noise-aware soft thresholds on the edge-corrected unsmoothed gray value",
            "thresholds": [float(c) for c in self.thresholds],
            "sigma": self.sigma,
            "noise_sigma": self.noise_sigma,
            "edge": self.edge.as_dict(),
            "options": self.options.as_dict(),
            "targets": dict(self.targets),
            "achieved": dict(self.achieved),
        }

    def record_json(self) -> str:
        return json.dumps(self.record(), sort_keys=True)


def fractions_of_bins(lo, hi, thresholds, sigma: float) -> np.ndarray:
    """(n, 4) soft fractions of bins [lo, hi) for thresholds c_0 < c_1 < c_2 and width σ."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    r = [_bin_ramp(lo, hi, float(c), sigma) for c in thresholds]
    # Equal widths keep R_0 >= R_1 >= R_2 for ordered c; the minimum guards rounding.
    r1 = np.minimum(r[1], r[0])
    r2 = np.minimum(r[2], r1)
    out = np.stack([1.0 - r[0], r[0] - r1, r1 - r2, r2], axis=-1)
    return np.clip(out, 0.0, 1.0)


def noise_sigma(hist: np.ndarray) -> tuple[float, float]:
    r"""Mode and noise σ of the material gray value from its histogram over levels.

    The mode is the sucrose peak (the largest phase of these formulations). Its lower side
    holds the partial-volume mixtures, so σ is the upper half width at half maximum over
    :math:`\sqrt{2 \ln 2}` (at least half a level).

    Raises
    ------
    InputError
        An empty histogram, or a peak without an upper half-maximum crossing.
    """
    counts = np.asarray(hist, dtype=np.float64)
    if counts.sum() <= 0:
        raise InputError("soft fractions: the VOI is empty; expected specimen voxels")
    smooth = np.convolve(counts, np.ones(5) / 5, mode="same")
    k = int(np.argmax(smooth))
    half = 0.5 * smooth[k]
    above = np.flatnonzero(smooth[k:] < half)
    if above.size == 0:
        raise InputError("soft fractions: the gray histogram has no peak to measure the noise")
    j = k + int(above[0])
    # Linear interpolation of the half-maximum crossing between levels j − 1 and j.
    frac = (smooth[j - 1] - half) / max(smooth[j - 1] - smooth[j], 1e-300)
    hwhm = j - 1 + frac - k
    return float(k), max(hwhm, 0.5) / np.sqrt(2.0 * np.log(2.0))


def fit_soft_fractions(
    material: MaterialHistogram, targets: Mapping[str, float]
) -> SoftFractionModel:
    r"""Soft thresholds whose global fractions equal the targets (module docstring).

    Parameters
    ----------
    material : MaterialHistogram
        Material gray levels of the whole VOI.
    targets : mapping phase → fraction
        Pore, binder, sucrose, aluminium (the mass-balance targets of Ch. 4.5).

    Notes
    -----
    With :math:`n_L` voxels at level :math:`L` and :math:`ar R_k(L; c)` the ramp
    :math:`\Phi((g - c)/\sigma)` averaged over :math:`g \in [L - ½, L + ½)`, the
    threshold :math:`c_k` solves

    .. math:: rac{1}{N} \sum_L n_L\, ar R_k(L; c_k) = \sum_{j > k} F_j ,

    whose left side falls monotonically from 1 to 0 as :math:`c_k` grows: a bracketed
    1-D root find (Brent) per threshold. Since the targets' tails decrease,
    :math:`c_0 < c_1 < c_2`, and the phase fractions, the differences of consecutive
    ramps, lie in [0, 1].
    """
    f = np.array([float(targets[p]) for p in _PHASES])
    counts = np.asarray(material.counts, dtype=np.float64)
    n = counts.sum()
    _, noise = noise_sigma(counts)
    sigma = material.options.noise_scale * noise
    levels = np.arange(N_LEVELS, dtype=np.float64)
    lo, hi = levels - 0.5, levels + 0.5
    bracket = (-40 * sigma - 1.0, N_LEVELS + 40 * sigma + 1.0)
    thresholds = []
    for tail in (f[1:].sum(), f[2:].sum(), f[3:].sum()):
        if tail <= 1e-15:
            thresholds.append(np.inf)
            continue
        if tail >= 1 - 1e-15:
            thresholds.append(-np.inf)
            continue

        def excess(c, tail=tail):
            return float(counts @ _bin_ramp(lo, hi, c, sigma)) / n - tail

        thresholds.append(brentq(excess, *bracket, xtol=1e-10, rtol=1e-14, maxiter=200))
    thresholds = np.array(thresholds)
    achieved = (counts @ fractions_of_bins(lo, hi, thresholds, sigma)) / n
    return SoftFractionModel(
        thresholds=thresholds,
        sigma=float(sigma),
        noise_sigma=float(noise),
        edge=material.edge,
        options=material.options,
        targets=dict(zip(_PHASES, map(float, f), strict=True)),
        achieved=dict(zip(_PHASES, map(float, achieved), strict=True)),
    )
