r"""Jammed random packings in a cylindrical die by soft-sphere compression (Ch. 1.2).

A particle-mechanics compaction needs a start whose contact network already carries load but
whose overlaps are tiny: the nonlocal law has no equilibrium once the contacts are deep
(the stiffening artifact of Ch. 2.5), and any overlap at the start is an uncontrolled preload.
The protocol is the soft-sphere jamming of O'Hern et al. (2003), in the die:

1. place the centres uniformly in the die at a loose density and remove the overlaps by
   minimising the Hertz-like overlap energy :math:`U = \sum \tfrac25 f(\xi)\,\xi`,
   :math:`f = \sqrt{R^*/R_\mathrm{min}}\,(\xi/R_\mathrm{min})^{3/2} R_\mathrm{min}`
   (:math:`R^*` the effective radius; twice that at a wall, :math:`R^* = R`, as for the
   Hertz contact of a sphere with a rigid wall);
2. lower (or raise) the top punch, mapping the centres affinely in *z*, and minimise *U* again,
   until the height :math:`H_J` at which the minimum of *U* turns positive is bracketed;
3. bisect the height until the largest overlap of the minimised state lies below
   ``overlap`` :math:`\times R_\mathrm{min}` while the state is still jammed.

With the Hertz exponent and radius weighting the jammed state is, for particles of one
material, a Hertz equilibrium up to a global force scale, so the first Newton solve of the
packing only polishes it.  Minimisation is FIRE (Bitzek et al. 2006), compiled with numba,
over a Verlet list of candidate pairs (pairs closer than a skin) rebuilt whenever a particle
has moved half the skin.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["jam", "relax"]

_REL_TOL = 1e-3
"""Force balance, relative to the mean contact force, of a jammed minimum of the jamming."""


def _candidates(x: NDArray, R: NDArray, skin: float) -> tuple[NDArray, NDArray]:
    pairs = cKDTree(x).query_pairs(2.0 * R.max() + skin, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(x[j] - x[i], axis=1)
    keep = d < R[i] + R[j] + skin
    return i[keep], j[keep]


@numba.njit(cache=True)
def _hertz(xi, R_eff, R_min):
    """Normalised Hertz force and energy of overlap ``xi`` (see :func:`relax`)."""
    if xi <= 0.0:
        return 0.0, 0.0
    q = xi / R_min
    w = np.sqrt(R_eff / R_min)
    f = w * q * np.sqrt(q) * R_min
    return f, 0.4 * f * xi


@numba.njit(cache=True)
def _forces(x, R, die_radius, height, i, j, F):
    """Overlap forces into ``F`` (minus the gradient of *U*); returns *U*."""
    N = x.shape[0]
    R_min = np.min(R)
    U = 0.0
    for k in range(N):
        F[k, 0] = 0.0
        F[k, 1] = 0.0
        F[k, 2] = 0.0
        r = np.hypot(x[k, 0], x[k, 1])
        # a rigid wall is twice as stiff as the contact of two equal spheres (E* of Eq. 2.27)
        f, u = _hertz(R[k] + r - die_radius, R[k], R_min)
        if r > 0.0:
            U += 2.0 * u
            F[k, 0] -= 2.0 * f * x[k, 0] / r
            F[k, 1] -= 2.0 * f * x[k, 1] / r
        f, u = _hertz(R[k] - x[k, 2], R[k], R_min)
        U += 2.0 * u
        F[k, 2] += 2.0 * f
        f, u = _hertz(x[k, 2] + R[k] - height, R[k], R_min)
        U += 2.0 * u
        F[k, 2] -= 2.0 * f
    for m in range(i.shape[0]):
        a, b = i[m], j[m]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        f, u = _hertz(R[a] + R[b] - dist, R[a] * R[b] / (R[a] + R[b]), R_min)
        if f > 0.0 and dist > 0.0:
            U += u
            s = f / dist
            F[a, 0] -= s * d0
            F[a, 1] -= s * d1
            F[a, 2] -= s * d2
            F[b, 0] += s * d0
            F[b, 1] += s * d1
            F[b, 2] += s * d2
    return U


@numba.njit(cache=True)
def _closed(x, R, die_radius, height, i, j):
    """Mean force of the closed contacts (pairs and walls) and the largest overlap."""
    R_min = np.min(R)
    total, count, worst = 0.0, 0, 0.0
    for k in range(x.shape[0]):
        r = np.hypot(x[k, 0], x[k, 1])
        for xi in (R[k] + r - die_radius, R[k] - x[k, 2], x[k, 2] + R[k] - height):
            if xi > 0.0:
                total += 2.0 * _hertz(xi, R[k], R_min)[0]
                count += 1
                worst = max(worst, xi)
    for m in range(i.shape[0]):
        a, b = i[m], j[m]
        dist = np.sqrt(np.sum((x[b] - x[a]) ** 2))
        xi = R[a] + R[b] - dist
        if xi > 0.0:
            total += _hertz(xi, R[a] * R[b] / (R[a] + R[b]), R_min)[0]
            count += 1
            worst = max(worst, xi)
    return (total / count if count else 0.0), worst


@numba.njit(cache=True)
def _fire(x, R, die_radius, height, i, j, f_tol, max_move, max_steps, rel_tol=0.0, zero=-1.0):
    """FIRE minimisation of *U* (Bitzek et al. 2006) in place.

    Stops at ``max|F| < f_tol``, at ``max|F| < rel_tol`` times the mean force of the closed
    contacts (a jammed minimum), once the largest overlap is below ``zero`` (an unjammed
    state, whose minimum is U = 0), after ``max_steps`` or once a particle has moved
    ``max_move`` (Verlet list stale).

    Returns (steps, converged)."""
    N = x.shape[0]
    R_min = np.min(R)
    F = np.zeros((N, 3))
    v = np.zeros((N, 3))
    x0 = x.copy()
    dt, dt_max, alpha, n_pos = 0.02, 0.1, 0.1, 0
    for step in range(max_steps):
        _forces(x, R, die_radius, height, i, j, F)
        f_max = np.max(np.abs(F))
        if f_max < f_tol:
            return step, True
        if step % 16 == 0 and (rel_tol > 0.0 or zero > 0.0):
            mean, worst = _closed(x, R, die_radius, height, i, j)
            if worst < zero or f_max < rel_tol * mean:
                return step, True
        power = np.sum(F * v)
        if power > 0.0:
            vn = np.sqrt(np.sum(v * v))
            fn = np.sqrt(np.sum(F * F))
            v = (1.0 - alpha) * v + alpha * vn / fn * F
            n_pos += 1
            if n_pos > 5:
                dt = min(1.1 * dt, dt_max)
                alpha *= 0.99
        else:
            v[:] = 0.0
            dt *= 0.5
            alpha = 0.1
            n_pos = 0
        v += dt * F
        # cap the move of a step: deep random overlaps at the start must not fling particles
        # through a wall
        fastest = np.sqrt(np.max(np.sum(v * v, axis=1)))
        if dt * fastest > 0.05 * R_min:
            v *= 0.05 * R_min / (dt * fastest)
        x += dt * v
        if step % 64 == 0:
            moved = 0.0
            for k in range(N):
                d = np.sqrt(
                    (x[k, 0] - x0[k, 0]) ** 2
                    + (x[k, 1] - x0[k, 1]) ** 2
                    + (x[k, 2] - x0[k, 2]) ** 2
                )
                moved = max(moved, d)
            if moved > max_move:
                return step, False
    return max_steps, False


def _max_overlap(x: NDArray, R: NDArray, die_radius: float, height: float) -> float:
    i, j = _candidates(x, R, 0.0)
    worst = np.max(R[i] + R[j] - np.linalg.norm(x[j] - x[i], axis=1), initial=0.0)
    r = np.hypot(x[:, 0], x[:, 1])
    walls = np.concatenate([R + r - die_radius, R - x[:, 2], x[:, 2] + R - height])
    return float(max(worst, walls.max(initial=0.0), 0.0))


def relax(
    x: NDArray,
    R: NDArray,
    die_radius: float,
    height: float,
    *,
    f_tol: float,
    max_steps: int = 200_000,
    rel_tol: float = 0.0,
    zero: float = -1.0,
) -> tuple[NDArray, float]:
    """Minimise the overlap energy *U* from ``x`` (FIRE over a Verlet list).

    Parameters
    ----------
    x : (N, 3) ndarray
        Start centres, mm.
    R : (N,) ndarray
        Radii, mm.
    die_radius, height : float
        mm.
    f_tol : float
        Stop once the largest force component is below this (normalised force of *U*, mm).
    max_steps : int
        FIRE steps in all.
    rel_tol : float
        Also stop once the largest force component is below ``rel_tol`` times the mean force
        of the closed contacts (a jammed minimum, to be polished by the Newton solver).
    zero : float
        Also stop once the largest overlap is below this, mm (an unjammed state).

    Returns
    -------
    x : (N, 3) ndarray
        Minimised centres, mm.
    max_overlap : float
        Largest remaining overlap (pairs and walls), mm.
    """
    skin = 0.5 * float(R.min())
    x = np.array(x, dtype=float)
    done = 0
    while done < max_steps:
        i, j = _candidates(x, R, skin)
        steps, converged = _fire(
            x,
            R,
            float(die_radius),
            float(height),
            i,
            j,
            f_tol,
            0.5 * skin,
            max_steps - done,
            rel_tol,
            zero,
        )
        done += steps + 1
        if converged:
            break
    return x, _max_overlap(x, R, die_radius, height)


def jam(
    x: NDArray,
    R: NDArray,
    die_radius: float,
    height: float,
    *,
    overlap: float = 1e-2,
    max_bisections: int = 40,
    max_steps: int = 20_000,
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
    max_steps : int
        FIRE steps per trial height.  Near the jamming height FIRE slows down critically
        (the relaxation time diverges); a state still relaxing after ``max_steps`` is
        classified by its current largest overlap, which bounds the cost of generating a
        packing by about (bracketing + bisection steps) x ``max_steps`` FIRE steps.

    Returns
    -------
    x : (N, 3) ndarray
        Centres of the jammed packing, mm.
    height : float
        Punch distance, mm.

    Notes
    -----
    Each state is minimised until either its largest overlap falls below
    :math:`10^{-3}\,` ``overlap`` :math:`R_\mathrm{min}` (unjammed: the minimum of *U* is zero)
    or its largest force component is below :data:`_REL_TOL` times the mean contact force (a
    jammed minimum); a relative criterion, because the contact forces of a just-jammed packing
    are themselves tiny.  A state is jammed when its largest overlap exceeds
    :math:`10^{-2}\,` ``overlap`` :math:`R_\mathrm{min}`.  The result is jammed with largest
    overlap at most ``overlap`` :math:`\times R_\mathrm{min}`; if ``max_bisections`` cannot
    reach it, the jammed state with the smallest overlap found is returned.
    """
    R_min = float(R.min())
    zero = 1e-2 * overlap * R_min
    # backstop only: the relative and the unjammed criteria end the minimisations
    f_tol = 1e-3 * (0.1 * zero / R_min) ** 1.5 * R_min

    def state(x_start, h_start, h):
        y = x_start.copy()
        y[:, 2] *= h / h_start
        return relax(
            y,
            R,
            die_radius,
            h,
            f_tol=f_tol,
            rel_tol=_REL_TOL,
            zero=0.1 * zero,
            max_steps=max_steps,
        )

    x_cur, worst = relax(x, R, die_radius, height, f_tol=f_tol, rel_tol=_REL_TOL, zero=0.1 * zero)
    h_cur = height
    factor = 0.98
    # bracket the jamming height: (free state, jammed state)
    if worst > zero:
        jammed = (x_cur, h_cur, worst)
        while True:
            h_new = h_cur / factor
            x_cur, worst = state(x_cur, h_cur, h_new)
            h_cur = h_new
            if worst <= zero:
                free = (x_cur, h_cur)
                break
            jammed = (x_cur, h_cur, worst)
    else:
        free = (x_cur, h_cur)
        while True:
            h_new = h_cur * factor
            x_cur, worst = state(x_cur, h_cur, h_new)
            h_cur = h_new
            if worst > zero:
                jammed = (x_cur, h_cur, worst)
                break
            free = (x_cur, h_cur)
    # bisect from the free side so that the search compresses, as a punch would
    for _ in range(max_bisections):
        if jammed[2] <= overlap * R_min:
            break
        h_mid = 0.5 * (free[1] + jammed[1])
        x_mid, worst = state(free[0], free[1], h_mid)
        if worst > zero:
            jammed = (x_mid, h_mid, worst)
        else:
            free = (x_mid, h_mid)
    return jammed[0], jammed[1]
