r"""The Hertz step: trust-region Newton minimisation of the elastic energy (Ch. 1.2).

For Hertz (Eqs 1.1-1.2) and for the *n*-term law with held shifts of the approaches, the force
balance of a load step is the stationarity of the elastic energy

.. math:: U(\mathbf{x}) = \sum_c W_c(\gamma_c),\qquad \frac{\mathrm{d}W_c}{\mathrm{d}\gamma}
          = P_n,\qquad \nabla U = -\mathbf{r},\qquad \nabla^2 U = \mathbf{H}
          = -\frac{\partial\mathbf{r}}{\partial\mathbf{x}}

(:math:`W = \tfrac25 P_1\gamma` for one term; :func:`contact.curvature.contact_energy` with
curvature terms, Eqs 2.19-2.35).  A step in a die of spheres of one material is first relaxed
by FIRE on that energy (:func:`._predictor.fire_predictor`, the rearrangements of the step),
then minimised by a trust-region Newton method with the consistent, indefinite Hessian (normal
stiffness plus the geometric term of every contact) and Steihaug-Toint CG (:mod:`._trust`,
:func:`_minimise_energy`).  :func:`newton_system` builds the Newton system of such a step,
also for the held-shift problems of the nonlocal step (:mod:`._nonlocal`); :func:`forcing_term` is
the tolerance of its Krylov solves.

A rattler (a particle without a closed contact, hence without force) makes the Hessian
singular: its rows are replaced by the identity, so it stays put.

The stages of a step here and in :mod:`._nonlocal` take the system (:class:`._system.StepSystem`),
the positions ``x`` ((N, 3), mm) and their contacts, the :class:`._linear.LinearSolver` and the
step's :class:`._options.StepControl`, and return the :class:`._system.Iterate` they reach.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ._contacts import Contacts
from ._linear import LinearSolver
from ._options import StepControl
from ._predictor import fire_predictor
from ._system import Evaluation, Iterate, StepSystem, is_unloaded, rattler_mask, relative_residual
from ._trust import steihaug_cg

__all__: list[str] = []


def newton_system(
    system: StepSystem,
    x: NDArray,
    contacts: Contacts,
    out: Evaluation,
    solver: LinearSolver,
    control: StepControl,
):
    r"""Hessian, gradient, preconditioner and rattler rows of a Newton step on the energy.

    The Hessian is the consistent :math:`-\partial\mathbf{r}/\partial\mathbf{x}`; the
    preconditioner solves with the positive semi-definite stiffness (``geometric="psd"``) plus
    ``options.preconditioner_shift`` (at least the regularisation) times the mean contact
    stiffness (``None`` if it cannot be built).  A rattler (no closed contact) gets identity
    rows scaled by that stiffness and no gradient, so it stays put.
    """
    k = out.k
    active = k[k > 0]
    k_mean = (
        float(active.mean()) if active.size else float(system.spheres.E.mean() * control.R_min)
    )
    rattler = np.repeat(rattler_mask(contacts, k, system.N), 3)
    fix = sp.diags(np.where(rattler, k_mean, 0.0))
    H = (-out.J + fix).tocsr()
    J_psd = system.evaluate(x, None, contacts, jacobian=True, geometric="psd").J
    shift = max(control.regularisation, control.options.preconditioner_shift) * k_mean
    M = (-J_psd + fix + sp.diags(np.full(3 * system.N, shift))).tocsc()
    g = -out.r
    g[rattler] = 0.0
    return H, g, solver.preconditioner(M), rattler


def relax_and_minimise(system: StepSystem, x, contacts, solver, control: StepControl) -> Iterate:
    """FIRE (:func:`._predictor.fire_predictor`), then Newton (:func:`_minimise_energy`).

    FIRE can hand over near a saddle of the energy, where Newton would follow the unstable
    direction in ever smaller trust regions.  So after a hand-over Newton stops once
    ``options.newton_patience`` iterations have not halved its best residual, and FIRE
    continues to a tenth of the residual reached; Newton without that limit finishes when FIRE
    no longer moves the particles (another wall geometry, mixtures, or a start within the FIRE
    tolerance).  The preconditioner is rebuilt after FIRE has moved them (one kept from the
    previous load step gives a first trust radius far too small).
    """
    options = control.options
    fire_tol, iterations = options.fire_tol, 0
    while True:
        relaxed = x
        if not is_unloaded(contacts, control.R_min):
            relaxed, contacts = fire_predictor(
                system,
                x,
                contacts,
                control.tol,
                options=options,
                start_tol=fire_tol,
                fire_tol=fire_tol,
            )
        hand_over = relaxed is not x
        solver.stale = solver.stale or hand_over
        x, contacts, out, res, its, unloaded = _minimise_energy(
            system,
            relaxed,
            contacts,
            solver,
            dataclasses.replace(control, max_iter=control.max_iter - iterations),
            patience=options.newton_patience if hand_over else None,
        )
        iterations += its
        if not hand_over or res <= control.tol or unloaded or iterations >= control.max_iter:
            return Iterate(x, contacts, out, res, iterations, unloaded)
        fire_tol = max(0.1 * min(fire_tol, res), control.tol)


def _minimise_energy(
    system: StepSystem,
    x: NDArray,
    contacts: Contacts,
    solver: LinearSolver,
    control: StepControl,
    *,
    patience: int | None = None,
) -> Iterate:
    r"""Trust-region Newton minimisation of the Hertz energy (see :mod:`._trust`).

    Each iteration solves the trust-region subproblem with the consistent Hessian
    :math:`-\partial\mathbf{r}/\partial\mathbf{x}` by Steihaug-Toint CG (to the tolerance of
    :func:`forcing_term`), preconditioned with the positive semi-definite stiffness
    ``geometric="psd"`` (plus :math:`\mu` times the mean contact stiffness); a step moves no
    particle further than ``control.longest_move``.  The step is accepted when the energy
    decrease is at least 5 % of the model's.  Once the predicted decrease is below the
    round-off of the energy, the decrease is measured from the forces instead, by the
    trapezoidal rule of :math:`U(\mathbf{x}+\mathbf{p}) - U(\mathbf{x}) = -\int_0^1
    \mathbf{r}(\mathbf{x}+s \mathbf{p})\cdot\mathbf{p}\,\mathrm ds \approx
    -\tfrac12(\mathbf{r}_0+\mathbf{r}_1) \cdot\mathbf{p}` (exact for a quadratic energy), so
    the trust region keeps its usual rules (the energy difference reads 0 there, and the
    radius would only shrink).  A rattler (no closed contact) is held in place by identity
    rows.  With ``patience``, the iteration also stops once that many iterations have not
    halved its best residual (:func:`relax_and_minimise`).
    """
    tol, max_iter, R_min = control.tol, control.max_iter, control.R_min
    out = system.evaluate(x, None, contacts, jacobian=True, energy=True)
    res = relative_residual(out.r, None, out.P)
    unloaded = is_unloaded(contacts, R_min)
    iterations = 0
    delta = None
    best, best_iteration = res, 0
    while res > tol and iterations < max_iter and not unloaded:
        if res < 0.5 * best:
            best, best_iteration = res, iterations
        elif patience is not None and iterations - best_iteration >= patience:
            break
        iterations += 1
        H, g, precondition, rattler = newton_system(system, x, contacts, out, solver, control)
        if precondition is None:
            break
        if delta is None:
            # the radius of the preconditioned gradient step M^-1 g (a PSD Newton step)
            delta = float(np.sqrt(max(g @ precondition(g), 0.0)))
        p, norm_M, boundary, cg_iterations = steihaug_cg(
            H,
            g,
            precondition,
            delta,
            rtol=forcing_term(res, tol),
            maxiter=400,
        )
        solver.report(cg_iterations)
        p[rattler] = 0.0
        longest = largest_displacement(p)
        if longest > control.longest_move:
            p *= control.longest_move / longest
            norm_M *= control.longest_move / longest
            boundary = True
        predicted = -float(g @ p + 0.5 * (p @ (H @ p)))
        x_try = x + p.reshape(-1, 3)
        c_try = system.contacts(x_try)
        trial = system.evaluate(x_try, None, c_try, energy=True)
        U0, U1 = out.U, trial.U
        decrease = U0 - U1
        roundoff = predicted <= 1e-11 * abs(U0)
        if roundoff:
            decrease = 0.5 * float((out.r + trial.r) @ p)
        ratio = decrease / predicted if predicted > 0.0 else -np.inf
        accept = ratio > 0.05
        good = ratio > 0.75
        if ratio < 0.25:
            delta = 0.25 * norm_M
        elif good and boundary:
            delta = 2.0 * delta
        if accept:
            x, contacts = x_try, c_try
            unloaded = is_unloaded(contacts, R_min)
            if not unloaded:
                out = system.evaluate(x, None, contacts, jacobian=True, energy=True)
                res = relative_residual(out.r, None, out.P)
        elif delta <= 0.0 or not np.isfinite(delta):
            break
    return Iterate(x, contacts, out, res, iterations, unloaded)


def largest_displacement(p: NDArray) -> float:
    """Largest displacement of a particle in the step ``p`` ((3N,), mm)."""
    return float(np.max(np.linalg.norm(p.reshape(-1, 3), axis=1), initial=0.0))


def forcing_term(res: float, tol: float) -> float:
    r"""Relative residual at which the Krylov solve of a Newton step stops (its forcing term).

    :math:`\eta = \max(r, 0.1\,\mathrm{tol}/r)`, within [1e-10, 0.1], for the relative
    force residual *r* of the iterate (an inexact Newton step, Eisenstat & Walker 1996):
    quadratic convergence far from ``tol``, and near it no more than the factor the step has
    to gain (:math:`\eta = r` alone over-solves the steps near ``tol``).
    """
    return float(np.clip(max(res, 0.1 * tol / res), 1e-10, 0.1))
