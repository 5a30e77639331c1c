r"""FIRE minimisation of the overlap energy of spheres in a die, compiled (Ch. 1.2).

The energy is the Hertz-like overlap energy of :mod:`._jamming`,

.. math:: U = \sum_c \tfrac25 f(\xi_c)\,\xi_c,\qquad
          f = \sqrt{R^*/R_\mathrm{min}}\,(\xi/R_\mathrm{min})^{3/2} R_\mathrm{min}

(:math:`R^*` the effective radius; twice that at a wall, as for the Hertz contact of a sphere
with a rigid wall, Eqs 1.1-1.2, 2.27), over a Verlet list of candidate pairs.  Overlaps may be
shifted per pair and per wall (the held or followed nonlocal displacements of
:mod:`._predictor`).  :func:`fire_relax` is FIRE (Bitzek et al. 2006) with a time step bounded by
the largest stiffness; the forces are summed in blocks of a fixed order, so that they are the
same to the last bit whatever the number of threads.
"""

from __future__ import annotations

import numba
import numpy as np

__all__: list[str] = []

STEP_CAP = 0.05
"""Largest move of a particle in one FIRE step, relative to the smallest radius (deep random
overlaps at the start must not fling particles through a wall)."""


@numba.njit(cache=True)
def _hertz(xi, R_eff, R_min):
    """Normalised Hertz force and energy of overlap ``xi`` (see :func:`._jamming.relax`)."""
    if xi <= 0.0:
        return 0.0, 0.0
    q = xi / R_min
    w = np.sqrt(R_eff / R_min)
    f = w * q * np.sqrt(q) * R_min
    return f, 0.4 * f * xi


_PAIR_BLOCKS = 4
"""Blocks of the pair list and of the particles in the parallel loops, summed in a fixed
order: the forces are the same to the last bit whatever the number of threads."""


_NO_FUSION = {"fusion": False}
"""Parallel loops in sequence must stay apart: numba would fuse loops over the same range,
although the second reads what every iteration of the first writes (through calls it cannot
see into)."""


@numba.njit(cache=True)
def _pair_block(x, R, i, j, ps, lo, hi, L, stats):
    """Forces of pairs ``lo`` … ``hi − 1`` into ``L`` (zeroed first); U, Σf, count, worst
    overlap into ``stats``.  ``ps[m]`` shifts the overlap of pair *m*
    (see :func:`._jamming.relax`)."""
    R_min = np.min(R)
    L[:] = 0.0
    U, total, count, worst = 0.0, 0.0, 0.0, 0.0
    for m in range(lo, hi):
        a, b = i[m], j[m]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        sum_r = R[a] + R[b]
        reach = sum_r + ps[m]
        d2s = d0 * d0 + d1 * d1 + d2 * d2
        if reach <= 0.0 or d2s >= reach * reach or d2s == 0.0:
            continue
        dist = np.sqrt(d2s)
        xi = reach - dist
        f, u = _hertz(xi, R[a] * R[b] / sum_r, R_min)
        U += u
        total += f
        count += 1.0
        worst = max(worst, xi)
        s = f / dist
        L[a, 0] -= s * d0
        L[a, 1] -= s * d1
        L[a, 2] -= s * d2
        L[b, 0] += s * d0
        L[b, 1] += s * d1
        L[b, 2] += s * d2
    stats[0], stats[1], stats[2], stats[3] = U, total, count, worst


@numba.njit(cache=True)
def _wall(xi, R_k, R_min, stats):
    """Force of the wall overlap ``xi`` > 0 of a particle of radius ``R_k``; its U, force,
    count and overlap added to ``stats``.  A rigid wall is twice as stiff as the contact of two
    equal spheres (E* of Eq. 2.27)."""
    f, u = _hertz(xi, R_k, R_min)
    stats[0] += 2.0 * u
    stats[1] += 2.0 * f
    stats[2] += 1.0
    stats[3] = max(stats[3], xi)
    return 2.0 * f


