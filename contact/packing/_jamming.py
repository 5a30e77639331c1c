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
minimiser is the predictor of the Hertz load steps (:mod:`._predictor`).  Minimisation is FIRE
(Bitzek et al. 2006), compiled with numba (:mod:`._fire`), over a Verlet list of candidate
pairs (pairs closer than a skin) rebuilt whenever a particle has moved half the skin.  FIRE's
inertia carries it to lower minima than quasi-Newton minimisers without it; the alternatives
measured are recorded in ``docs/packing-solver.md``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._contacts import candidate_pairs
from ._fire import STEP_CAP, fire_relax

__all__ = ["jam", "relax"]

REL_TOL = 1e-3
"""Force balance, relative to the mean contact force, of a jammed minimum of the jamming."""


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
    shift=None,
    follow: bool = False,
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
    shift : callable, optional
        ``shift(i, j) -> (ps, ws)``: overlaps added to those of the candidate pairs ``i``,
        ``j`` ((M,), mm) and of every particle with the die, the bottom and the top punch
        ((N, 3), mm), called at every rebuild of the Verlet list.  The nonlocal solver holds
        the nonlocal displacements (Eq. 2.17) fixed this way (:mod:`._predictor`).
    follow : bool
        With ``shift``: call ``shift(x, i, j) -> (ps, ws, change, steps)`` with the current
        centres at the start and then after every ``steps`` steps it returned (without
        ``follow``: ``shift(i, j)`` at the rebuilds only), continuing the minimisation (FIRE
        velocities) across the update, so that the shifts follow the state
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
    skin = float(R.min())
    x = np.array(x, dtype=float)
    v = np.zeros_like(x)
    state = np.array([0.02, 0.1, 0.0, 0.1, 0.0])
    done = 0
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
        if built is None or moved >= 0.5 * skin - 2.0 * STEP_CAP * skin:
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
        steps, converged = fire_relax(
            x,
            v,
            state,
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
    x, R, die_radius, height
        Start centres (N, 3), radii (N,), die radius and start height of the top punch, mm
        (as :func:`relax`).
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
    component is below :data:`REL_TOL` times the mean contact force (a jammed minimum; a
    relative criterion, because the contact forces of a just-jammed packing are themselves
    tiny).  The result is the *free* end of the final bracket, not the jammed one: a state
    classed jammed only because FIRE was still relaxing after ``max_steps`` carries no load
    once fully relaxed (the first equilibrium solve then spends its FIRE steps unloading
    it), whereas the free end is a zero-force state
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
            rel_tol=REL_TOL,
            zero=0.1 * zero,
            max_steps=max_steps,
        )

    x_cur, worst = relax(x, R, die_radius, height, f_tol=f_tol, rel_tol=REL_TOL, zero=0.1 * zero)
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
