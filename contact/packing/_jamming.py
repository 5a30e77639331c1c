r"""Jammed random packings in a cylindrical die by soft-sphere compression (Ch. 1.2).

A particle-mechanics compaction starts from a random packing at the onset of rigidity: dense,
but without load, since any overlap at the start is an uncontrolled preload (and the nonlocal
law has no equilibrium once the contacts are deep, the stiffening artifact of Ch. 2.5).  The
protocol is the soft-sphere jamming of O'Hern et al. (2003), in the die:

1. place the centres uniformly in the die at a loose density and remove the overlaps by
   minimising the Hertz-like overlap energy :math:`U = \sum \tfrac25 f(\xi)\,\xi`,
   :math:`f = \sqrt{R^*/R_\mathrm{min}}\,(\xi/R_\mathrm{min})^{3/2} R_\mathrm{min}`
   (:math:`R^*` the effective radius; twice that at a wall, :math:`R^* = R`, as for the
   Hertz contact of a sphere with a rigid wall);
2. lower (or raise) the top punch, mapping the centres affinely in *z*, and minimise *U* again,
   until the height :math:`H_J` at which the minimum of *U* turns positive is bracketed;
3. bisect the height to a relative tolerance and return the free state (zero minimum of
   *U*) at the densest free height: the packing just below its jamming density.

For particles of one material *U* is the Hertz energy up to a constant factor, so the same
minimiser is the predictor of the Hertz load steps (:mod:`._solver`).  Minimisation is FIRE
(Bitzek et al. 2006) or L-BFGS (Nocedal & Wright 2006, Alg. 7.4, with a backtracking line
search), compiled with numba, over a Verlet list of candidate pairs (pairs closer than a
skin) rebuilt whenever a particle has moved half the skin.  L-BFGS needs about six times
fewer force evaluations than FIRE for a load step (21,017 FIRE steps against 2,432
evaluations at N = 1000; 113,865 against 19,063 at N = 10,000, 2.5 times faster there), but,
without inertia, it stops in other, higher-energy minima (+10 % elastic energy at N =
10,000).  FIRE stays the default: in the 10,000-sphere comparison with LAMMPS's damped
dynamics its punch pressure stayed within 4.1 % at the rate-independent densities, that of
L-BFGS within 5.3 % (the two compax curves differ by 1-2 %, about the scatter of a path).
Preconditioned L-BFGS (initial inverse Hessian one multigrid V-cycle of the normal contact
stiffness plus 0.1 of the mean contact stiffness, rebuilt every 20 iterations) needs fewer
iterations, and they grow more slowly with N: over the first three load steps of the die
compaction, 1,591 per step at N = 1000 and 4,429 at N = 10,000 (N^0.44), against 5,343 and
31,913 FIRE steps (N^0.78).  But an iteration costs as much as 23-45 FIRE steps (one
thread; the V-cycle alone 11-16), so at N = 10,000 it was 3.9-5 times slower, and it stops in
other minima (-38 % to +3.5 % energy, -25 % to +3.6 % punch force); with a shift of 1e-4 of
the mean stiffness it had not converged after 14,000 iterations.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from ._contacts import candidate_pairs

__all__ = ["jam", "relax"]

_REL_TOL = 1e-3
"""Force balance, relative to the mean contact force, of a jammed minimum of the jamming."""

_STEP_CAP = 0.05
"""Largest move of a particle in one FIRE step, relative to the smallest radius (deep random
overlaps at the start must not fling particles through a wall)."""


@numba.njit(cache=True)
def _hertz(xi, R_eff, R_min):
    """Normalised Hertz force and energy of overlap ``xi`` (see :func:`relax`)."""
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
    overlap into ``stats``.  ``ps[m]`` shifts the overlap of pair *m* (see :func:`relax`)."""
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
def _particle_block(x, R, die_radius, height, ws, lo, hi, local, F, stats):
    """Sum the pair blocks and add the wall forces of particles ``lo`` … ``hi − 1``.

    ``ws[k]`` shifts the overlaps of particle *k* with the die, the bottom and the top punch."""
    R_min = np.min(R)
    U, total, count, worst = 0.0, 0.0, 0.0, 0.0
    for k in range(lo, hi):
        f0, f1, f2 = 0.0, 0.0, 0.0
        for t in range(local.shape[0]):
            f0 += local[t, k, 0]
            f1 += local[t, k, 1]
            f2 += local[t, k, 2]
        # a rigid wall is twice as stiff as the contact of two equal spheres (E* of Eq. 2.27)
        r = np.hypot(x[k, 0], x[k, 1])
        xi = R[k] + r - die_radius + ws[k, 0]
        if xi > 0.0 and r > 0.0:
            f, u = _hertz(xi, R[k], R_min)
            U += 2.0 * u
            total += 2.0 * f
            count += 1.0
            worst = max(worst, xi)
            f0 -= 2.0 * f * x[k, 0] / r
            f1 -= 2.0 * f * x[k, 1] / r
        xi = R[k] - x[k, 2] + ws[k, 1]
        if xi > 0.0:
            f, u = _hertz(xi, R[k], R_min)
            U += 2.0 * u
            total += 2.0 * f
            count += 1.0
            worst = max(worst, xi)
            f2 += 2.0 * f
        xi = x[k, 2] + R[k] - height + ws[k, 2]
        if xi > 0.0:
            f, u = _hertz(xi, R[k], R_min)
            U += 2.0 * u
            total += 2.0 * f
            count += 1.0
            worst = max(worst, xi)
            f2 -= 2.0 * f
        F[k, 0], F[k, 1], F[k, 2] = f0, f1, f2
    stats[0], stats[1], stats[2], stats[3] = U, total, count, worst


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
    two loops are written out in :func:`_fire` and :func:`_lbfgs`: numba's cache cannot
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
def _fire(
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
    each call: the followed shifts of :mod:`._solver` call this every 5-20 steps, where a
    refresh at every call cost a third of the time of the steps at N = 10,000): stable for
    unit masses whatever the overlaps, and about ten times longer than a fixed step of 0.1
    for the overlaps of a compaction.  (Masses scaled by each particle's stiffness, a Jacobi
    preconditioning, took twice as many steps.  FIRE 2.0's initial delay and half step back
    after an uphill step (Guénolé et al. 2020) took 219,795 steps against 192,348 over five
    10,000-sphere load steps: 11,604 against 15,891 in one, 123,694 against 82,195 in another.)

    Stops at ``max|F| < f_tol``, at ``max|F| < rel_tol`` times the mean force of the closed
    contacts (a jammed minimum), once the largest overlap is below ``zero`` (an unjammed
    state, whose minimum is U = 0), after ``max_steps`` or before a particle could move
    farther than ``max_move`` from its start (the Verlet list would be stale): a step moves
    a particle by at most :data:`_STEP_CAP` of the smallest radius, and the sum of the
    largest moves of the steps bounds the distance moved, so the real largest move is
    computed only once that bound comes within a step of ``max_move``.  The velocities ``v``
    and ``state`` = (dt, α, steps since the last uphill step, the time-step bound, steps
    done) are updated in place, so that a minimisation continues across calls and rebuilds
    of the Verlet list instead of restarting from rest with a short step.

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
    cap = _STEP_CAP * R_min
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
        keep, mix = 0.0, 0.0
        if power > 0.0:
            keep = 1.0 - alpha
            mix = alpha * np.sqrt(vv / gg) if gg > 0.0 else 0.0
            n_pos += 1
            if n_pos > 5:
                dt = min(1.1 * dt, dt_max)
                alpha *= 0.99
        else:
            dt *= 0.5
            alpha = 0.1
            n_pos = 0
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
def _dot(a, b):
    """a·b over all components, in index order."""
    total = 0.0
    for m in range(a.shape[0]):
        for c in range(3):
            total += a[m, c] * b[m, c]
    return total


