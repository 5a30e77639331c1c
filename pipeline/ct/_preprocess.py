"""Preprocessing of reconstructed slices: rings, cupping and 3D Gaussian smoothing (Ch. 4.5).

All functions are pure and work on one slab with a halo, so that the streamed result
equals what a whole-volume filter would give (the halo is the Gaussian kernel radius).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numba
import numpy as np
from scipy import ndimage

from pipeline._errors import InputError
from pipeline.ct._kernels import convolve_yx

_TRUNCATE = 4.0
RHO_BINS_PER_VOX = 4
# The outer rim (r > 0.92 R) is darkened by the partial volume with air: left out of the fit.
_CUPPING_U_MAX = 0.85


@dataclass(frozen=True)
class PreprocessSettings:
    """Preprocessing settings; apply the same to every scan of a specimen (Ch. 4.5).

    Attributes
    ----------
    ring_removal : bool
        Remove ring artifacts about the rotation axis.
    ring_filter_vox : int
        Length (voxels, odd) of the radial median filter that separates rings from the
        angular-mean profile.
    ring_min_radius_vox : float
        Rings are not corrected closer than this to the rotation axis (too few pixels).
    cupping_correction : bool
        Remove the radial beam-hardening trend inside the specimen.
    smoothing_sigma_vox : float
        Standard deviation of the 3D Gaussian smoothing in voxels (0: none).
    rotation_center_yx : (float, float) or None
        Rotation axis in the slice (default: the image centre, as NRecon reconstructs).
    """

    ring_removal: bool = True
    ring_filter_vox: int = 9
    ring_min_radius_vox: float = 8.0
    cupping_correction: bool = True
    smoothing_sigma_vox: float = 1.0
    rotation_center_yx: tuple[float, float] | None = None

    def __post_init__(self):
        if self.ring_filter_vox < 3 or self.ring_filter_vox % 2 == 0:
            raise InputError(
                f"ring_filter_vox: expected an odd length >= 3, got {self.ring_filter_vox}"
            )
        if self.smoothing_sigma_vox < 0:
            raise InputError(f"smoothing_sigma_vox: expected >= 0, got {self.smoothing_sigma_vox}")

    @property
    def halo(self) -> int:
        """Slices needed on each side of a slab (the Gaussian kernel radius)."""
        return int(_TRUNCATE * self.smoothing_sigma_vox + 0.5)

    def as_dict(self) -> dict:
        return asdict(self)


def to_gray8(block: np.ndarray) -> np.ndarray:
    """Gray values on the 8-bit scale as float32 (16-bit data divided by 256)."""
    if block.dtype == np.uint8:
        return block.astype(np.float32)
    if block.dtype == np.uint16:
        return block.astype(np.float32) * np.float32(1 / 256)
    if np.issubdtype(block.dtype, np.floating):
        return block.astype(np.float32, copy=False)
    raise InputError(f"gray values: expected uint8 or uint16, got {block.dtype}")


def rotation_radius(shape_yx: tuple[int, int], center_yx=None) -> np.ndarray:
    """Distance of every pixel from the rotation axis in bins of 1/4 voxel, as int32.

    Ring artifacts are about one detector pixel wide; quarter-voxel bins resolve them
    (whole-voxel bins would average a ring with its flanks).
    """
    ny, nx = shape_yx
    cy, cx = ((ny - 1) / 2, (nx - 1) / 2) if center_yx is None else center_yx
    y = (np.arange(ny, dtype=np.float32) - np.float32(cy))[:, None]
    x = (np.arange(nx, dtype=np.float32) - np.float32(cx))[None, :]
    return np.rint(np.sqrt(y * y + x * x) * RHO_BINS_PER_VOX).astype(np.int32)


def ring_profile_sums(plane: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Sum of gray values per radius bin about the rotation axis of one slice."""
    return _ring_sums(np.ascontiguousarray(plane), rho, int(rho.max()) + 1)


@numba.njit(cache=True)
def _ring_sums(plane, rho, n):
    sums = np.zeros(n)
    for y in range(plane.shape[0]):
        for x in range(plane.shape[1]):
            sums[rho[y, x]] += plane[y, x]
    return sums


