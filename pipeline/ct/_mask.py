"""Specimen mask ("shrink-wrap", thesis Fig. 4.16) and the specimen volume (Ch. 4.5)."""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage
from skimage.filters import threshold_otsu

_COARSE_TARGET = 200
_CLOSING_PX = 16
"""Closing radius in full-resolution pixels on the coarse grid (0.16 mm at 10 µm)."""
_EDGE_SAMPLE_PIXELS = 30_000_000
"""Pixels of the sample slices the level is matched on (4 slices of 2570², all of small ones)."""
_EDGE_WIDTH_PX = 4
"""Half width of the band across the specimen edge (voxels): wider than the blur."""
_EDGE_RING_PX = 16
"""Width of the air and specimen rings beside the band that give their gray values."""
_EDGE_BISECTIONS = 12
"""Bisection steps of the mask level (about 0.03 gray levels on a step of 140)."""
_ENVELOPE_WINDOW_VOX = 41.0
"""Arc length (voxels) of the envelope's running robust centre: several open-pore mouths."""
_ENVELOPE_HALF_WIDTH_VOX = 4.0
"""Half length of the gray profile sampled along each ray about the level mask's edge."""
_ENVELOPE_STEP_VOX = 0.25
"""Sample spacing along a ray (voxels)."""
_ENVELOPE_DERIVATIVE_SIGMA_VOX = 0.5
"""σ of the derivative-of-Gaussian along a ray (voxels): the noise, not the edge, is smoothed."""
_ENVELOPE_MIN_RADIUS_VOX = 8.0
"""Slices whose level mask is smaller than this radius keep the level mask."""