@numba.njit(cache=True)
def _axpy(y, a, x):
    """y <- y + a·x."""
    for m in range(y.shape[0]):
        for c in range(3):
            y[m, c] += a * x[m, c]


@numba.njit(cache=True)
def _direction(g, S, Y, rho, head, count, d, alpha):
    """L-BFGS two-loop recursion (Nocedal & Wright 2006, Alg. 7.4): ``d`` <- -H g."""
    m = S.shape[0]
    _steepest(d, g, -1.0)  # d <- g
    for t in range(count):
        k = (head - 1 - t) % m
        alpha[k] = rho[k] * _dot(S[k], d)
        _axpy(d, -alpha[k], Y[k])
    newest = (head - 1) % m
    gamma = _dot(S[newest], Y[newest]) / _dot(Y[newest], Y[newest])
    for t in range(count - 1, -1, -1):
        k = (head - 1 - t) % m
        beta = rho[k] * gamma * _dot(Y[k], d)
        _axpy(d, alpha[k] / gamma - beta / gamma, S[k])
    # d holds H g / gamma: scale and flip
    for q in range(d.shape[0]):
        for c in range(3):
            d[q, c] *= -gamma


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


@numba.njit(cache=True)
def _trial(x, xc, step, d):
    """x <- xc + step·d."""
    for m in range(x.shape[0]):
        for c in range(3):
            x[m, c] = xc[m, c] + step * d[m, c]