def ring_signal(
    sums: np.ndarray,
    n_slices: int,
    rho: np.ndarray,
    settings: PreprocessSettings,
    *,
    rho_counts: np.ndarray | None = None,
) -> np.ndarray:
    r"""Ring artifact signal :math:`s(\rho)` from the angular-mean profile of a slice group.

    Parameters
    ----------
    sums : (n_rho,) float ndarray
        :func:`ring_profile_sums` added over ``n_slices`` slices.
    rho : (Y, X) int32 ndarray
        Pixel distance from the rotation axis (:func:`rotation_radius`).
    rho_counts : (n_rho,) ndarray, optional
        Pixels per radius bin, ``np.bincount(rho.ravel())`` (pass it when calling for
        many groups: counting a full slice takes as long as the rest).

    Notes
    -----
    In polar coordinates about the rotation axis a ring is a stripe of constant radius
    ρ. Averaging over the angle and the slices of a group gives the profile
    :math:`\bar g(\rho)`; the ring signal is its high-pass part
    :math:`s(\rho) = \bar g(\rho) - \operatorname{median}_{L}\bar g(\rho)` (a median of
    length :math:`L` along ρ keeps the specimen edge, a step), and
    :math:`g \leftarrow g - s(\rho)` is the stripe filter mapped back to the slice. The
    signal is set to zero within ``ring_min_radius_vox`` of the axis.
    """
    if rho_counts is None:
        rho_counts = np.bincount(rho.ravel(), minlength=sums.size)
    counts = rho_counts.astype(np.float64) * n_slices
    filled = counts > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        profile = np.where(filled, sums / counts, 0.0)
    # Near the axis some quarter-voxel bins hold no pixel: interpolate them for the median.
    bins = np.arange(sums.size)
    profile = np.interp(bins, bins[filled], profile[filled])
    size = settings.ring_filter_vox * RHO_BINS_PER_VOX + 1
    trend = ndimage.median_filter(profile, size=size, mode="nearest")
    signal = (profile - trend).astype(np.float32)
    signal[: int(np.ceil(settings.ring_min_radius_vox * RHO_BINS_PER_VOX))] = 0.0
    return signal


def cupping_offset(
    shape_yx: tuple[int, int], center_yx: tuple[float, float], radius_vox: float, coefficient
) -> np.ndarray:
    r"""Additive cupping correction of one slice: :math:`-b\,(r^2/R^2 - 1/2)`.

    Notes
    -----
    Beam hardening makes the gray value of a homogeneous cylinder grow towards the rim;
    the trend of the dominant (sucrose) peak over radial bands is fitted as
    :math:`g_\mathrm{peak}(r) = a + b\,r^2/R^2` (:func:`fit_cupping`). Subtracting
    :math:`b (r^2/R^2 - 1/2)` flattens it while keeping the area mean (the mean of
    :math:`r^2/R^2` over the disc is 1/2). Fitting the position of the peak rather than
    the mean gray value makes the correction independent of the phase fractions, so a
    real radial gradient of sucrose content is not mistaken for cupping.
    """
    ny, nx = shape_yx
    y = (np.arange(ny, dtype=np.float32) - np.float32(center_yx[0]))[:, None]
    x = (np.arange(nx, dtype=np.float32) - np.float32(center_yx[1]))[None, :]
    r2 = (y * y + x * x) / np.float32(radius_vox * radius_vox)
    return (-np.float32(coefficient) * (np.minimum(r2, 1.0) - np.float32(0.5))).astype(np.float32)


