r"""The nonlocal step: a fixed point of conservative problems in the displacements (Ch. 2.5).

With the nonlocal displacements :math:`s_c = \sum_o P_o/n^\mathrm{NL}(\theta_{co})` (Eqs 2.17,
2.18) held fixed, the force balance with :math:`P_c = P_n(\gamma_c(\mathbf{x}) + s_c)` is the
stationarity of the energy :math:`\sum_c W_c(\gamma_c + s_c)`
(:func:`contact.curvature.contact_energy`, :math:`\mathrm{d}W/\mathrm{d}\gamma = P_n`,
Eqs 2.19-2.35).  :func:`nonlocal_fixed_point` iterates the map :math:`s \mapsto
\gamma_\mathrm{NL}(\mathbf{x}(s), \mathbf{P}(s))` to its fixed point, where both the force
balance and the contact law :math:`g_c = P_c - P_n(\gamma_c + \gamma_{\mathrm{NL},c}) = 0` hold:
the converged state is that of the coupled equations of :mod:`._system`.

The rearrangements of the step are found first by damped dynamics of the nonlocal law (FIRE
whose shifts follow the state, :class:`._predictor._FollowedShifts`), and the held-shift
problems are solved to their nearest stationary point, which need not be a minimum, by Newton
iterations with MINRES (:func:`_stationary_newton`).  Every linear solve is then symmetric
(sparse LU for small systems, multigrid-preconditioned Krylov iterations at scale), unlike
those of the coupled Jacobian in positions and forces (:mod:`._coupled`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray
from scipy.sparse.linalg import LinearOperator, minres

from ._hertz import forcing_term, largest_displacement, newton_system
from ._linear import IterationCount
from ._options import StepControl
from ._predictor import fire_predictor
from ._system import (
    Iterate,
    StepResult,
    StepSystem,
    by_key,
    carry_forces,
    held_system,
    is_unloaded,
    relative_residual,
)

__all__: list[str] = []


def _stationary_newton(system: StepSystem, x, contacts, solver, control: StepControl) -> Iterate:
    r"""Newton iteration to the nearest stationary point of the energy, minimum or not.

    The nonlocal equilibrium, held at its shifts, can be a saddle of the held-shift energy
    (the damped nonlocal dynamics settle there; energy minimisation leaves it).  Each
    iteration solves :math:`\mathbf{H}\mathbf{p} = -\mathbf{g}` by MINRES (symmetric,
    possibly indefinite), preconditioned like :func:`._hertz._minimise_energy` and to the
    tolerance of :func:`._hertz.forcing_term`, and halves the step until the force residual
    decreases; when 20 halvings do not, the (reused) preconditioner is rebuilt once before
    the iteration gives up.  It also gives up after ``options.stationary_stagnation``
    iterations without halving its best residual (contacts of tiny force switching), which
    the coupled Newton iteration resolves.
    """
    tol, max_iter, R_min = control.tol, control.max_iter, control.R_min
    out = system.evaluate(x, None, contacts, jacobian=True)
    res = relative_residual(out.r, None, out.P)
    unloaded = is_unloaded(contacts, R_min)
    iterations = 0
    count = IterationCount()  # MINRES iterations of the current Newton iteration
    best, best_iteration = res, 0
    fresh = False  # the preconditioner was rebuilt after a failed line search
    while res > tol and iterations < max_iter and not unloaded:
        if res < 0.5 * best:
            best, best_iteration = res, iterations
        elif iterations - best_iteration >= control.options.stationary_stagnation:
            break
        iterations += 1
        H, g, precondition, rattler = newton_system(system, x, contacts, out, solver, control)
        if precondition is None:
            break
        count.n = 0
        p, _ = minres(
            H,
            -g,
            M=LinearOperator(H.shape, matvec=precondition),
            rtol=forcing_term(res, tol),
            maxiter=400,
            callback=count,
        )
        solver.report(count.n)
        p[rattler] = 0.0
        longest = largest_displacement(p)
        if longest > control.longest_move:
            p *= control.longest_move / longest
        norm0 = float(np.linalg.norm(out.r))
        for _ in range(20):
            x_try = x + p.reshape(-1, 3)
            c_try = system.contacts(x_try)
            trial = system.evaluate(x_try, None, c_try)
            if float(np.linalg.norm(trial.r)) < norm0:
                break
            p = 0.5 * p
        else:
            if fresh:
                break
            # no decrease along a direction from a reused preconditioner: rebuild it once
            solver.stale, fresh = True, True
            continue
        fresh = False
        x, contacts = x_try, c_try
        unloaded = is_unloaded(contacts, R_min)
        if not unloaded:
            out = system.evaluate(x, None, contacts, jacobian=True)
            res = relative_residual(out.r, None, out.P)
    return Iterate(x, contacts, out, res, iterations, unloaded)


def nonlocal_fixed_point(
    system: StepSystem, x, contacts, previous: StepResult | None, solver, control: StepControl
) -> Iterate:
    r"""Nonlocal equilibrium as a fixed point of conservative problems in the displacements.

    1. The rearrangements of the step are found first by damped dynamics of the nonlocal law
       (FIRE with shifts that follow the state, :func:`._predictor.fire_predictor` with
       ``coupled``), to the first contact-law and force residual of ``options.follow_tol``.
       Energy minimisation with the shifts held is not enough: the nonlocal equilibrium can
       be a saddle of the held-shift energy, which a minimiser leaves, and iterated
       held-shift minimisations each find another rearrangement.
    2. From there the held-shift problem is solved to its nearest stationary point by Newton
       iterations (:func:`_stationary_newton`: MINRES, preconditioned by sparse LU for small
       systems and multigrid at scale), and the map :math:`s \mapsto
       \gamma_\mathrm{NL}(\mathbf{x}(s), \mathbf{P}(s))` is iterated to its fixed point
       with Anderson acceleration (Walker & Ni 2011, depth ``options.anderson_depth``;
       :func:`_fixed_point`).  Later iterations that start off balance by more than
       ``options.fixed_point_fire_tol`` are relaxed by FIRE with the shifts held.
    3. If that fixed point fails, the dynamics continues from where it had stopped to the
       next, tighter tolerance of ``options.follow_tol``, and step 2 starts again from there
       (a plain fixed-point step from a state not yet settled can close many contacts at once
       and land far off).

    The inner tolerance is a hundredth of the outer residual (an inexact fixed point), down to
    a hundredth of ``tol``; the first is a hundredth of the coupled residual of the start (a
    hundredth of ``tol`` from the start would over-solve the first held-shift problem).  The
    iteration gives up after ``options.fixed_point_stagnation`` iterations without halving its
    best residual, so that the coupled Newton iteration (:mod:`._coupled`) or a cut-back of the
    step takes over.

    The iteration starts from the positions given (the previous equilibrium, mapped to the new
    walls), not from the Hertz equilibrium of the step: that would undo, in every step, the
    contacts that the nonlocal displacements had closed.

    Returns
    -------
    Iterate
        Best state found; ``out`` is the nonlocal evaluation there (forces in balance to the
        inner tolerance, ``r_law`` the contact-law residual).
    """
    options, tol, R_min = control.options, control.tol, control.R_min
    inner = held_system(system)
    s = np.zeros(len(contacts))
    if previous is not None:
        old = previous.contacts
        s = carry_forces(old, previous.gamma_eff - old.gamma, contacts)
    inner.set_shift(contacts, s)
    if previous is None or previous.unloaded:
        # from rest (no shifts): first whether the walls leave the packing unloaded, an
        # equilibrium of every law (FIRE, which the followed shifts of tiny forces slow)
        x, contacts = fire_predictor(
            inner, x, contacts, tol, options=options, start_tol=options.fixed_point_fire_tol
        )
    best, iterations = None, 0
    # the damped dynamics hands over at the first tolerance; if the fixed point then fails,
    # the dynamics continues from where it stopped to the next
    for follow_tol in options.follow_tol:
        if not is_unloaded(contacts, R_min):
            x, contacts = fire_predictor(
                inner,
                x,
                contacts,
                tol,
                options=options,
                start_tol=min(options.fixed_point_fire_tol, follow_tol),
                coupled=system,
                follow_tol=follow_tol,
            )
        settled = (x, contacts, inner.shift)
        found = _fixed_point(inner, system, x, contacts, solver, control)
        iterations += found.iterations
        if best is None or found.residual < best.residual:
            best = found
        if found.unloaded or found.residual <= tol:
            break
        x, contacts, inner.shift = settled
    system.pairs, system.anchor = inner.pairs, inner.anchor
    return best._replace(iterations=iterations)


def _fixed_point(inner: StepSystem, system: StepSystem, x, contacts, solver, control) -> Iterate:
    """Anderson-accelerated fixed point of the held shifts of ``inner`` from their values now.

    Returns the best iterate (:func:`nonlocal_fixed_point`), with the inner Newton iterations
    spent in all.
    """
    options, tol, R_min = control.options, control.tol, control.R_min
    N3 = 3 * system.N
    s = inner.shift_on(contacts)
    best, best_res, best_iteration = None, np.inf, 0
    keys = contacts.key
    shifts: list[NDArray] = []
    changes: list[NDArray] = []
    iterations = 0
    # the coupled residual of the start (the forces of the held shifts) sets the first inner
    # tolerance, as the residual of the last iterate sets the later ones
    held = inner.evaluate(x, None, contacts)
    start = system.evaluate(x, held.P, contacts)
    res = relative_residual(start.r[:N3], start.r_law, start.P)
    for outer in range(options.fixed_point_iterations):
        inner.set_shift(contacts, s)
        if outer > 0 and not is_unloaded(contacts, R_min):
            x, contacts = fire_predictor(
                inner, x, contacts, tol, options=options, start_tol=options.fixed_point_fire_tol
            )
        inner_tol = 1e-2 * max(tol, res)
        x, contacts, out, res_x, its, unloaded = _stationary_newton(
            inner, x, contacts, solver, dataclasses.replace(control, tol=inner_tol)
        )
        iterations += its
        if unloaded:
            return Iterate(x, contacts, out, 0.0, iterations, True)
        s_in = inner.shift_on(contacts)
        full = system.evaluate(x, out.P, contacts)
        res = relative_residual(full.r[:N3], full.r_law, full.P)
        if res < best_res:
            if res < 0.5 * best_res:
                best_iteration = outer
            best_res = res
            best = Iterate(x, contacts, full, res, iterations, False)
        if not res_x <= inner_tol:
            break
        if res <= tol or outer - best_iteration >= options.fixed_point_stagnation:
            break
        if not np.array_equal(contacts.key, keys):
            # another candidate list: the earlier iterates, by contact key (0 for new ones)
            shifts = [by_key(keys, v, contacts.key) for v in shifts]
            changes = [by_key(keys, v, contacts.key) for v in changes]
            keys = contacts.key
        f = (full.gamma_eff - contacts.gamma) - s_in
        shifts.append(s_in)
        changes.append(f)
        depth = options.anderson_depth
        shifts, changes = shifts[-depth - 1 :], changes[-depth - 1 :]
        s = s_in + f
        if len(changes) > 1:
            dF = np.diff(np.array(changes), axis=0).T
            dS = np.diff(np.array(shifts), axis=0).T
            weights = np.linalg.lstsq(dF, f, rcond=None)[0]
            s = s - (dS + dF) @ weights
    if best is None:  # the first inner solve failed: no iterate of the fixed point
        full = system.evaluate(x, out.P, contacts)
        best = Iterate(x, contacts, full, np.inf, iterations, False)
    return best._replace(iterations=iterations)