@numba.njit(cache=True)
def _store_pair(S, Y, k, x, xc, F, gc):
    """S[k] <- x - xc, Y[k] <- g - gc (g = -F); returns s·y."""
    sy = 0.0
    for m in range(x.shape[0]):
        for c in range(3):
            S[k, m, c] = x[m, c] - xc[m, c]
            Y[k, m, c] = -F[m, c] - gc[m, c]
            sy += S[k, m, c] * Y[k, m, c]
    return sy


@numba.njit(cache=True)
def _keep(x, xc, F, gc):
    """xc <- x, gc <- -F; returns max|F|."""
    f_max = 0.0
    for m in range(x.shape[0]):
        for c in range(3):
            xc[m, c] = x[m, c]
            gc[m, c] = -F[m, c]
            f_max = max(f_max, abs(F[m, c]))
    return f_max


@numba.njit(cache=True)
def _steepest(d, gc, scale):
    """d <- -scale·gc; returns gc·d."""
    slope = 0.0
    for m in range(d.shape[0]):
        for c in range(3):
            d[m, c] = -scale * gc[m, c]
            slope += gc[m, c] * d[m, c]
    return slope


@numba.njit(cache=True)
def _largest(F):
    """max|F|."""
    worst = 0.0
    for m in range(F.shape[0]):
        for c in range(3):
            worst = max(worst, abs(F[m, c]))
    return worst