@numba.njit(cache=True)
def _particle_block(x, R, die_radius, height, ws, lo, hi, local, F, stats):
    """Sum the pair blocks and add the wall forces of particles ``lo`` … ``hi − 1``.

    ``ws[k]`` shifts the overlaps of particle *k* with the die, the bottom and the top punch."""
    R_min = np.min(R)
    stats[:] = 0.0
    for k in range(lo, hi):
        f0, f1, f2 = 0.0, 0.0, 0.0
        for t in range(local.shape[0]):
            f0 += local[t, k, 0]
            f1 += local[t, k, 1]
            f2 += local[t, k, 2]
        r = np.hypot(x[k, 0], x[k, 1])
        xi = R[k] + r - die_radius + ws[k, 0]
        if xi > 0.0 and r > 0.0:
            f = _wall(xi, R[k], R_min, stats)
            f0 -= f * x[k, 0] / r
            f1 -= f * x[k, 1] / r
        xi = R[k] - x[k, 2] + ws[k, 1]
        if xi > 0.0:
            f2 += _wall(xi, R[k], R_min, stats)
        xi = x[k, 2] + R[k] - height + ws[k, 2]
        if xi > 0.0:
            f2 -= _wall(xi, R[k], R_min, stats)
        F[k, 0], F[k, 1], F[k, 2] = f0, f1, f2


@numba.njit(cache=True)
def _summary(stats):
    """U, mean force of the closed contacts and largest overlap from the block statistics."""
    count = np.sum(stats[:, 2])
    mean = np.sum(stats[:, 1]) / count if count > 0.0 else 0.0
    return np.sum(stats[:, 0]), mean, np.max(stats[:, 3])