def fit_cupping(
    planes: np.ndarray,
    masks: np.ndarray,
    centers_yx: np.ndarray,
    radius_vox: float,
    *,
    n_bands: int = 12,
) -> float:
    r"""Cupping coefficient :math:`b` from the dominant peak position per radial band.

    Parameters
    ----------
    planes : (N, Y, X) float32 ndarray
        Sample slices (ring-corrected, unsmoothed, 8-bit scale).
    masks : (N, Y, X) bool ndarray
        Specimen masks of those slices.
    centers_yx : (N, 2) float ndarray
        Specimen axis in each slice.
    radius_vox : float
        Specimen radius.

    Returns
    -------
    float
        :math:`b` of :math:`g_\mathrm{peak}(r) = a + b r^2/R^2` (weighted least squares
        over bands; each band's peak is refined by a parabola through the smoothed
        histogram maximum); bands beyond :math:`r^2/R^2 = 0.85` are left out because
        the partial volume with the surrounding air darkens the rim.
    """
    hist = np.zeros((n_bands, 256), dtype=np.int64)
    for plane, mask, (cy, cx) in zip(planes, masks, centers_yx, strict=True):
        _band_histogram(
            np.asarray(plane, dtype=np.float32), mask, float(cy), float(cx), radius_vox**2, hist
        )
    u_mid, peaks, weights = [], [], []
    for b in range(n_bands):
        if hist[b].sum() < 100:
            continue
        h = ndimage.gaussian_filter1d(hist[b], 3.0)
        k = int(np.argmax(h[1:255])) + 1
        denom = h[k - 1] - 2 * h[k] + h[k + 1]
        shift = 0.5 * (h[k - 1] - h[k + 1]) / denom if denom != 0 else 0.0
        u_mid.append((b + 0.5) / n_bands * _CUPPING_U_MAX)
        peaks.append(k + shift)
        weights.append(np.sqrt(hist[b].sum()))
    if len(peaks) < 3:
        return 0.0
    w = np.asarray(weights)
    design = np.column_stack([np.ones(len(u_mid)), u_mid]) * w[:, None]
    coef, *_ = np.linalg.lstsq(design, np.asarray(peaks) * w, rcond=None)
    return float(coef[1])


@numba.njit(cache=True)
def _band_histogram(plane, mask, cy, cx, r2, hist):
    """Add a slice's masked gray values (rounded, 0–255) per radial band of u = r²/R²."""
    n_bands = hist.shape[0]
    for y in range(plane.shape[0]):
        dy = y - cy
        for x in range(plane.shape[1]):
            if not mask[y, x]:
                continue
            dx = x - cx
            u = (dy * dy + dx * dx) / r2
            if u >= _CUPPING_U_MAX:
                continue
            band = min(int(u / _CUPPING_U_MAX * n_bands), n_bands - 1)
            gray = int(min(max(np.rint(plane[y, x]), np.float32(0.0)), np.float32(255.0)))
            hist[band, gray] += 1


def gaussian_weights(sigma_vox: float) -> np.ndarray:
    """Normalised 1D Gaussian weights truncated at 4σ (as scipy.ndimage.gaussian_filter)."""
    radius = int(_TRUNCATE * sigma_vox + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    weights = np.exp(-0.5 * (x / sigma_vox) ** 2)
    return (weights / weights.sum()).astype(np.float32)


def gaussian_smooth(
    block: np.ndarray, sigma_vox: float, keep: tuple[int, int] | None = None
) -> np.ndarray:
    r"""3D Gaussian smoothing of a slab with halo (Shapiro & Stockman, 2001).

    Notes
    -----
    .. math:: \tilde g = G_\sigma * g, \quad G_\sigma(\mathbf x) \propto
              e^{-|\mathbf x|^2 / 2\sigma^2}

    separable, truncated at 4σ with edge replication (``mode="nearest"`` of
    :func:`scipy.ndimage.gaussian_filter`, which it reproduces to float32 rounding) and run
    in parallel with numba. With a halo of :attr:`PreprocessSettings.halo` slices the slab
    result equals whole-volume filtering. ``keep = (z0, z1)`` computes only those slices
    of the block (the slab without its halo), which halves work and memory.
    """
    z0, z1 = (0, block.shape[0]) if keep is None else keep
    if sigma_vox <= 0:
        return block[z0:z1]
    weights = gaussian_weights(sigma_vox)
    data = np.ascontiguousarray(block, dtype=np.float32)
    along_z = np.empty((z1 - z0, *data.shape[1:]), dtype=np.float32)
    _convolve_z(data, weights, along_z, z0)
    out = np.empty_like(along_z)
    convolve_yx(along_z, weights, out)
    return out


@numba.njit(cache=True, parallel=True, fastmath=True)
def _convolve_z(src, w, dst, z0):
    """Convolve along z; output slice k is source slice z0 + k."""
    nz, ny, nx = src.shape
    r = (w.size - 1) // 2
    for y in numba.prange(ny):
        for k0 in range(dst.shape[0]):
            z = z0 + k0
            for x in range(nx):
                dst[k0, y, x] = 0.0
            for k in range(-r, r + 1):
                zz = min(max(z + k, 0), nz - 1)
                wk = w[k + r]
                for x in range(nx):
                    dst[k0, y, x] += wk * src[zz, y, x]
