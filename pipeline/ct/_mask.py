"""Specimen mask ("shrink-wrap", thesis Fig. 4.16) and the specimen volume (Ch. 4.5)."""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage
from skimage.filters import threshold_otsu

_COARSE_TARGET = 320


def air_threshold(planes: np.ndarray) -> float:
    """Gray value separating air (and pores) from the specimen material.

    Parameters
    ----------
    planes : (N, Y, X) float32 ndarray
        Sample slices on the 8-bit scale.

    Returns
    -------
    float
        Midway between the air peak and Otsu's threshold of the 3 × 3 box-filtered sample
        slices. Otsu alone separates air *and pores* from the dense phases and would cut
        the binder off the surface; halfway down to the air peak keeps the binder while
        the box filter keeps noise out.
    """
    smoothed = ndimage.uniform_filter(planes.astype(np.float32), size=(1, 3, 3))[:, ::2, ::2]
    otsu = float(threshold_otsu(smoothed))
    below = smoothed[smoothed < otsu]
    hist, edges = np.histogram(below, bins=64)
    air_peak = 0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1])
    return 0.5 * (air_peak + otsu)


def _coarse_factor(shape_yx: tuple[int, int]) -> int:
    return max(1, min(shape_yx) // _COARSE_TARGET)


def slice_mask(plane: np.ndarray, threshold: float, *, closing_vox: int = 2) -> np.ndarray:
    """Specimen cross-section of one slice, internal pores included.

    Parameters
    ----------
    plane : (Y, X) float ndarray
        Slice on the 8-bit scale.
    threshold : float
        Air/material threshold (:func:`air_threshold`).
    closing_vox : int
        Radius of the morphological closing that bridges surface pores and gaps (in
        coarse pixels).

    Returns
    -------
    (Y, X) bool ndarray

    Notes
    -----
    Like CT-Analyser's shrink-wrap the boundary follows the specimen outline while
    pores inside are part of the VOI: material (box-filtered gray > threshold) → the
    largest connected component → closing → hole filling. Large slices are processed on
    a block-mean grid of about 320² and only the boundary band is refined at full
    resolution, which keeps the mask at a few ms per slice.
    """
    b = _coarse_factor(plane.shape)
    ny, nx = plane.shape
    if b == 1:
        coarse = ndimage.uniform_filter(plane.astype(np.float32), size=3)
    else:
        coarse = _block_mean(plane, b)
    material = coarse > threshold
    material = ndimage.binary_opening(material)
    labels, n = ndimage.label(material)
    if n == 0:
        return np.zeros(plane.shape, dtype=bool)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    body = labels == int(np.argmax(sizes))
    if closing_vox > 0:
        pad = closing_vox + 1
        body = np.pad(body, pad)
        body = ndimage.binary_closing(body, ndimage.generate_binary_structure(2, 1), closing_vox)
        body = body[pad:-pad, pad:-pad]
    body = ndimage.binary_fill_holes(body)
    if b == 1:
        return body
    inner = ndimage.binary_erosion(body)
    outer = ndimage.binary_dilation(body)
    return _refine_band(np.ascontiguousarray(plane), inner, outer, b, np.float32(threshold))


@numba.njit(cache=True, parallel=True)
def _block_mean(plane, b):
    """Mean over b × b blocks (the coarse grid of a large slice)."""
    cy, cx = plane.shape[0] // b, plane.shape[1] // b
    out = np.zeros((cy, cx), dtype=np.float32)
    scale = 1.0 / (b * b)
    for i in numba.prange(cy):
        for y in range(i * b, (i + 1) * b):
            for x in range(cx * b):
                out[i, x // b] += plane[y, x]
        for j in range(cx):
            out[i, j] *= scale
    return out


@numba.njit(cache=True, parallel=True)
def _refine_band(plane, inner, outer, b, threshold):
    """Full-resolution mask: coarse interior, plus 3 × 3-mean material in the band."""
    ny, nx = plane.shape
    cy, cx = inner.shape
    out = np.zeros((ny, nx), dtype=np.bool_)
    for y in numba.prange(ny):
        i = min(y // b, cy - 1)
        for x in range(nx):
            j = min(x // b, cx - 1)
            if y // b >= cy or x // b >= cx:
                continue
            if inner[i, j]:
                out[y, x] = True
            elif outer[i, j]:
                total = 0.0
                count = 0
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        yy, xx = y + dy, x + dx
                        if 0 <= yy < ny and 0 <= xx < nx:
                            total += plane[yy, xx]
                            count += 1
                out[y, x] = total > threshold * count
    return out


def touches_border(mask: np.ndarray) -> bool:
    """Whether a slice mask reaches the edge of the field of view."""
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