@numba.njit(cache=True, parallel=_NO_FUSION)
def _lbfgs(
    x,
    S,
    Y,
    rho,
    memory,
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
    rel_tol,
    zero,
):
    """L-BFGS minimisation of *U* in place, with a backtracking (Armijo) line search.

    Each iteration takes the quasi-Newton direction of the last ``S.shape[0]`` steps
    (``S``, ``Y``: position and gradient differences, ``rho`` = 1/s·y, ``memory`` =
    (newest slot + 1, pairs stored); updated in place so that the minimisation continues
    across rebuilds of the Verlet list), shortened so that no particle moves more than
    0.1 R_min, and halves it until the energy decreases by 1e-4 of the predicted amount (or,
    once that decrease is at round-off, until the largest force decreases).  A pair with
    s·y <= 0 (negative curvature, a rearrangement) is not stored; a direction that is not
    downhill or a line search that fails resets the memory (steepest descent).

    Stops as :func:`_fire` does; returns (force evaluations, converged).
    """
    N = x.shape[0]
    R_min = np.min(R)
    F = np.zeros((N, 3))
    local = np.empty((_PAIR_BLOCKS, N, 3))
    M, n = i.shape[0], local.shape[0]
    stats = np.zeros((2 * n, 4))
    xc = x.copy()  # accepted iterate
    gc = np.zeros((N, 3))  # its gradient
    d = np.zeros((N, 3))
    a_work = np.zeros(S.shape[0])
    x0 = x.copy()
    zeros = np.zeros((N, 3))
    cap = 0.1 * R_min
    head, count = int(memory[0]), int(memory[1])
    U_c, fmax_c, mean_c, worst_c, slope, step_len, tries = 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0
    first = True
    for evaluation in range(max_steps):
        for b in numba.prange(n):
            _pair_block(x, R, i, j, ps, b * M // n, (b + 1) * M // n, local[b], stats[b])
        for b in numba.prange(n):
            _particle_block(
                x, R, die_radius, height, ws, b * N // n, (b + 1) * N // n, local, F, stats[n + b]
            )
        U, mean_f, worst = _summary(stats)
        if not first:
            f_max = _largest(F)
            small = U - U_c <= 1e-12 * abs(U_c)
            if U <= U_c + 1e-4 * step_len * slope or (small and f_max < fmax_c):
                # accepted: store the curvature pair s = x - xc, y = g - gc (g = -F)
                k = head % S.shape[0]
                sy = _store_pair(S, Y, k, x, xc, F, gc)
                if sy > 0.0:
                    rho[k] = 1.0 / sy
                    head = k + 1
                    count = min(count + 1, S.shape[0])
            else:
                tries += 1
                if tries <= 30:
                    step_len *= 0.5
                    _trial(x, xc, step_len, d)
                    continue
                # the line search failed: forget the curvature, restart downhill from xc
                count = 0
                _trial(x, xc, 0.0, d)
                _steepest(F, gc, 1.0)
                U, mean_f, worst = U_c, mean_c, worst_c
        first = False
        memory[0], memory[1] = head, count
        f_max = _keep(x, xc, F, gc)
        U_c, fmax_c, mean_c, worst_c = U, f_max, mean_f, worst
        if f_max < f_tol or worst < zero or f_max < rel_tol * mean_f:
            return evaluation, True
        if _largest_move(x, x0) > max_move - cap:
            return evaluation, False
        if count > 0:
            _direction(gc, S, Y, rho, head, count, d, a_work)
            slope = _dot(gc, d)
        if count == 0 or slope >= 0.0:
            count = 0
            slope = _steepest(d, gc, 0.1 * cap / f_max)
        longest = _largest_move(d, zeros)
        step_len = cap / longest if longest > cap else 1.0
        tries = 0
        _trial(x, xc, step_len, d)
    _trial(x, xc, 0.0, d)
    return max_steps, False


def _max_overlap(x: NDArray, R: NDArray, die_radius: float, height: float) -> float:
    i, j = candidate_pairs(x, R, 0.0)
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
    method: str = "fire",
    memory: int = 5,
    shift=None,
    follow: bool = False,
) -> tuple[NDArray, float]:
    """Minimise the overlap energy *U* from ``x`` (FIRE or L-BFGS over a Verlet list).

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
        FIRE steps (L-BFGS force evaluations) in all.
    rel_tol : float
        Also stop once the largest force component is below ``rel_tol`` times the mean force
        of the closed contacts (a jammed minimum, to be polished by the Newton solver).
    zero : float
        Also stop once the largest overlap is below this, mm (an unjammed state).
    method : {"fire", "lbfgs"}
        FIRE (:func:`_fire`) or L-BFGS (:func:`_lbfgs`).
    memory : int
        Curvature pairs kept by L-BFGS.
    shift : callable, optional
        ``shift(i, j) -> (ps, ws)``: overlaps added to those of the candidate pairs ``i``,
        ``j`` ((M,), mm) and of every particle with the die, the bottom and the top punch
        ((N, 3), mm), called at every rebuild of the Verlet list.  The nonlocal solver holds
        the nonlocal displacements (Eq. 2.17) fixed this way (:mod:`._solver`).
    follow : bool
        With ``shift``: call ``shift(x, i, j) -> (ps, ws, change, steps)`` with the current
        centres at the start and then after every ``steps`` steps it returned (without
        ``follow``: ``shift(i, j)`` at the rebuilds only), continuing the minimisation (FIRE
        velocities, L-BFGS pairs) across the update, so that the shifts follow the state
        (damped dynamics of the nonlocal law).  It stops once the forces of the shifts in use
        meet the tolerances and ``change``, the caller's measure of the change of the shifts,
        is at most ``rel_tol``, once the caller returns ``steps = 0``, or once the state is
        unjammed.

    Returns
    -------
    x : (N, 3) ndarray
        Minimised centres, mm.
    max_overlap : float
        Largest remaining overlap (pairs and walls), mm.
    """
    if method not in ("fire", "lbfgs"):
        raise ValueError(f"method: {method!r} is not 'fire' or 'lbfgs'")
    skin = float(R.min())
    x = np.array(x, dtype=float)
    v = np.zeros_like(x)
    state = np.array([0.02, 0.1, 0.0, 0.1, 0.0])
    S, Y = np.zeros((memory, *x.shape)), np.zeros((memory, *x.shape))
    rho, pairs = np.zeros(memory), np.zeros(2)
    done = 0
    # the state carried across rebuilds of the Verlet list, before the arguments both share
    carried = (S, Y, rho, pairs) if method == "lbfgs" else (v, state)
    minimise = _lbfgs if method == "lbfgs" else _fire
    change, chunk = 0.0, max_steps
    built, moved = None, 0.0
    while done < max_steps:
        # the Verlet list holds while no particle has moved by half the skin since it was
        # built: a call stops before a particle could move past that (``max_move``), and the
        # list is rebuilt once one is within two largest steps of it.  Followed shifts return
        # after a few steps, and a fixed quarter of the skin rebuilt the list (and the
        # shifts' contacts) about twice as often
        if built is not None:
            moved = float(np.sqrt(np.max(np.sum((x - built) ** 2, axis=1), initial=0.0)))
        if built is None or moved >= 0.5 * skin - 2.0 * _STEP_CAP * skin:
            i, j = candidate_pairs(x, R, skin)
            built, moved = x.copy(), 0.0
            if shift is None:
                ps, ws = np.zeros(i.shape[0]), np.zeros((x.shape[0], 3))
            elif not follow:
                ps, ws = shift(i, j)
        if follow and shift is not None:
            ps, ws, change, chunk = shift(x, i, j)
            if chunk <= 0:
                break
        ps, ws = np.ascontiguousarray(ps, dtype=float), np.ascontiguousarray(ws, dtype=float)
        chunk = chunk if shift is not None and follow else max_steps - done
        steps, converged = minimise(
            x,
            *carried,
            R,
            float(die_radius),
            float(height),
            i,
            j,
            ps,
            ws,
            f_tol,
            0.5 * skin - moved,
            min(chunk, max_steps - done),
            rel_tol,
            zero,
        )
        done += steps + 1
        if converged and (change <= rel_tol or _max_overlap(x, R, die_radius, height) < zero):
            break
    return x, _max_overlap(x, R, die_radius, height)


