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
from ._fire import STEP_CAP, _drift, _kick, _largest_move, _norms

__all__: list[str] = []

TABLE_NODES = 4097
"""Nodes of the table of the unit loading law in :math:`s = (\\gamma/R)^{1/2}` on [0, √2]."""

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
def _branch_force(xi, c, table):
    """Force (N) and stiffness dP/dξ (N/mm) of a contact at approach ``xi`` (its own
    variables) with history columns ``c`` (:data:`_COLUMNS`)."""
    f, R, g_max, P_max, h_e = c[0], c[1], c[2], c[3], c[4]
    g = f * xi
    if g <= 0.0:
        return 0.0, 0.0
    if g_max > 0.0 and g < g_max:
        y = (g - g_max + h_e) / h_e
        if y <= 0.0:
            return 0.0, 0.0
        root = np.sqrt(y)
        return P_max * y * root, f * 1.5 * P_max * root / h_e
    P1, k1 = _unit_law(g / R, table)
    return R * R * P1, f * R * k1


@numba.njit(cache=True)
def _forces(x, height, die_radius, i, j, hp, hw, table, F, k_sum):
    """Branch forces into ``F``, each particle's summed contact stiffness into ``k_sum``;
    returns (mean force of the loaded contacts, loaded contacts)."""
    N = x.shape[0]
    F[:] = 0.0
    k_sum[:] = 0.0
    total, count = 0.0, 0
    for m in range(i.shape[0]):
        a, b = i[m], j[m]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1]
        d2 = x[b, 2] - x[a, 2]
        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        P, k = _branch_force(hp[m, 0] - dist, hp[m, 1:], table)
        if P <= 0.0 or dist == 0.0:
            continue
        total += P
        count += 1
        s = P / dist
        F[a, 0] -= s * d0
        F[a, 1] -= s * d1
        F[a, 2] -= s * d2
        F[b, 0] += s * d0
        F[b, 1] += s * d1
        F[b, 2] += s * d2
        k_sum[a] += k + s
        k_sum[b] += k + s
    for a in range(N):
        r = np.hypot(x[a, 0], x[a, 1])
        # bottom punch (z = 0), top punch (z = height), die wall: the walls of die_walls
        R_a = hw[a, 0, 0]
        gaps = (R_a - x[a, 2], x[a, 2] + R_a - height, R_a + r - die_radius)
        for w in range(3):
            P, k = _branch_force(gaps[w], hw[a, w, 1:], table)
            if P <= 0.0:
                continue
            total += P
            count += 1
            k_sum[a] += k
            if w == 0:
                F[a, 2] += P
            elif w == 1:
                F[a, 2] -= P
            elif r > 0.0:
                F[a, 0] -= P * x[a, 0] / r
                F[a, 1] -= P * x[a, 1] / r
    return (total / count if count > 0 else 0.0), count


@numba.njit(cache=True)
def fire_branch_relax(
    x, v, state, height, die_radius, i, j, hp, hw, table, rel_tol, max_move, max_steps
):
    """FIRE on the branch forces in place, as :func:`._fire.fire_relax` (its time step from
    the Gershgorin bound of the stiffness, unit masses, the move of a step capped at
    :data:`._fire.STEP_CAP` of the smallest pair radius).

    ``hp`` (M, 6) holds, per candidate pair, :math:`R_i + R_j` and the history columns
    (factor, pair radius, γ_max, P_max, h_e); ``hw`` (N, 3, 6) the particle's radius and the
    columns of its contacts with the bottom punch, the top punch and the die
    (:func:`relax_branches`).  Stops once the
    largest force component is below ``rel_tol`` times the mean force of the loaded contacts,
    when no contact carries load, after ``max_steps``, or before a particle could move
    farther than ``max_move`` (the Verlet list would be stale).  ``state`` = (dt, α, steps
    since the last uphill step, dt bound, steps done) carries the minimisation across calls.

    Returns (steps, converged).
    """
    N = x.shape[0]
    F = np.zeros((N, 3))
    k_sum = np.zeros(N)
    sums = np.zeros(4)
    x0 = x.copy()
    travel = 0.0
    cap = STEP_CAP * state[5]
    dt, alpha, n_pos, dt_max, done = state[0], state[1], int(state[2]), state[3], int(state[4])
    for step in range(max_steps):
        mean_f, count = _forces(x, height, die_radius, i, j, hp, hw, table, F, k_sum)
        if (done + step) % 64 == 0:
            bound = 2.0 * np.max(k_sum)
            if bound > 0.0:
                dt_max = 1.0 / np.sqrt(bound)
                dt = min(dt, dt_max) if dt > 0.0 else dt_max
        _norms(F, v, 0, N, sums)
        f_max, power, vv, ff = sums[0], sums[1], sums[2], sums[3]
        if count == 0 or f_max <= rel_tol * mean_f:
            state[0], state[1], state[2], state[3] = dt, alpha, n_pos, dt_max
            state[4] = done + step
            return step, True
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
        fastest = np.sqrt(_kick(F, v, keep, mix + dt, 0, N))
        scale = cap / (dt * fastest) if dt * fastest > cap else 1.0
        _drift(x, v, scale, dt, 0, N)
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
) -> tuple[NDArray, int, bool]:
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

    Returns
    -------
    x : (N, 3) ndarray
        Relaxed centres, mm.
    steps : int
    converged : bool
    """
    table = histories.fire_table
    skin = float(radius.min())
    x = np.array(x, dtype=float)
    v = np.zeros_like(x)
    R_pair_min = skin
    state = np.array([0.0, 0.1, 0.0, 0.0, 0.0, R_pair_min])
    walls = _wall_columns(radius, histories)
    done, converged = 0, False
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
            0.5 * skin,
            max_steps - done,
        )
        done += steps + 1
        if converged:
            break
    return x, done, converged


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
