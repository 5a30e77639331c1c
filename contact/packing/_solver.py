r"""Quasi-static equilibrium of one load step (thesis Ch. 1.2; Gonzalez & Cuitiño 2016).

:func:`solve_step` solves the force balance of every particle and, for the nonlocal law, the
contact law of every contact (the equations of :mod:`._system`, Eqs 1.1-1.5, 2.17-2.18) from
the current positions, in stages:

* **Hertz** (and Hertz with curvature terms, Eqs 2.19-2.35), a conservative law: FIRE relaxes
  a step in a die (:mod:`._predictor`), then a trust-region Newton method minimises the elastic
  energy (:mod:`._hertz`).
* **Nonlocal**: a fixed point of such conservative problems in the nonlocal displacements,
  found by damped nonlocal dynamics and held-shift Newton iterations (:mod:`._nonlocal`); if it
  stagnates, Newton's method on the coupled equations polishes its best iterate
  (:mod:`._coupled`).

The tunables of the stages are a :class:`._options.SolverOptions`.  When the walls leave the
packing without load (no contact closed by more than :data:`._system.TOUCH` of the smallest
radius), the step ends in the zero-force state.
"""

from __future__ import annotations

from contact import ContactError

from ._coupled import coupled_newton
from ._hertz import relax_and_minimise
from ._linear import LinearSolver
from ._model import ContactLaw, Spheres
from ._nonlocal import nonlocal_fixed_point
from ._options import SolverOptions, StepControl
from ._system import StepResult, StepSystem, relative_residual

__all__ = ["SolverOptions", "StepResult", "relative_residual", "solve_step"]

_REGULARISATION = 1e-9


def solve_step(
    spheres: Spheres,
    walls: list,
    law: ContactLaw,
    *,
    tol: float = 1e-8,
    max_iter: int = 200,
    previous: StepResult | None = None,
    trust_radius: float | None = None,
    margin: float | None = None,
    regularisation: float = _REGULARISATION,
    linear_solver: LinearSolver | None = None,
    options: SolverOptions = SolverOptions(),  # noqa: B008 (frozen, shared safely)
    plastic=None,
) -> StepResult:
    """Solve the force balance of one load step from the current particle positions.

    Parameters
    ----------
    spheres : Spheres
        Particles; ``position`` is the start of the iteration (it is not modified).
    walls : list of Plane or CylindricalDie
        Walls at their positions of this step.
    law : ContactLaw
    tol : float
        Required relative residual (:func:`relative_residual`).
    max_iter : int
        Newton iterations before the step is declared failed (the nonlocal iteration also
        stops after ``options.stagnation`` iterations without halving its best residual).
    previous : StepResult, optional
        Converged previous step; its forces start the nonlocal iteration, its candidate list
        and linear solver are reused.
    trust_radius : float, optional
        Largest displacement of a particle in one iteration, mm; default a quarter of the
        smallest radius.
    margin : float, optional
        Candidate-contact gap, mm; default half the smallest radius.
    regularisation : float
        Floppy-mode shift :math:`\\mu` relative to the mean contact stiffness (changes the
        Newton steps only, not the converged state).
    linear_solver : LinearSolver, optional
        Solver of the Newton steps; default that of ``previous`` or a new one.
    options : SolverOptions
        Tunables of the stages (hand-over tolerances, iteration budgets).
    plastic : BranchLaw, optional
        For a plastic law: its contacts frozen on their branches for this solve
        (:class:`._history.BranchLaw`; the active set of :mod:`._plastic` sets it).

    Returns
    -------
    StepResult
        ``converged`` tells whether ``tol`` was met; ``unloaded`` whether the walls leave the
        packing without load (all forces are then exactly zero).
    """
    R_min = float(spheres.radius.min())
    margin = 0.5 * R_min if margin is None else margin
    rho_max = 0.25 * R_min if trust_radius is None else trust_radius
    if linear_solver is None:
        linear_solver = previous.linear_solver if previous is not None else None
    solver = LinearSolver() if linear_solver is None else linear_solver
    work = Spheres(spheres.position.copy(), spheres.radius, spheres.E, spheres.nu)
    system = StepSystem(work, walls, law, margin)
    if law.plastic and plastic is None:
        raise ContactError(
            f"solve_step: the {law.kind} law has history; solve its steps with "
            "contact.packing.PlasticSteps"
        )
    system.plastic = plastic
    if previous is not None and previous.pairs is not None:
        system.pairs, system.anchor = previous.pairs, previous.anchor
    N3 = 3 * len(spheres)
    x = spheres.position.copy()
    contacts = system.contacts(x)
    control = StepControl(tol, max_iter, rho_max, R_min, regularisation, options)
    if not law.nonlocal_:
        # Hertz is the gradient of the elastic energy: its minimisation
        stage = relax_and_minimise(system, x, contacts, solver, control)
    else:
        stage = nonlocal_fixed_point(system, x, contacts, previous, solver, control)
        # the coupled Newton iteration: sparse LU for small systems, GMRES from a close iterate
        small = N3 + len(stage.contacts) <= options.coupled_newton_max
        res = stage.residual
        if res > tol and not stage.unloaded and (small or res <= options.coupled_krylov_start):
            stage = coupled_newton(system, stage, solver, control)
    x, contacts, out, res, iterations, unloaded = stage
    if unloaded:
        return StepResult.zero_force(x, contacts, iterations, system, solver)
    return StepResult(
        position=x,
        contacts=contacts,
        force=out.P,
        radius=out.a,
        gamma_eff=out.gamma_eff,
        residual=res,
        iterations=iterations,
        converged=bool(res <= tol),
        pairs=system.pairs,
        anchor=system.anchor,
        linear_solver=solver,
    )
