"""Compiled kernels shared by the micro-CT modules (numba; pure, no I/O).

The one home of the kernels that more than one module of :mod:`pipeline.ct` calls: the
separable Gaussian's inner loops (:mod:`pipeline.ct._preprocess` and the fused streaming
kernels of :mod:`pipeline.ct._stream`), the tessellation element map
(:mod:`pipeline.ct._tessellation`, counted in the labelling pass) and the tie hash of the
fraction-constrained thresholds (:mod:`pipeline.ct._thresholds`, resolved voxel by voxel in
the labelling pass). Kernels used by one module only stay in that module.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=True, inline="always")
def axpy(acc, src, w):
    """acc += w · src over two equal 1D views (integer or float src).

    Callers pass slices (``acc[a:b]``), never bounds: a loop ``range(a, b)`` over signed
    runtime bounds keeps numba's negative-index wraparound in the loop body, so LLVM
    leaves it scalar; over ``range(view.size)`` the index is provably non-negative and the
    loop vectorises.
    """
    for x in range(acc.size):
        acc[x] += w * np.float32(src[x])


@numba.njit(cache=True, parallel=True, fastmath=True)
def convolve_yx(src, w, dst):
    """Convolve every slice along y, then x (edge-replicated), rows in parallel."""
    nz, ny, nx = src.shape
    r = (w.size - 1) // 2
    tmp = np.empty((ny, nx), dtype=np.float32)
    for z in range(nz):
        for y in numba.prange(ny):
            acc = tmp[y]
            acc[:] = 0.0
            for k in range(-r, r + 1):
                axpy(acc, src[z, min(max(y + k, 0), ny - 1)], w[k + r])
        for y in numba.prange(ny):
            row = np.empty(nx + 2 * r, dtype=np.float32)
            row[r : r + nx] = tmp[y]
            row[:r] = tmp[y, 0]
            row[r + nx :] = tmp[y, nx - 1]
            out = dst[z, y]
            out[:] = 0.0
            for k in range(2 * r + 1):
                axpy(out, row[k : k + nx], w[k])


@numba.njit(cache=True, parallel=True)
def element_map(ny, nx, cy, cx, sy, sx, ring_width, n_rings, n_sectors):
    """Element index sector·n_rings + ring of every pixel of a slice (−1 beyond r_max)."""
    out = np.empty((ny, nx), dtype=np.int32)
    norm = 1.0 + sy * sy + sx * sx
    two_pi = 2.0 * np.pi
    for y in numba.prange(ny):
        dy = y - cy
        for x in range(nx):
            dx = x - cx
            # Perpendicular distance to the (tilted) axis line through (cy, cx) at this z.
            along = sy * dy + sx * dx
            r = np.sqrt(max(dy * dy + dx * dx - along * along / norm, 0.0))
            ring = int(r / ring_width)
            if ring >= n_rings:
                out[y, x] = -1
                continue
            theta = np.arctan2(dy, dx)
            if theta < 0.0:
                theta += two_pi
            sector = min(int(theta * n_sectors / two_pi), n_sectors - 1)
            out[y, x] = sector * n_rings + ring
    return out


# splitmix64 constants (Steele, Lea & Flood 2014): a bijective, well-mixing 64-bit hash.
_SM_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_SM_M1 = np.uint64(0xBF58476D1CE4E5B9)
_SM_M2 = np.uint64(0x94D049BB133111EB)


@numba.njit(cache=True, inline="always")
def splitmix(i: np.uint64, salt: np.uint64) -> float:
    """Tie hash in [0, 1) of voxel index ``i``: splitmix64 of ``i`` and ``salt``, 53 bits."""
    x = i + salt * _SM_GAMMA + _SM_GAMMA
    x = (x ^ (x >> np.uint64(30))) * _SM_M1
    x = (x ^ (x >> np.uint64(27))) * _SM_M2
    x = x ^ (x >> np.uint64(31))
    return float(x >> np.uint64(11)) * (1.0 / 9007199254740992.0)