def jam(
    x: NDArray,
    R: NDArray,
    die_radius: float,
    height: float,
    *,
    overlap: float = 1e-4,
    height_tol: float = 2e-3,
    max_bisections: int = 40,
    max_steps: int = 20_000,
) -> tuple[NDArray, float]:
    r"""Lower or raise the top punch from ``height`` to just above the jamming height.

    Parameters
    ----------
    x : (N, 3) ndarray
        Start centres, mm.
    R : (N,) ndarray
        Radii, mm.
    die_radius, height : float
        mm.
    overlap : float
        A minimised state is free when its largest overlap is at most this, relative to the
        smallest radius; the result's overlaps are at most this.
    height_tol : float
        Bisection ends once the free and the jammed heights differ by at most this fraction.
    max_bisections : int
        Bisections of the punch height.
    max_steps : int
        FIRE steps per trial height.  Near the jamming height FIRE slows down critically
        (the relaxation time diverges); a state still relaxing after ``max_steps`` is
        classified by its current largest overlap, so that the cost is bounded by about
        (bracketing + bisection steps) x ``max_steps`` FIRE steps.

    Returns
    -------
    x : (N, 3) ndarray
        Centres of the free state at the densest free height, mm.
    height : float
        That punch distance, mm.

    Notes
    -----
    Each state is minimised until either its largest overlap falls below a tenth of
    ``overlap`` :math:`R_\mathrm{min}` (free: the minimum of *U* is zero) or its largest force
    component is below :data:`_REL_TOL` times the mean contact force (a jammed minimum; a
    relative criterion, because the contact forces of a just-jammed packing are themselves
    tiny).  The result is the *free* end of the final bracket, not the jammed one: a state
    classed jammed only because FIRE was still relaxing after ``max_steps`` carries no load
    once fully relaxed (at N = 10,000 the jammed end of the old bracket took the first
    equilibrium solve 54 s of FIRE to unload), whereas the free end is a zero-force state
    by construction, so a compaction starts from it without an uncontrolled preload.
    """
    R_min = float(R.min())
    zero = overlap * R_min
    # backstop only: the relative and the free criteria end the minimisations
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
    # bracket the jamming height: (free state, jammed height)
    if worst > zero:
        h_jammed = h_cur
        while True:
            h_new = h_cur / factor
            x_cur, worst = state(x_cur, h_cur, h_new)
            h_cur = h_new
            if worst <= zero:
                free = (x_cur, h_cur)
                break
            h_jammed = h_cur
    else:
        free = (x_cur, h_cur)
        while True:
            h_new = h_cur * factor
            x_cur, worst = state(x_cur, h_cur, h_new)
            h_cur = h_new
            if worst > zero:
                h_jammed = h_cur
                break
            free = (x_cur, h_cur)
    # bisect from the free side so that the search compresses, as a punch would
    for _ in range(max_bisections):
        if free[1] - h_jammed <= height_tol * h_jammed:
            break
        h_mid = 0.5 * (free[1] + h_jammed)
        x_mid, worst = state(free[0], free[1], h_mid)
        if worst > zero:
            h_jammed = h_mid
        else:
            free = (x_mid, h_mid)
    return free