def air_threshold(planes: np.ndarray) -> float:
    r"""Gray value of the specimen edge: the level whose mask has the partial-volume area.

    Parameters
    ----------
    planes : (N, Y, X) ndarray
        Sample slices (uint8, uint16 or already on the 8-bit scale as float).

    Returns
    -------
    float
        The level :math:`g_e` at which the masks (:func:`plane_runs`) of the sample
        slices that hold the specimen (evenly chosen, up to :data:`_EDGE_SAMPLE_PIXELS`
        pixels in all) cover, in total, their partial-volume area :math:`A_\mathrm{pv}`
        (:func:`partial_volume_area`).

    Notes
    -----
    The blur conserves the mean gray value, so the voxels across the edge add up to the
    specimen's area when each counts by its covered fraction, and the mask is unbiased
    when it has that area (issue 22, item 2; ``docs/ct-accuracy.md``). A fixed level
    such as the half maximum of the mean step is not: surface binder and pores lie
    below it, and the shrink-wrap's closing fills some of what a level cuts. The
    specimen is first found with a lower level, midway between the air peak and Otsu's
    threshold of the 3 × 3 box-filtered slices (Otsu alone separates air *and pores*
    from the dense phases), then :math:`g_e` is found by bisection between the local
    air and edge gray values.
    """
    smoothed = np.stack([_box3_every_other(np.asarray(p), _scale(p)) for p in planes])
    otsu = float(threshold_otsu(smoothed))
    below = smoothed[smoothed < otsu]
    hist, edges = np.histogram(below, bins=64)
    air_peak = 0.5 * (edges[np.argmax(hist)] + edges[np.argmax(hist) + 1])
    material = 0.5 * (air_peak + otsu)
    n = max(1, min(len(planes), _EDGE_SAMPLE_PIXELS // max(1, planes[0].size)))
    picks = np.unique(np.linspace(0, len(planes) - 1, n).round().astype(int))
    samples = [
        np.asarray(planes[k], dtype=np.float32) * np.float32(_scale(planes[k])) for k in picks
    ]
    found = [(p, partial_volume_area(p, material)) for p in samples]
    samples = [p for p, e in found if e is not None]
    estimates = [e for _, e in found if e is not None]
    if not estimates:
        return material
    grids = [_coarse(p) for p in samples]
    target = sum(e[0] for e in estimates)
    lo = min(e[1] for e in estimates)
    hi = max(e[2] for e in estimates)
    if not lo < hi:
        return material
    for _ in range(_EDGE_BISECTIONS):
        level = 0.5 * (lo + hi)
        area = sum(_mask_area(p, c, level) for p, c in zip(samples, grids, strict=True))
        lo, hi = (level, hi) if area > target else (lo, level)
    return 0.5 * (lo + hi)


def partial_volume_area(plane: np.ndarray, threshold: float):
    r"""Specimen area of one slice with the edge voxels counted by their covered fraction.

    Parameters
    ----------
    plane : (Y, X) float32 ndarray
        Slice on the 8-bit scale.
    threshold : float
        A level that finds the specimen (the first, low mask level).

    Returns
    -------
    (float, float, float) or None
        :math:`A_\mathrm{pv}` in pixels, the local air gray value :math:`g_a` and the
        edge gray value :math:`g_s`; ``None`` if the slice has no specimen.

    Notes
    -----
    With :math:`B` the mask at ``threshold``, :math:`I` its erosion and :math:`D` its
    dilation by :data:`_EDGE_WIDTH_PX` (wider than the blur),

    .. math:: A_\mathrm{pv} = |I| + \sum_{D \setminus I} \frac{g - g_a}{g_s - g_a},

    where :math:`g_a` is the mean gray value of a ring of air outside :math:`D` and
    :math:`g_s` that of a ring of specimen (pores included) inside :math:`I`, both
    :data:`_EDGE_RING_PX` wide, so that cupping of the interior does not enter.
    """
    counts, starts, stops = plane_runs(plane, _coarse(plane), 1.0, threshold)
    body = _runs_to_mask(counts, starts, stops, plane.shape[1])
    if not body.any():
        return None
    inner = ndimage.binary_erosion(body, iterations=_EDGE_WIDTH_PX)
    outer = ndimage.binary_dilation(body, iterations=_EDGE_WIDTH_PX)
    core = ndimage.binary_erosion(inner, iterations=_EDGE_RING_PX)
    far = ndimage.binary_dilation(outer, iterations=_EDGE_RING_PX)
    if not (inner & ~core).any() or not (far & ~outer).any():
        return None
    g_s = float(plane[inner & ~core].mean(dtype=np.float64))
    g_a = float(plane[far & ~outer].mean(dtype=np.float64))
    if not g_s > g_a:
        return None
    band = plane[outer & ~inner].astype(np.float64)
    return float(inner.sum() + ((band - g_a) / (g_s - g_a)).sum()), g_a, g_s


def _mask_area(plane: np.ndarray, coarse, level: float) -> int:
    """Pixels of a slice's mask at ``level`` (``coarse``: its block-mean grid or ``None``)."""
    _, starts, stops = plane_runs(plane, coarse, 1.0, level)
    return int((stops.astype(np.int64) - starts).sum())


def _coarse(plane: np.ndarray):
    """Block-mean grid of a slice on the 8-bit scale (``None`` when masked at full size)."""
    b = coarse_factor(plane.shape)
    return None if b == 1 else _block_mean(plane, b)


def _scale(plane) -> float:
    """Factor to the 8-bit scale: 1/256 for 16-bit data (as :func:`to_gray8`)."""
    return 1.0 / 256.0 if np.asarray(plane).dtype == np.uint16 else 1.0


@numba.njit(cache=True, parallel=True)
def _box3_every_other(plane, scale):
    """3 × 3 box mean (edge-replicated) at every other row and column, times ``scale``.

    Equals ``ndimage.uniform_filter(to_gray8(plane), 3)[::2, ::2]`` up to float rounding
    (at the edge ``mode="reflect"`` repeats the edge pixel, as here) without filtering
    the three quarters of the slice that are thrown away.
    """
    ny, nx = plane.shape
    out = np.empty(((ny + 1) // 2, (nx + 1) // 2), dtype=np.float32)
    for i in numba.prange(out.shape[0]):
        y = 2 * i
        for j in range(out.shape[1]):
            x = 2 * j
            total = 0.0
            for dy in range(-1, 2):
                yy = min(max(y + dy, 0), ny - 1)
                for dx in range(-1, 2):
                    total += plane[yy, min(max(x + dx, 0), nx - 1)]
            out[i, j] = total * scale / 9.0
    return out


def coarse_factor(shape_yx: tuple[int, int]) -> int:
    """Block size of the coarse grid on which a slice's mask is first built."""
    return max(1, min(shape_yx) // _COARSE_TARGET)


def _closing(b: int, closing_vox: int | None) -> int:
    """Closing radius in grid pixels: given, or about 16 full-resolution pixels (2 if b = 1)."""
    if closing_vox is not None:
        return closing_vox
    return 2 if b == 1 else max(1, round(_CLOSING_PX / b))


def slice_mask(
    plane: np.ndarray, threshold: float, *, closing_vox: int | None = None
) -> np.ndarray:
    """Specimen cross-section of one slice: the envelope, pores open to the surface included.

    Parameters
    ----------
    plane : (Y, X) float ndarray
        Slice on the 8-bit scale.
    threshold : float
        Air/material threshold (:func:`air_threshold`).
    closing_vox : int, optional
        Closing radius of the level mask (:func:`level_mask`).

    Returns
    -------
    (Y, X) bool ndarray
        :func:`envelope_runs` of the level mask (the same mask as the survey's).
    """
    plane = np.ascontiguousarray(plane, dtype=np.float32)
    level = level_mask(plane, threshold, closing_vox=closing_vox)
    counts, starts, stops = envelope_runs(plane, 1.0, *mask_runs(level))
    return _runs_to_mask(counts, starts, stops, plane.shape[1])


def level_mask(
    plane: np.ndarray, threshold: float, *, closing_vox: int | None = None
) -> np.ndarray:
    """Specimen cross-section of one slice at one gray level, internal pores included.

    Parameters
    ----------
    plane : (Y, X) float ndarray
        Slice on the 8-bit scale.
    threshold : float
        Air/material threshold (:func:`air_threshold`).
    closing_vox : int, optional
        Radius of the morphological closing that bridges surface pores and gaps, in
        pixels of the grid the mask is built on (default: about 16 full-resolution
        pixels on a coarse grid, 2 at full resolution).

    Returns
    -------
    (Y, X) bool ndarray

    Notes
    -----
    Like CT-Analyser's shrink-wrap the boundary follows the specimen outline while
    closed pores inside are part of the VOI (pores open to the surface are not; the
    envelope, :func:`envelope_runs`, adds them): material (box-filtered gray > threshold) → the
    largest connected component → closing → hole filling. Large slices are processed on
    a block-mean grid of about 200² and only the boundary band is refined at full
    resolution, which keeps the mask at a few ms per slice.
    """
    b = coarse_factor(plane.shape)
    ny, nx = plane.shape
    if b == 1:
        coarse = ndimage.uniform_filter(plane.astype(np.float32), size=3)
    else:
        coarse = _block_mean(plane, b)
    body = coarse_body(coarse, threshold, _closing(b, closing_vox))
    if b == 1:
        return body
    inner = ndimage.binary_erosion(body)
    outer = ndimage.binary_dilation(body)
    counts, starts, stops = band_runs(np.ascontiguousarray(plane), 1.0, inner, outer, b, threshold)
    return _runs_to_mask(counts, starts, stops, nx)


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


@numba.njit(cache=True)
def _runs_to_mask(counts, starts, stops, nx):
    """Boolean slice mask from its row runs."""
    out = np.zeros((counts.size, nx), dtype=np.bool_)
    i = 0
    for y in range(counts.size):
        for _ in range(counts[y]):
            out[y, starts[i] : stops[i]] = True
            i += 1
    return out


# ------------------------------------------------------------------ streamed survey
@numba.njit(cache=True, parallel=True, fastmath=True)
def survey_planes(raw, scale, b, rho, n_rho, want_rings):
    """Block means (coarse grid) and ring-profile sums of every slice of a slab.

    One read of the raw slab (uint8 or uint16, ``scale`` to the 8-bit scale) gives the
    ``b × b`` block means the mask starts from and the sums of gray values per rotation
    radius bin (``ring_profile_sums``), so the survey touches every voxel once.
    """
    n, ny, nx = raw.shape
    cy, cx = ny // b, nx // b
    coarse = np.zeros((n, cy, cx), dtype=np.float32)
    sums = np.zeros((n, n_rho))
    inv = np.float32(scale / (b * b))
    for k in numba.prange(n):
        rows = np.zeros(nx, dtype=np.float32)
        for i in range(cy):
            rows[:] = 0.0
            for y in range(i * b, (i + 1) * b):
                for x in range(nx):
                    rows[x] += np.float32(raw[k, y, x])
            for j in range(cx):
                total = np.float32(0.0)
                for x in range(j * b, (j + 1) * b):
                    total += rows[x]
                coarse[k, i, j] = total * inv
        if want_rings:
            for y in range(ny):
                for x in range(nx):
                    sums[k, rho[y, x]] += raw[k, y, x]
            for m in range(n_rho):
                sums[k, m] *= scale
    return coarse, sums


@numba.njit(cache=True, nogil=True)
def _band_inside(plane, scale, inner, outer, b, threshold, y, x, ny, nx):
    i, j = y // b, x // b
    if inner[i, j]:
        return True
    if not outer[i, j]:
        return False
    total = 0.0
    count = 0
    for dy in range(-1, 2):
        for dx in range(-1, 2):
            yy, xx = y + dy, x + dx
            if 0 <= yy < ny and 0 <= xx < nx:
                total += plane[yy, xx] * scale
                count += 1
    return total > threshold * count


@numba.njit(cache=True, nogil=True)
def band_runs(plane, scale, inner, outer, b, threshold):
    """Row runs of the full-resolution mask: coarse interior plus the refined band.

    Equals :func:`_refine_band` (a pixel of a boundary cell is inside when the mean of its
    3 × 3 neighbourhood exceeds the threshold) but visits whole coarse cells and only
    tests the pixels of the band, and returns ``(counts per row, starts, stops)``.
    """
    ny = plane.shape[0]
    counts = np.zeros(ny, dtype=np.int64)
    capacity = 4 * ny
    while True:
        starts = np.empty(capacity, dtype=np.int32)
        stops = np.empty(capacity, dtype=np.int32)
        n0 = 0
        for y in range(ny):
            room = capacity - n0
            got = _row_runs_capped(
                plane, scale, inner, outer, b, threshold, y, starts, stops, n0, room
            )
            if got < 0:
                break
            counts[y] = got
            n0 += got
        else:
            return counts, starts[:n0].copy(), stops[:n0].copy()
        capacity *= 4


@numba.njit(cache=True, nogil=True)
def _row_runs_capped(plane, scale, inner, outer, b, threshold, y, starts, stops, n0, room):
    """Runs of row ``y`` written from ``n0``; −1 if more than ``room`` runs."""
    ny, nx = plane.shape
    cy, cx = inner.shape
    i = y // b
    if i >= cy:
        return 0
    n = 0
    run_start = -1
    limit = threshold / scale * 9.0
    for j in range(cx):
        x0 = j * b
        if inner[i, j]:
            if run_start < 0:
                run_start = x0
            continue
        if not outer[i, j]:
            if run_start >= 0:
                if n >= room:
                    return -1
                starts[n0 + n], stops[n0 + n] = run_start, x0
                n += 1
                run_start = -1
            continue
        for x in range(x0, x0 + b):
            if 0 < y < ny - 1 and 0 < x < nx - 1:
                total = 0.0
                for dy in range(-1, 2):
                    for dx in range(-1, 2):
                        total += plane[y + dy, x + dx]
                inside = total > limit
            else:
                inside = _band_inside(plane, scale, inner, outer, b, threshold, y, x, ny, nx)
            if inside and run_start < 0:
                run_start = x
            elif not inside and run_start >= 0:
                if n >= room:
                    return -1
                starts[n0 + n], stops[n0 + n] = run_start, x
                n += 1
                run_start = -1
    if run_start >= 0:
        if n >= room:
            return -1
        starts[n0 + n], stops[n0 + n] = run_start, cx * b
        n += 1
    return n


@numba.njit(cache=True, nogil=True)
def mask_runs(mask):
    """Row runs ``(counts per row, starts, stops)`` of a 2D boolean mask."""
    ny, nx = mask.shape
    counts = np.zeros(ny, dtype=np.int64)
    for y in range(ny):
        previous = False
        for x in range(nx):
            if mask[y, x] and not previous:
                counts[y] += 1
            previous = mask[y, x]
    starts = np.empty(counts.sum(), dtype=np.int32)
    stops = np.empty(counts.sum(), dtype=np.int32)
    n = 0
    for y in range(ny):
        previous = False
        for x in range(nx):
            if mask[y, x] and not previous:
                starts[n] = x
            if previous and not mask[y, x]:
                stops[n] = x
                n += 1
            previous = mask[y, x]
        if previous:
            stops[n] = nx
            n += 1
    return counts, starts, stops


def coarse_body(coarse: np.ndarray, threshold: float, closing_vox: int) -> np.ndarray:
    """Specimen body on the grid ``coarse``: the steps of :func:`level_mask` before refining."""
    material = ndimage.binary_opening(coarse > threshold)
    labels, n = ndimage.label(material)
    if n == 0:
        return np.zeros(coarse.shape, dtype=bool)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    body = labels == int(np.argmax(sizes))
    if closing_vox > 0:
        pad = closing_vox + 1
        body = np.pad(body, pad)
        body = ndimage.binary_closing(body, ndimage.generate_binary_structure(2, 1), closing_vox)
        body = body[pad:-pad, pad:-pad]
    return ndimage.binary_fill_holes(body)


def plane_runs(plane_raw: np.ndarray, coarse: np.ndarray | None, scale: float, threshold: float):
    """Level mask of one raw slice as row runs (same mask as :func:`level_mask`).

    ``coarse`` is the block-mean grid from :func:`survey_planes` (``None`` for slices
    small enough to be masked at full resolution).
    """
    b = coarse_factor(plane_raw.shape)
    if b == 1:
        return mask_runs(level_mask(plane_raw.astype(np.float32) * np.float32(scale), threshold))
    body = coarse_body(coarse, threshold, _closing(b, None))
    inner = ndimage.binary_erosion(body)
    outer = ndimage.binary_dilation(body)
    return band_runs(np.ascontiguousarray(plane_raw), scale, inner, outer, b, threshold)


def specimen_runs(
    plane_raw: np.ndarray, coarse: np.ndarray | None, scale: float, threshold: float
):
    """Specimen mask of one raw slice as row runs: the envelope of its level mask.

    The survey's mask (:func:`slice_mask` of the slice on the 8-bit scale):
    :func:`envelope_runs` of :func:`plane_runs`.
    """
    plane = np.ascontiguousarray(plane_raw)
    return envelope_runs(plane, scale, *plane_runs(plane, coarse, scale, threshold))


def envelope_runs(plane: np.ndarray, scale: float, counts, starts, stops):
    r"""Envelope of a slice's specimen: the level mask with its open surface pores filled.

    Parameters
    ----------
    plane : (Y, X) ndarray
        The slice (uint8, uint16 or float), ``scale`` to the 8-bit scale.
    counts, starts, stops
        Row runs of its level mask (:func:`plane_runs`).

    Returns
    -------
    counts, starts, stops
        Row runs of the pixels whose centres lie inside the envelope :math:`R_E(\theta)`;
        the level mask's runs when it is smaller than a disc of
        :data:`_ENVELOPE_MIN_RADIUS_VOX`, or when the envelope needs more than 8 runs
        per row on average (far from star-shaped).

    Notes
    -----
    The bulk volume of a compact (the V of the mass balance, Ch. 4.5) includes the pores
    open to its surface, while a gray level, or a shrink-wrap at one, leaves them out:
    they are air-gray and touch the air. The envelope is found along rays from the
    centroid of the level mask, one per voxel of arc at its mean radius :math:`R_0`
    (the cross-section is taken to be star-shaped about it, as a cylinder's is):

    1. the ray's edge :math:`R_j` is the outermost maximum of the derivative
       :math:`-\partial_r (G_s * g)` of the bilinearly sampled gray profile within
       :data:`_ENVELOPE_HALF_WIDTH_VOX` of the level mask's edge, at least half the
       profile's largest; for a symmetric point-spread function it is the position of
       the air–material step whatever the material's gray value (a fixed level, such
       as the half maximum of the mean step, lies too deep where the surface is binder);
    2. :math:`R_E(\theta_j)` is the running robust centre of :math:`R_j` over an arc of
       :data:`_ENVELOPE_WINDOW_VOX` (:func:`_clipped_centre`: the mean of the rays within
       2.5 robust σ of the median): a ray that enters an open pore finds its edge at the
       pore's far wall, too deep, and such rays are a minority of any window longer than
       twice the pore's mouth, so the centre bridges the mouth;
    3. a pixel is inside when its distance from the centroid is below :math:`R_E`,
       linearly interpolated in :math:`\theta`, so the envelope's area is
       :math:`\tfrac12 \oint R_E^2\, d\theta` up to the pixel sampling.

    Pores inside the envelope are specimen (pore), not air. Measured against phantoms
    with open surface pores in ``docs/ct-accuracy.md``.
    """
    counts = np.ascontiguousarray(counts, dtype=np.int64)
    return _envelope_runs(
        np.ascontiguousarray(plane),
        float(scale),
        counts,
        np.ascontiguousarray(starts, dtype=np.int32),
        np.ascontiguousarray(stops, dtype=np.int32),
    )


@numba.njit(cache=True, nogil=True)
def _inside_runs(offsets, starts, stops, y, x):
    """Whether pixel (y, x) lies in a run of row y (binary search over the row's runs)."""
    a, b = offsets[y], offsets[y + 1]
    while a < b:
        m = (a + b) // 2
        if stops[m] <= x:
            a = m + 1
        else:
            b = m
    return a < offsets[y + 1] and starts[a] <= x


@numba.njit(cache=True, nogil=True)
def _bilinear(plane, y, x):
    ny, nx = plane.shape
    y = min(max(y, 0.0), ny - 1.0)
    x = min(max(x, 0.0), nx - 1.0)
    i = min(int(y), ny - 2)
    j = min(int(x), nx - 2)
    fy, fx = y - i, x - j
    return (1 - fy) * ((1 - fx) * plane[i, j] + fx * plane[i, j + 1]) + fy * (
        (1 - fx) * plane[i + 1, j] + fx * plane[i + 1, j + 1]
    )


@numba.njit(cache=True, nogil=True)
def _clipped_centre(ordered):
    """Mean of the values within 2.5 robust σ of the median, re-centred twice.

    ``ordered``: the window's values, sorted (odd size); the robust σ is 1.4826 times the median
    absolute deviation, read off ``ordered`` by merging the distances on either side of
    the median. A median alone moves towards one-sided outliers (the rays into open
    pores) by a fraction of the inliers' spread; the clipped mean of the symmetric
    inliers does not.
    """
    n = ordered.size
    m = n // 2
    centre = ordered[m]
    lo, hi = m - 1, m + 1
    distance = 0.0
    for _ in range(m):
        left = centre - ordered[lo] if lo >= 0 else np.inf
        right = ordered[hi] - centre if hi < n else np.inf
        if left <= right:
            distance = left
            lo -= 1
        else:
            distance = right
            hi += 1
    spread = 1.4826 * distance
    if spread <= 0:
        return centre
    for _ in range(2):
        # The inliers are a contiguous stretch of the sorted values.
        a = np.searchsorted(ordered, centre - 2.5 * spread, side="left")
        b = np.searchsorted(ordered, centre + 2.5 * spread, side="right")
        if b <= a:
            break
        centre = ordered[a:b].sum() / (b - a)
    return centre


@numba.njit(cache=True, nogil=True)
def _slide(ordered, old, new):
    """Replace ``old`` by ``new`` in the sorted array ``ordered``, keeping it sorted."""
    n = ordered.size
    i = np.searchsorted(ordered, old)
    while i < n - 1 and ordered[i] != old:
        i += 1
    while i > 0 and ordered[i - 1] > new:
        ordered[i] = ordered[i - 1]
        i -= 1
    while i < n - 1 and ordered[i + 1] < new:
        ordered[i] = ordered[i + 1]
        i += 1
    ordered[i] = new


@numba.njit(cache=True, nogil=True)
def _envelope_runs(plane, scale, counts, starts, stops):
    ny, nx = plane.shape
    offsets = np.zeros(ny + 1, dtype=np.int64)
    area = 0.0
    sy = 0.0
    sx = 0.0
    i = 0
    for y in range(ny):
        offsets[y + 1] = offsets[y] + counts[y]
        for _ in range(counts[y]):
            n = stops[i] - starts[i]
            area += n
            sy += y * n
            sx += 0.5 * (starts[i] + stops[i] - 1) * n
            i += 1
    r0 = math.sqrt(area / math.pi)
    if ny < 4 or nx < 4 or r0 < _ENVELOPE_MIN_RADIUS_VOX:
        return counts.copy(), starts.copy(), stops.copy()
    cy, cx = sy / area, sx / area
    n_theta = max(64, int(math.ceil(2.0 * math.pi * r0)))
    h = _ENVELOPE_STEP_VOX
    n_half = int(round(_ENVELOPE_HALF_WIDTH_VOX / h))
    n_s = 2 * n_half + 1
    s_d = _ENVELOPE_DERIVATIVE_SIGMA_VOX / h
    k_half = int(math.ceil(3.0 * s_d))
    kernel = np.empty(2 * k_half + 1)
    for k in range(-k_half, k_half + 1):
        kernel[k + k_half] = k * math.exp(-0.5 * (k / s_d) ** 2)
    r_edge = np.empty(n_theta)
    profile = np.empty(n_s + 2 * k_half)
    deriv = np.empty(n_s)
    r_far = math.hypot(ny, nx)
    for j in range(n_theta):
        theta = 2.0 * math.pi * j / n_theta
        uy, ux = math.sin(theta), math.cos(theta)
        # The level mask's outermost edge on the ray, marching from r0.
        r = r0
        inside = False
        yy, xx = int(round(cy + r * uy)), int(round(cx + r * ux))
        if 0 <= yy < ny and 0 <= xx < nx:
            inside = _inside_runs(offsets, starts, stops, yy, xx)
        if inside:
            last = r
            while r < r_far:
                r += 0.5
                yy, xx = int(round(cy + r * uy)), int(round(cx + r * ux))
                if not (0 <= yy < ny and 0 <= xx < nx):
                    break
                if _inside_runs(offsets, starts, stops, yy, xx):
                    last = r
                elif r - last > 3.0:
                    break
            rc = last
        else:
            while r > 0.0:
                r -= 0.5
                yy, xx = int(round(cy + r * uy)), int(round(cx + r * ux))
                if 0 <= yy < ny and 0 <= xx < nx and _inside_runs(offsets, starts, stops, yy, xx):
                    break
            rc = r
        # Gray profile about it and its smoothed outward derivative (negated).
        for m in range(n_s + 2 * k_half):
            rr = rc + (m - k_half - n_half) * h
            profile[m] = _bilinear(plane, cy + rr * uy, cx + rr * ux) * scale
        top = -1e300
        for m in range(n_s):
            acc = 0.0
            for k in range(2 * k_half + 1):
                acc += kernel[k] * profile[m + 2 * k_half - k]
            deriv[m] = acc  # ∝ −∂r(G * g): the kernel is −σ² G′
            top = max(top, deriv[m])
        # The outermost local maximum of at least half the largest.
        best = -1
        for m in range(n_s - 2, 0, -1):
            if deriv[m] >= 0.5 * top and deriv[m] >= deriv[m - 1] and deriv[m] > deriv[m + 1]:
                best = m
                break
        if best < 0 or top <= 0:
            r_edge[j] = rc
            continue
        a, b, c = deriv[best - 1], deriv[best], deriv[best + 1]
        curv = a - 2.0 * b + c
        off = 0.5 * (a - c) / curv if curv < 0 else 0.0
        r_edge[j] = rc + (best - n_half + off) * h
    # Running median over the arc window (circular).
    w = max(1, int(round(0.5 * _ENVELOPE_WINDOW_VOX * n_theta / (2.0 * math.pi * r0))))
    env = np.empty(n_theta)
    window = np.empty(2 * w + 1)
    for k in range(-w, w + 1):
        window[k + w] = r_edge[k % n_theta]
    ordered = np.sort(window)
    for j in range(n_theta):
        if j > 0:
            _slide(ordered, window[(j - 1) % window.size], r_edge[(j + w) % n_theta])
            window[(j - 1) % window.size] = r_edge[(j + w) % n_theta]
        env[j] = _clipped_centre(ordered)
    r_lo = env.min() - 1.0
    r_hi = env.max() + 1.0
    # Rasterise: pixel centres with distance below the interpolated envelope.
    out_counts = np.zeros(ny, dtype=np.int64)
    cap = 8 * ny + 16  # a star-shaped envelope has one or two runs per row, rarely more
    out_starts = np.empty(cap, dtype=np.int32)
    out_stops = np.empty(cap, dtype=np.int32)
    n = 0
    for y in range(ny):
        dy = y - cy
        if abs(dy) >= r_hi:
            continue
        half = math.sqrt(r_hi * r_hi - dy * dy)
        x0 = max(int(math.floor(cx - half)), 0)
        x1 = min(int(math.ceil(cx + half)) + 1, nx)
        core = math.sqrt(r_lo * r_lo - dy * dy) if abs(dy) < r_lo and r_lo > 0 else -1.0
        # Pixels with |x − cx| < core are inside: jump over them.
        xc0 = max(int(math.floor(cx - core)) + 1, x0) if core > 0 else x1
        xc1 = min(int(math.ceil(cx + core)), x1) if core > 0 else x1
        run_start = -1
        x = x0
        while x < x1:
            dx = x - cx
            if xc0 <= x < xc1:
                ok = True
                if run_start >= 0:
                    x = xc1
                    continue
            else:
                dist = math.hypot(dy, dx)
                t = (math.atan2(dy, dx) % (2.0 * math.pi)) * n_theta / (2.0 * math.pi)
                j0 = int(t) % n_theta
                f = t - int(t)
                ok = dist < (1.0 - f) * env[j0] + f * env[(j0 + 1) % n_theta]
            if ok and run_start < 0:
                run_start = x
            elif not ok and run_start >= 0:
                if n >= cap:
                    return counts.copy(), starts.copy(), stops.copy()
                out_starts[n], out_stops[n] = run_start, x
                out_counts[y] += 1
                n += 1
                run_start = -1
            x += 1
        if run_start >= 0:
            if n >= cap:
                return counts.copy(), starts.copy(), stops.copy()
            out_starts[n], out_stops[n] = run_start, x1
            out_counts[y] += 1
            n += 1
    return out_counts, out_starts[:n].copy(), out_stops[:n].copy()


class MaskRuns:
    """Specimen masks of a whole stack as row runs (compressed sparse rows).

    Row ``y`` of slice ``z`` is inside on ``starts[i] <= x < stops[i]`` for
    ``offsets[z·Y + y] <= i < offsets[z·Y + y + 1]``: about 20 bytes per row, so the
    mask of a 6 Gvox scan takes tens of MB and is computed once.
    """

    def __init__(self, shape, row_counts, starts, stops):
        self.shape = tuple(int(s) for s in shape)
        self.offsets = np.zeros(row_counts.size + 1, dtype=np.int64)
        np.cumsum(row_counts, out=self.offsets[1:])
        self.starts = np.ascontiguousarray(starts, dtype=np.int32)
        self.stops = np.ascontiguousarray(stops, dtype=np.int32)

    def rows(self, z0: int, z1: int):
        """``(offsets, starts, stops)`` of slices z0 … z1 − 1, offsets starting at 0."""
        ny = self.shape[1]
        off = self.offsets[z0 * ny : z1 * ny + 1]
        a, c = off[0], off[-1]
        return off - a, self.starts[a:c], self.stops[a:c]

    def slice(self, z: int) -> np.ndarray:
        """Boolean mask of slice ``z``."""
        off, starts, stops = self.rows(z, z + 1)
        return _runs_to_mask(np.diff(off), starts, stops, self.shape[2])
