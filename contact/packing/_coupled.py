r"""Coupled polish of a nonlocal step: Newton's method in positions and forces (Ch. 2.5).

When the fixed point of :mod:`._nonlocal` stagnates (contacts of tiny force switching), the
coupled equations of :mod:`._system`, the force balance :math:`\mathbf{r}(\mathbf{x},
\mathbf{P}) = \mathbf{0}` and the contact law :math:`g_c = P_c - P_n(\gamma_c +
\gamma_{\mathrm{NL},c}) = 0` (Eqs 2.17-2.18), are solved together by Newton's method from its
best iterate, with the analytic sparse Jacobian, a trust region on the particle displacements
and a backtracking line search on :math:`\|(\mathbf{r}, g)\|_2`.  That Jacobian is not
symmetric: up to ``options.coupled_newton_max`` unknowns the steps are solved by sparse LU
(whose fill-in grows like :math:`N^2`), beyond, from an iterate within
``options.coupled_krylov_start``, by GMRES with a block preconditioner
(:func:`_coupled_krylov`).

Rattlers and floppy modes (frictionless directions without stiffness) make the Jacobian
singular.  A shift :math:`-\mu\mathbf{I}` of the position block (:math:`\mu` = the
regularisation times the mean contact stiffness) regularises only the *step*: the residual that
must vanish is unchanged, so the converged state is not biased.  When no step along the Newton
direction lowers the merit (the direction is dominated by a floppy mode), :math:`\mu` grows a
hundredfold, as in a Levenberg-Marquardt trust region, turning the step towards steepest
descent; it shrinks again after full steps.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, gmres

from ._hertz import largest_displacement, newton_system
from ._linear import IterationCount, LinearSolver
from ._options import StepControl
from ._system import Iterate, StepSystem, carry_forces, held_system, relative_residual

__all__: list[str] = []


def coupled_newton(
    system: StepSystem, start: Iterate, solver: LinearSolver, control: StepControl
) -> Iterate:
    """Newton iterations on the coupled equations from the fixed-point iterate ``start``.

    Each iteration tries the full Newton step, then the step without the geometric terms (the
    material stiffness); it gives up once ``options.stagnation`` iterations have not halved the
    best residual (a shorter load step, a cut-back, is cheaper than more iterations).
    """
    options = control.options
    N3 = 3 * system.N
    rho_max = control.longest_move
    rho = rho_max
    x, contacts, out, res, iterations, _ = start
    P = out.P
    out = system.evaluate(x, P, contacts, jacobian=True)
    E_mean = system.spheres.E.mean()
    lam = control.regularisation
    best, best_iteration = res, iterations
    while res > control.tol and iterations < control.max_iter:
        if res < 0.5 * best:
            best, best_iteration = res, iterations
        elif iterations - best_iteration >= options.stagnation:
            break
        iterations += 1
        norm = np.linalg.norm(out.r)
        accepted = False
        # full Newton, then without the geometric terms (the material stiffness)
        for geometric in (True, False):
            if geometric:
                J = out.J
            else:
                J = system.evaluate(x, P, contacts, jacobian=True, geometric=False).J
            active = out.k[out.k > 0]
            k_mean = active.mean() if active.size else float(E_mean * control.R_min)
            shift = np.r_[np.full(N3, lam * k_mean), np.zeros(J.shape[0] - N3)]
            A = (-J + sp.diags(shift, format="csc")).tocsc()
            if A.shape[0] <= options.coupled_newton_max:
                step = solver.solve(A, out.r, symmetric=False)
            else:
                step = _coupled_krylov(A, out, system, x, contacts, solver, control)
            if step is None:
                continue
            longest = largest_displacement(step[:N3])
            if longest > rho:
                step = step * (rho / longest)
            alpha = 1.0
            for _ in range(10):
                x_try = x + alpha * step[:N3].reshape(-1, 3)
                c_try = system.contacts(x_try)
                P_try = carry_forces(contacts, P + alpha * step[N3:], c_try)
                trial = system.evaluate(x_try, P_try, c_try)
                if np.linalg.norm(trial.r) < (1.0 - 1e-4 * alpha) * norm:
                    accepted = True
                    break
                alpha *= 0.5
            if accepted:
                break
        if not accepted:
            # Levenberg-Marquardt: a larger shift turns the step towards the force residual
            # (steepest descent of the energy), away from the floppy modes
            if lam < 1e2:
                lam *= 100.0
                continue
            break
        lam = max(control.regularisation, 0.1 * lam) if alpha == 1.0 else lam
        rho = min(rho_max, 2.0 * rho) if alpha == 1.0 else max(0.5 * rho, 1e-6 * rho_max)
        x, contacts, P = x_try, c_try, P_try
        out = system.evaluate(x, P, contacts, jacobian=True)
        res = relative_residual(out.r[:N3], out.r_law, out.P)
    return Iterate(x, contacts, out, res, iterations, False)


def _coupled_krylov(A, out, system, x, contacts, solver, control):
    r"""Coupled Newton step by GMRES with a block preconditioner (systems too large for LU).

    With :math:`\mathbf{A} = -\partial(\mathbf{r}, \mathbf{g})/\partial(\mathbf{x},
    \mathbf{P})` in blocks, the preconditioner is the block factorisation with the diagonal
    :math:`\mathbf{D}` of :math:`\mathbf{A}_{PP} = -(\mathbf{I} - k\,\mathbf{C})` and, for
    the Schur complement :math:`\mathbf{A}_{xx} - \mathbf{A}_{xP}\mathbf{D}^{-1}
    \mathbf{A}_{Px}` (the stiffness of the problem with the nonlocal displacements held), the
    preconditioner of the held-shift Newton iteration (:func:`._hertz.newton_system`:
    multigrid on the positive semi-definite stiffness).  ``None`` if GMRES does not converge.
    """
    N3 = 3 * system.N
    held = held_system(system)
    held.set_shift(contacts, out.gamma_eff - contacts.gamma)
    held_out = held.evaluate(x, None, contacts, jacobian=True)
    _, _, precondition, _ = newton_system(held, x, contacts, held_out, solver, control)
    if precondition is None:
        return None
    A = A.tocsr()
    A_xp, A_px = A[:N3, N3:], A[N3:, :N3]
    d = A.diagonal()[N3:]

    def apply(u):
        y_x = precondition(u[:N3] - A_xp @ (u[N3:] / d))
        return np.concatenate([y_x, (u[N3:] - A_px @ y_x) / d])

    count = IterationCount()
    step, info = gmres(
        A,
        out.r,
        M=LinearOperator(A.shape, matvec=apply),
        rtol=1e-3,
        restart=60,
        maxiter=10,
        callback=count,
        callback_type="pr_norm",
    )
    solver.report(count.n)
    return step if info == 0 and np.all(np.isfinite(step)) else None
