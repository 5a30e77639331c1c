r"""FIRE predictor of a plastic load step in a die: the branch forces of the contact histories.

Within a load step every contact keeps the history it had at the start of the step
(:class:`._history.ContactHistories`), so its force is a function of its own approach: the
elastic (Mesarovic-Johnson) branch below its largest approach :math:`\gamma_\mathrm{max}`, the
loading law above (continuous at :math:`\gamma_\mathrm{max}`; see
:class:`contact.PlasticContactLaw`).  That force field is conservative and monotone in each
approach, so a step is the minimisation of a convex-per-contact energy, and FIRE (Bitzek et
al. 2006, as in :mod:`._fire`) finds its rearrangements far more cheaply than Newton
iterations.  The Newton iterations of :mod:`._plastic` then polish the state with the exact law
and the branches FIRE settled on.

The loading law of the equal pair of radius *R* is scale-free, :math:`P = R^2 P_1(\gamma/R)`
(:class:`contact.PlasticContactLaw`), so it is tabulated once for *R* = 1 on a uniform grid in
:math:`s = (\gamma/R)^{1/2}` with its force and slope, and interpolated by cubic Hermite
polynomials (:func:`loading_table`).  The table is for the predictor only: the Newton
iterations use the law itself.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from contact import PlasticContactLaw

from ._contacts import candidate_pairs, contact_key
from ._fire import (
    _NO_FUSION,
    _PAIR_BLOCKS,
    STEP_CAP,
    _drift,
    _kick,
    _largest_move,
    _norms,
    fire_mixing,
)

__all__: list[str] = []

TABLE_NODES = 4097
"""Nodes of the table of the unit loading law in :math:`s = (\\gamma/R)^{1/2}` on [0, √2]."""

SERIAL_BELOW = 2000
"""Packings of fewer particles relax on one thread: the barriers of the five parallel loops
of a FIRE step cost more than they save there (and far more on a loaded machine)."""

#: history columns of a contact for the kernels: factor, pair radius, gamma_max, P_max, h_e
_COLUMNS = 5


def loading_table(law: PlasticContactLaw) -> NDArray:
    r"""Force and slope of the unit loading law (``law`` set up for *R* = 1) on the grid in *s*.

    Returns a (:data:`TABLE_NODES`, 2) array of :math:`P_1` and :math:`\mathrm{d}P_1/
    \mathrm{d}s = 2s\,\mathrm{d}P_1/\mathrm{d}x` at :math:`s_k = k\sqrt2/(n-1)`.  Beyond the
    law's domain (``nan``) the last finite node is held.
    """
    s = np.linspace(0.0, np.sqrt(2.0), TABLE_NODES)
    P, k, _, _ = law.with_radius(1.0).loading_curve(s**2)
    table = np.column_stack([P, 2.0 * s * k])
    finite = np.isfinite(table).all(axis=1)
    last = int(np.flatnonzero(finite)[-1])
    table[last + 1 :] = table[last]
    table[last + 1 :, 1] = 0.0
    table[0] = 0.0
    return np.ascontiguousarray(table)


@numba.njit(cache=True)
def _unit_law(x, table):
    """:math:`P_1(x)` and :math:`\\mathrm{d}P_1/\\mathrm{d}x` by cubic Hermite in s = √x."""
    if x <= 0.0:
        return 0.0, 0.0
    n = table.shape[0]
    h = np.sqrt(2.0) / (n - 1)
    s = np.sqrt(x)
    t = s / h
    k = min(int(t), n - 2)
    u = t - k
    p0, p1 = table[k, 0], table[k + 1, 0]
    d0, d1 = table[k, 1] * h, table[k + 1, 1] * h
    u2, u3 = u * u, u * u * u
    P = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * d0 + (-2 * u3 + 3 * u2) * p1
    P += (u3 - u2) * d1
    dP_du = (6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * d0 + (-6 * u2 + 6 * u) * p1
    dP_du += (3 * u2 - 2 * u) * d1
    return P, dP_du / h / (2.0 * s)


@numba.njit(cache=True)
def _branch_force(xi, f, R, g_max, P_max, h_e, table):
    """Force (N), stiffness dP/dξ (N/mm) and loaded approach (mm: beyond the residual
    approach, in the contact's variables) of a contact at approach ``xi`` (its own
    variables) with the history columns (:data:`_COLUMNS`) factor ``f``, pair radius ``R``,
    ``g_max``, ``P_max`` and ``h_e``."""
    g = f * xi
    if g <= 0.0:
        return 0.0, 0.0, 0.0
    if g_max > 0.0 and g < g_max:
        y = (g - g_max + h_e) / h_e
        if y <= 0.0:
            return 0.0, 0.0, 0.0
        root = np.sqrt(y)
        return P_max * y * root, f * 1.5 * P_max * root / h_e, y * h_e / f
    P1, k1 = _unit_law(g / R, table)
    return R * R * P1, f * R * k1, (g - g_max + h_e) / f


@numba.njit(cache=True)
def _pair_block(x, i, j, hp, table, lo, hi, L, K, stats):
    """Branch forces of candidate pairs ``lo`` … ``hi − 1`` into ``L`` and their stiffness
    into ``K`` (both zeroed first); total force, count and largest loaded approach into
    ``stats``."""
    L[:] = 0.0
    K[:] = 0.0
    total, count, worst = 0.0, 0.0, 0.0
    for m in range(lo, hi):
        a, b = i[m], j[m]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        reach = hp[m, 0]
        d2s = d0 * d0 + d1 * d1 + d2 * d2
        # apart (or coincident): no force on any branch
        if d2s >= reach * reach or d2s == 0.0:
            continue
        dist = np.sqrt(d2s)
        P, k, e = _branch_force(
            reach - dist, hp[m, 1], hp[m, 2], hp[m, 3], hp[m, 4], hp[m, 5], table
        )
        if P <= 0.0:
            continue
        worst = max(worst, e)
        total += P
        count += 1.0
        s = P / dist
        L[a, 0] -= s * d0
        L[a, 1] -= s * d1
        L[a, 2] -= s * d2
        L[b, 0] += s * d0
        L[b, 1] += s * d1
        L[b, 2] += s * d2
        K[a] += k + s
        K[b] += k + s
    stats[0], stats[1], stats[2] = total, count, worst


@numba.njit(cache=True)
def _particle_block(x, height, die_radius, hw, table, lo, hi, L, K, F, k_sum, stats):
    """Sum the pair blocks of particles ``lo`` … ``hi − 1`` in block order and add their wall
    forces (bottom punch at z = 0, top punch at ``height``, die: :func:`._die.die_walls`)."""
    total, count, worst = 0.0, 0.0, 0.0
    for a in range(lo, hi):
        f0, f1, f2, ks = 0.0, 0.0, 0.0, 0.0
        for t in range(L.shape[0]):
            f0 += L[t, a, 0]
            f1 += L[t, a, 1]
            f2 += L[t, a, 2]
            ks += K[t, a]
        r = np.hypot(x[a, 0], x[a, 1])
        R_a = hw[a, 0, 0]
        for w in range(3):
            if w == 0:
                gap = R_a - x[a, 2]
            elif w == 1:
                gap = x[a, 2] + R_a - height
            else:
                gap = R_a + r - die_radius
            if gap <= 0.0:
                continue
            P, k, e = _branch_force(
                gap, hw[a, w, 1], hw[a, w, 2], hw[a, w, 3], hw[a, w, 4], hw[a, w, 5], table
            )
            if P <= 0.0:
                continue
            worst = max(worst, e)
            total += P
            count += 1.0
            ks += k
            if w == 0:
                f2 += P
            elif w == 1:
                f2 -= P
            elif r > 0.0:
                f0 -= P * x[a, 0] / r
                f1 -= P * x[a, 1] / r
        F[a, 0], F[a, 1], F[a, 2] = f0, f1, f2
        k_sum[a] = ks
    stats[0], stats[1], stats[2] = total, count, worst


@numba.njit(cache=True)
def _block_totals(stats, sums):
    """Mean force, count and largest loaded approach of the force blocks; largest |F| and the
    sums of F·v, v·v, F·F of the norm blocks (in block order)."""
    total, count, worst = 0.0, 0.0, 0.0
    for b in range(stats.shape[0]):
        total += stats[b, 0]
        count += stats[b, 1]
        worst = max(worst, stats[b, 2])
    f_max, power, vv, ff = 0.0, 0.0, 0.0, 0.0
    for b in range(sums.shape[0]):
        f_max = max(f_max, sums[b, 0])
        power += sums[b, 1]
        vv += sums[b, 2]
        ff += sums[b, 3]
    mean = total / count if count > 0.0 else 0.0
    return mean, count, worst, f_max, power, vv, ff


@numba.njit(cache=True, parallel=_NO_FUSION)
def fire_branch_relax(
    x,
    v,
    state,
    height,
    die_radius,
    i,
    j,
    hp,
    hw,
    table,
    rel_tol,
    zero,
    max_move,
    max_steps,
    patience,
    dt_scale,
):
    """FIRE on the branch forces in place, as :func:`._fire.fire_relax` (unit masses, the
    move of a step capped at :data:`._fire.STEP_CAP` of the smallest radius; forces summed in
    blocks of a fixed order, the same to the last bit whatever the number of threads).

    The largest time step is ``dt_scale`` / sqrt(λ), λ the Gershgorin bound of the largest
    eigenvalue of the Hessian (twice the largest stiffness sum of a particle), refreshed at
    every step.  The symplectic Euler steps of FIRE are stable below 2 / sqrt(λ_max), so any
    ``dt_scale`` < 2 is; :func:`._fire.fire_relax` keeps 1, half that limit.

    ``hp`` (M, 6) holds, per candidate pair, :math:`R_i + R_j` and the history columns
    (factor, pair radius, γ_max, P_max, h_e); ``hw`` (N, 3, 6) the particle's radius and the
    columns of its contacts with the bottom punch, the top punch and the die
    (:func:`relax_branches`).  Stops once the largest force component is below ``rel_tol``
    times the mean force of the loaded contacts, when no contact carries load or none is
    loaded beyond ``zero`` (mm, its approach past the residual one: the walls leave the
    packing unloaded), after ``max_steps``, once ``patience`` steps have not halved the best
    relative force residual (a creeping relaxation, e.g. of a just-jammed packing whose tiny
    forces Newton balances at once), or before a particle could move farther than
    ``max_move`` (the Verlet list would be stale).  ``state`` = (dt, α, steps since the last
    uphill step, dt bound, steps done, smallest radius, best relative residual, steps at it,
    unloaded flag) carries the minimisation across calls.

    Returns (steps, converged).
    """
    N = x.shape[0]
    M = i.shape[0]
    n = _PAIR_BLOCKS
    F = np.zeros((N, 3))
    k_sum = np.zeros(N)
    L = np.empty((n, N, 3))
    K = np.empty((n, N))
    stats = np.zeros((2 * n, 3))
    sums = np.zeros((n, 4))
    n = L.shape[0]
    x0 = x.copy()
    travel = 0.0
    cap = STEP_CAP * state[5]
    dt, alpha, n_pos, dt_max, done = state[0], state[1], int(state[2]), state[3], int(state[4])
    for step in range(max_steps):
        for b in numba.prange(n):
            _pair_block(x, i, j, hp, table, b * M // n, (b + 1) * M // n, L[b], K[b], stats[b])
        for b in numba.prange(n):
            _particle_block(
                x,
                height,
                die_radius,
                hw,
                table,
                b * N // n,
                (b + 1) * N // n,
                L,
                K,
                F,
                k_sum,
                stats[n + b],
            )
        # the bound of every step (the stiffness of a contact jumps where it passes its
        # largest approach), from the stiffness sums the force blocks have just made
        bound = 2.0 * np.max(k_sum)
        if bound > 0.0:
            dt_max = dt_scale / np.sqrt(bound)
            dt = min(dt, dt_max) if dt > 0.0 else dt_max
        for b in numba.prange(n):
            _norms(F, v, b * N // n, (b + 1) * N // n, sums[b])
        mean_f, count, worst, f_max, power, vv, ff = _block_totals(stats, sums)
        if count == 0.0 or f_max <= rel_tol * mean_f or worst < zero:
            state[0], state[1], state[2], state[3] = dt, alpha, n_pos, dt_max
            state[4] = done + step
            state[8] = 1.0 if count == 0.0 or worst < zero else 0.0
            return step, True
        if f_max < 0.5 * state[6] * mean_f:
            state[6], state[7] = f_max / mean_f, done + step
        elif done + step - state[7] >= patience:
            state[0], state[1], state[2], state[3] = dt, alpha, n_pos, dt_max
            state[4] = done + step
            return step, False
        keep, mix, dt, alpha, n_pos = fire_mixing(power, vv, ff, dt, alpha, n_pos, dt_max)
        for b in numba.prange(n):
            sums[b, 0] = _kick(F, v, keep, mix + dt, b * N // n, (b + 1) * N // n)
        fastest = np.sqrt(np.max(sums[:, 0]))
        scale = cap / (dt * fastest) if dt * fastest > cap else 1.0
        for b in numba.prange(n):
            _drift(x, v, scale, dt, b * N // n, (b + 1) * N // n)
        travel += scale * dt * fastest
        if travel > max_move - cap:
            travel = _largest_move(x, x0)
            if travel > max_move - cap:
                state[0], state[1], state[2], state[3] = dt, alpha, n_pos, dt_max
                state[4] = done + step + 1
                return step, False
    state[0], state[1], state[2], state[3], state[4] = dt, alpha, n_pos, dt_max, done + max_steps
    return max_steps, False


def relax_branches(
    x: NDArray,
    radius: NDArray,
    die_radius: float,
    height: float,
    histories,
    *,
    rel_tol: float,
    max_steps: int,
    zero: float = 0.0,
    patience: int = 50_000,
    dt_scale: float = 1.0,
) -> tuple[NDArray, int, bool, bool]:
    """Relax a plastic load step in a die by FIRE on the branch forces of ``histories``.

    Parameters
    ----------
    x : (N, 3) ndarray
        Start centres, mm (not modified).
    radius : (N,) ndarray
        Radii, mm.
    die_radius, height : float
        The walls of :func:`._die.die_walls`, mm.
    histories : ContactHistories
        The histories at the start of the step (contacts without one load along the law).
    rel_tol : float
        Largest force component relative to the mean contact force at which FIRE stops.
    max_steps : int
        FIRE steps in all.
    zero : float
        Also stop once no contact is loaded beyond this approach past its residual one, mm
        (the walls leave the packing without load; Newton finds the zero-force state).
    patience : int
        Also stop once this many FIRE steps have not halved the best relative residual.
    dt_scale : float
        Largest time step relative to 1 / sqrt of the Gershgorin bound (stable below 2).

    Returns
    -------
    x : (N, 3) ndarray
        Relaxed centres, mm.
    steps : int
    converged : bool
    unloaded : bool
        Whether it stopped because no contact is loaded (beyond ``zero``).
    """
    table = histories.fire_table
    skin = float(radius.min())
    x = np.array(x, dtype=float)
    v = np.zeros_like(x)
    state = np.array([0.0, 0.1, 0.0, 0.0, 0.0, skin, np.inf, 0.0, 0.0])
    walls = _wall_columns(radius, histories)
    done, converged = 0, False
    threads = numba.get_num_threads()
    numba.set_num_threads(1 if x.shape[0] < SERIAL_BELOW else threads)
    try:
        while done < max_steps:
            i, j = candidate_pairs(x, radius, skin)
            hp = _pair_columns(i, j, radius, histories)
            steps, converged = fire_branch_relax(
                x,
                v,
                state,
                height,
                die_radius,
                i,
                j,
                hp,
                walls,
                table,
                rel_tol,
                zero,
                0.5 * skin,
                max_steps - done,
                patience,
                dt_scale,
            )
            done += steps + 1
            if converged or done - state[7] >= patience:
                break
    finally:
        numba.set_num_threads(threads)
    return x, done, converged, converged and state[8] == 1.0


def _pair_columns(i, j, radius, histories) -> NDArray:
    """(M, 6): R_i + R_j, then the history columns of each candidate pair."""
    R_pair = 2.0 * radius[i] * radius[j] / (radius[i] + radius[j])
    hist = _history_columns(contact_key(i, j), histories)
    return np.ascontiguousarray(
        np.column_stack([radius[i] + radius[j], np.ones(i.size), R_pair, hist])
    )


def _wall_columns(radius, histories) -> NDArray:
    """(N, 3, 6): each particle's radius, then its history columns with the bottom punch, the
    top punch and the die (walls 0, 1, 2 of :func:`._die.die_walls`)."""
    N = radius.size
    k = np.arange(N)
    out = np.empty((N, 3, 6))
    for w in range(3):
        hist = _history_columns(contact_key(k, np.full(N, -1 - w)), histories)
        out[:, w] = np.column_stack([radius, np.full(N, 2.0), radius, hist])
    return out


def _history_columns(keys: NDArray, histories) -> NDArray:
    """(K, 3): γ_max, P_max and h_e (pair variables) of ``keys``; zeros without a history."""
    out = np.zeros((keys.size, 3))
    if histories.keys.size == 0:
        return out
    pos = np.clip(np.searchsorted(histories.keys, keys), 0, histories.keys.size - 1)
    found = histories.keys[pos] == keys
    h = histories.history
    p = pos[found]
    out[found, 0] = h.delta_max[p]
    out[found, 1] = h.force_max[p]
    out[found, 2] = histories.recovery[p]
    return out
