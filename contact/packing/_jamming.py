r"""Jammed random packings in a cylindrical die by soft-sphere compression (Ch. 1.2).

A particle-mechanics compaction needs a start whose contact network already carries load but
whose overlaps are tiny: the nonlocal law has no equilibrium once the contacts are deep
(the stiffening artifact of Ch. 2.5), and any overlap at the start is an uncontrolled preload.
The protocol is the soft-sphere jamming of O'Hern et al. (2003), in the die:

1. place the centres uniformly in the die at a loose density and remove the overlaps by
   minimising the harmonic overlap energy :math:`U = \tfrac12\sum \xi^2` (walls included);
2. lower (or raise) the top punch, mapping the centres affinely in *z*, and minimise *U* again,
   until the height :math:`H_J` at which the minimum of *U* turns positive is bracketed;
3. bisect the height until the largest overlap of the minimised state lies below
   ``overlap`` :math:`\times R_\mathrm{min}` while the state is still jammed.

Minimisation is L-BFGS with the analytic gradient over a Verlet list of candidate pairs (pairs
closer than a skin), rebuilt whenever a particle has moved half the skin.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.spatial import cKDTree

__all__ = ["jam", "overlap_energy", "relax"]

# overlaps (relative to the smallest radius) below this count as none: the state is unjammed
_ZERO_OVERLAP = 1.0e-7


def _candidates(x: NDArray, R: NDArray, skin: float) -> tuple[NDArray, NDArray]:
    pairs = cKDTree(x).query_pairs(2.0 * R.max() + skin, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(x[j] - x[i], axis=1)
    keep = d < R[i] + R[j] + skin
    return i[keep], j[keep]


def overlap_energy(
    flat: NDArray, R: NDArray, die_radius: float, height: float, i: NDArray, j: NDArray
) -> tuple[float, NDArray]:
    r"""Harmonic overlap energy of spheres in the die and its gradient.

    Parameters
    ----------
    flat : (3N,) ndarray
        Centres, mm, flattened.
    R : (N,) ndarray
        Radii, mm.
    die_radius, height : float
        Die radius and punch distance, mm (punches at z = 0 and z = ``height``).
    i, j : (P,) int ndarrays
        Candidate pairs.

    Returns
    -------
    U : float
        mm².
    grad : (3N,) ndarray
        mm.

    Notes
    -----
    .. math:: U = \tfrac12\sum_{ij}\xi_{ij}^2 + \tfrac12\sum_i\big(\xi_{i,\mathrm{die}}^2
              + \xi_{i,\mathrm{bottom}}^2 + \xi_{i,\mathrm{top}}^2\big),\qquad
              \xi = \max(0,\ \text{radii} - \text{distance})
    """
    x = flat.reshape(-1, 3)
    N = x.shape[0]
    d = x[j] - x[i]
    dist = np.linalg.norm(d, axis=1)
    xi = np.maximum(R[i] + R[j] - dist, 0.0)
    f = (xi / np.maximum(dist, 1e-300))[:, None] * d
    grad = np.empty((N, 3))
    for a in range(3):
        grad[:, a] = np.bincount(i, f[:, a], minlength=N) - np.bincount(j, f[:, a], minlength=N)
    r = np.hypot(x[:, 0], x[:, 1])
    xi_die = np.maximum(R + r - die_radius, 0.0)
    grad[:, :2] += (xi_die / np.maximum(r, 1e-300))[:, None] * x[:, :2]
    xi_bottom = np.maximum(R - x[:, 2], 0.0)
    xi_top = np.maximum(x[:, 2] + R - height, 0.0)
    grad[:, 2] += xi_top - xi_bottom
    U = 0.5 * (xi @ xi + xi_die @ xi_die + xi_bottom @ xi_bottom + xi_top @ xi_top)
    return float(U), grad.ravel()


def _max_overlap(x: NDArray, R: NDArray, die_radius: float, height: float) -> float:
    i, j = _candidates(x, R, 0.0)
    worst = np.max(R[i] + R[j] - np.linalg.norm(x[j] - x[i], axis=1), initial=0.0)
    r = np.hypot(x[:, 0], x[:, 1])
    walls = np.concatenate([R + r - die_radius, R - x[:, 2], x[:, 2] + R - height])
    return float(max(worst, walls.max(initial=0.0), 0.0))


def relax(
    x: NDArray, R: NDArray, die_radius: float, height: float, *, max_rounds: int = 20
) -> tuple[NDArray, float]:
    """Minimise the harmonic overlap energy from ``x``.

    Parameters
    ----------
    x : (N, 3) ndarray
        Start centres, mm.
    R : (N,) ndarray
        Radii, mm.
    die_radius, height : float
        mm.
    max_rounds : int
        Verlet-list rebuilds before giving up.

    Returns
    -------
    x : (N, 3) ndarray
        Minimised centres, mm.
    max_overlap : float
        Largest remaining overlap (pairs and walls), mm.
    """
    skin = 0.5 * float(R.min())
    x = np.array(x, dtype=float)
    scale = float(R.min())
    for _ in range(max_rounds):
        i, j = _candidates(x, R, skin)
        solution = minimize(
            overlap_energy,
            x.ravel(),
            args=(R, die_radius, height, i, j),
            jac=True,
            method="L-BFGS-B",
            options={
                "maxiter": 5000,
                "gtol": 1e-3 * _ZERO_OVERLAP * scale,
                "ftol": 1e-24,
                "maxcor": 20,
            },
        )
        moved = np.max(np.abs(solution.x.reshape(-1, 3) - x), initial=0.0)
        x = solution.x.reshape(-1, 3)
        if moved < 0.25 * skin:
            break
    return x, _max_overlap(x, R, die_radius, height)


def jam(
    x: NDArray,
    R: NDArray,
    die_radius: float,
    height: float,
    *,
    overlap: float = 1e-3,
    max_bisections: int = 40,
) -> tuple[NDArray, float]:
    r"""Lower or raise the top punch from ``height`` until the packing just jams.

    Parameters
    ----------
    x : (N, 3) ndarray
        Start centres, mm.
    R : (N,) ndarray
        Radii, mm.
    die_radius, height : float
        mm.
    overlap : float
        Largest overlap of the result relative to the smallest radius.
    max_bisections : int
        Bisections of the punch height.

    Returns
    -------
    x : (N, 3) ndarray
        Centres of the jammed packing, mm.
    height : float
        Punch distance, mm.

    Notes
    -----
    Jammed means that the minimised harmonic energy is positive: the largest overlap exceeds
    :math:`10^{-7} R_\mathrm{min}`.  The result is jammed with largest overlap at most
    ``overlap`` :math:`\times R_\mathrm{min}`; if ``max_bisections`` cannot reach it, the
    jammed state with the smallest overlap found is returned.
    """
    R_min = float(R.min())

    def state(x_start, h_start, h):
        y = x_start.copy()
        y[:, 2] *= h / h_start
        return relax(y, R, die_radius, h)

    x_cur, worst = relax(x, R, die_radius, height)
    h_cur = height
    factor = 0.98
    # bracket the jamming height: (free state, jammed state)
    if worst > _ZERO_OVERLAP * R_min:
        jammed = (x_cur, h_cur, worst)
        while True:
            h_new = h_cur / factor
            x_cur, worst = state(x_cur, h_cur, h_new)
            h_cur = h_new
            if worst <= _ZERO_OVERLAP * R_min:
                free = (x_cur, h_cur)
                break
            jammed = (x_cur, h_cur, worst)
    else:
        free = (x_cur, h_cur)
        while True:
            h_new = h_cur * factor
            x_cur, worst = state(x_cur, h_cur, h_new)
            h_cur = h_new
            if worst > _ZERO_OVERLAP * R_min:
                jammed = (x_cur, h_cur, worst)
                break
            free = (x_cur, h_cur)
    # bisect from the free side so that the search compresses, as a punch would
    for _ in range(max_bisections):
        if jammed[2] <= overlap * R_min:
            break
        h_mid = 0.5 * (free[1] + jammed[1])
        x_mid, worst = state(free[0], free[1], h_mid)
        if worst > _ZERO_OVERLAP * R_min:
            jammed = (x_mid, h_mid, worst)
        else:
            free = (x_mid, h_mid)
    return jammed[0], jammed[1]