@numba.njit(cache=True, parallel=_NO_FUSION)
def _overlap_forces(x, R, die_radius, height, i, j, ps, ws, F, local):
    """Overlap forces into ``F`` (minus the gradient of *U*), in parallel.

    ``local`` is a (:data:`_PAIR_BLOCKS`, N, 3) scratch array: each block of the pair list
    accumulates there, then every particle adds its blocks and its wall forces.  (The same
    two loops are written out in :func:`fire_relax`: numba's cache cannot
    hold a parallel function called from another compiled function.)

    Returns
    -------
    U : float
    mean_force : float
        Mean force of the closed contacts (pairs and walls), normalised as *U*.
    worst : float
        Largest overlap, mm.
    """
    N, M, n = x.shape[0], i.shape[0], local.shape[0]
    stats = np.zeros((2 * n, 4))
    for b in numba.prange(n):
        _pair_block(x, R, i, j, ps, b * M // n, (b + 1) * M // n, local[b], stats[b])
    for b in numba.prange(n):
        _particle_block(
            x, R, die_radius, height, ws, b * N // n, (b + 1) * N // n, local, F, stats[n + b]
        )
    return _summary(stats)


def _forces(x, R, die_radius, height, i, j, F, ps=None, ws=None) -> float:
    """Overlap forces into ``F`` (minus the gradient of *U*); returns *U*."""
    local = np.empty((_PAIR_BLOCKS, x.shape[0], 3))
    ps = np.zeros(i.shape[0]) if ps is None else ps
    ws = np.zeros((x.shape[0], 3)) if ws is None else ws
    return _overlap_forces(x, R, die_radius, height, i, j, ps, ws, F, local)[0]


@numba.njit(cache=True)
def _stiffness(x, R, die_radius, height, i, j, ps, ws, k):
    r"""Summed normal stiffness of the closed contacts of every particle into ``k``.

    The normal stiffness of a contact is :math:`\mathrm{d}f/\mathrm{d}\xi =
    \tfrac32\sqrt{R^*/R_\mathrm{min}}\sqrt{\xi/R_\mathrm{min}}` (twice that at a wall),
    plus the geometric term :math:`f/d` of a pair to be safe.  A pair adds its stiffness to
    the diagonal blocks of both particles and to their off-diagonal block, so by Gershgorin
    the largest eigenvalue of the Hessian of *U* is at most twice the largest ``k``."""
    N = x.shape[0]
    R_min = np.min(R)
    for a in range(N):
        k[a] = 0.0
        r = np.hypot(x[a, 0], x[a, 1])
        for w, xi in enumerate((R[a] + r - die_radius, R[a] - x[a, 2], x[a, 2] + R[a] - height)):
            xi += ws[a, w]
            if xi > 0.0:
                k[a] += 3.0 * np.sqrt(R[a] / R_min) * np.sqrt(xi / R_min)
    for m in range(i.shape[0]):
        a, b = i[m], j[m]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        xi = R[a] + R[b] - dist + ps[m]
        if xi > 0.0:
            w = np.sqrt(R[a] * R[b] / (R[a] + R[b]) / R_min)
            q = xi / R_min
            s = 1.5 * w * np.sqrt(q) + w * q * np.sqrt(q) * R_min / dist
            k[a] += s
            k[b] += s


@numba.njit(cache=True)
def _norms(F, v, lo, hi, out):
    """max|F|, F·v, v·v and F·F over particles ``lo`` … ``hi − 1`` into ``out``."""
    f_max, power, vv, ff = 0.0, 0.0, 0.0, 0.0
    for a in range(lo, hi):
        for c in range(3):
            f = F[a, c]
            f_max = max(f_max, abs(f))
            power += f * v[a, c]
            vv += v[a, c] * v[a, c]
            ff += f * f
    out[0], out[1], out[2], out[3] = f_max, power, vv, ff


@numba.njit(cache=True)
def _totals(sums):
    """Largest max|F| and the sums of F·v, v·v, F·F over the blocks, in block order (a
    compiled function of its own: in the parallel caller numba would reduce in thread order)."""
    f_max, power, vv, ff = 0.0, 0.0, 0.0, 0.0
    for b in range(sums.shape[0]):
        f_max = max(f_max, sums[b, 0])
        power += sums[b, 1]
        vv += sums[b, 2]
        ff += sums[b, 3]
    return f_max, power, vv, ff


@numba.njit(cache=True)
def fire_mixing(power, vv, ff, dt, alpha, n_pos, dt_max):
    """FIRE's velocity mixing and time step after a step of power F·v (Bitzek et al. 2006):
    ``(keep, mix, dt, alpha, n_pos)``, with v <- keep·v + (mix + dt)·F next (keep = 0 after
    an uphill step)."""
    keep, mix = 0.0, 0.0
    if power > 0.0:
        keep = 1.0 - alpha
        mix = alpha * np.sqrt(vv / ff) if ff > 0.0 else 0.0
        n_pos += 1
        if n_pos > 5:
            dt = min(1.1 * dt, dt_max)
            alpha *= 0.99
    else:
        dt *= 0.5
        alpha = 0.1
        n_pos = 0
    return keep, mix, dt, alpha, n_pos


@numba.njit(cache=True)
def _kick(F, v, keep, gain, lo, hi):
    """v <- keep·v + gain·F for particles ``lo`` … ``hi − 1``; returns the largest |v|²."""
    fastest = 0.0
    for a in range(lo, hi):
        s2 = 0.0
        for c in range(3):
            v[a, c] = keep * v[a, c] + gain * F[a, c]
            s2 += v[a, c] * v[a, c]
        fastest = max(fastest, s2)
    return fastest


@numba.njit(cache=True)
def _drift(x, v, scale, dt, lo, hi):
    """v <- scale·v, x <- x + dt·v for particles ``lo`` … ``hi − 1``."""
    for a in range(lo, hi):
        for c in range(3):
            v[a, c] *= scale
            x[a, c] += dt * v[a, c]


@numba.njit(cache=True, parallel=_NO_FUSION)
def fire_relax(
    x,
    v,
    state,
    R,
    die_radius,
    height,
    i,
    j,
    ps,
    ws,
    f_tol,
    max_move,
    max_steps,
    rel_tol=0.0,
    zero=-1.0,
    dt_scale=1.0,
):
    """FIRE minimisation of *U* (Bitzek et al. 2006) in place.

    The largest time step is ``dt_scale / sqrt(λ)`` with λ the Gershgorin bound of the
    largest eigenvalue of the Hessian (twice the largest summed contact stiffness of a
    particle, :func:`_stiffness`, refreshed every 64 steps of the whole minimisation, not of
    each call: the followed shifts of :mod:`._predictor` call this every few steps, and a
    refresh per call would be costly): stable for unit masses whatever the overlaps, and far
    longer than a fixed step for the overlaps of a compaction.  (Jacobi-scaled masses and
    FIRE 2.0 took more steps: ``docs/packing-solver.md``.)

    Stops at ``max|F| < f_tol``, at ``max|F| < rel_tol`` times the mean force of the closed
    contacts (a jammed minimum), once the largest overlap is below ``zero`` (an unjammed
    state, whose minimum is U = 0), after ``max_steps`` or before a particle could move
    farther than ``max_move`` from its start (the Verlet list would be stale): a step moves
    a particle by at most :data:`STEP_CAP` of the smallest radius, and the sum of the
    largest moves of the steps bounds the distance moved, so the real largest move is
    computed only once that bound comes within a step of ``max_move``.  The velocities ``v``
    and ``state`` = (dt, α, steps since the last uphill step, the time-step bound, steps
    done) are updated in place, so that a minimisation continues across calls and rebuilds
    of the Verlet list rather than restarting from rest with a short step.

    Returns (steps, converged)."""
    N = x.shape[0]
    R_min = np.min(R)
    F = np.zeros((N, 3))
    local = np.empty((_PAIR_BLOCKS, N, 3))
    # the block count from the array, not the global: a global constant as the bound of
    # prange gave zero-trip loops (numba 0.68)
    M, n = i.shape[0], local.shape[0]
    stats = np.zeros((2 * n, 4))
    sums = np.zeros((n, 4))
    k = np.zeros(N)
    x0 = x.copy()
    travel = 0.0
    cap = STEP_CAP * R_min
    dt, alpha, n_pos, dt_max, done = state[0], state[1], int(state[2]), state[3], int(state[4])
    for step in range(max_steps):
        state[0], state[1], state[2], state[3], state[4] = dt, alpha, n_pos, dt_max, done + step
        if (done + step) % 64 == 0:
            _stiffness(x, R, die_radius, height, i, j, ps, ws, k)
            bound = 2.0 * np.max(k)
            if bound > 0.0:
                dt_max = dt_scale / np.sqrt(bound)
                dt = min(dt, dt_max)
        for b in numba.prange(n):
            _pair_block(x, R, i, j, ps, b * M // n, (b + 1) * M // n, local[b], stats[b])
        for b in numba.prange(n):
            _particle_block(
                x, R, die_radius, height, ws, b * N // n, (b + 1) * N // n, local, F, stats[n + b]
            )
        _, mean_f, worst = _summary(stats)
        for b in numba.prange(n):
            _norms(F, v, b * N // n, (b + 1) * N // n, sums[b])
        f_max, power, vv, gg = _totals(sums)
        if f_max < f_tol:
            return step, True
        if worst < zero or f_max < rel_tol * mean_f:
            return step, True
        keep, mix, dt, alpha, n_pos = fire_mixing(power, vv, gg, dt, alpha, n_pos, dt_max)
        # v <- keep v + mix F + dt F (keep = 0 after an uphill step), then cap the move of a
        # step: deep random overlaps at the start must not fling particles through a wall
        for b in numba.prange(n):
            sums[b, 0] = _kick(F, v, keep, mix + dt, b * N // n, (b + 1) * N // n)
        fastest = np.sqrt(np.max(sums[:, 0]))
        scale = cap / (dt * fastest) if dt * fastest > cap else 1.0
        for b in numba.prange(n):
            _drift(x, v, scale, dt, b * N // n, (b + 1) * N // n)
        # no particle has moved by more than ``travel`` (the sum of the largest moves of a
        # step); once that could pass max_move less a step, the real largest move decides
        travel += scale * dt * fastest
        if travel > max_move - cap:
            travel = _largest_move(x, x0)
            if travel > max_move - cap:
                state[0], state[1], state[2], state[3] = dt, alpha, n_pos, dt_max
                state[4] = done + step + 1
                return step, False
    state[0], state[1], state[2], state[3], state[4] = dt, alpha, n_pos, dt_max, done + max_steps
    return max_steps, False


@numba.njit(cache=True)
def _largest_move(d, origin):
    """Largest particle displacement |d_k - origin_k|."""
    worst = 0.0
    for m in range(d.shape[0]):
        s = 0.0
        for c in range(3):
            s += (d[m, c] - origin[m, c]) ** 2
        worst = max(worst, s)
    return np.sqrt(worst)
