"""Tuning options of the packing solver and the limits of one load step's solve.

:class:`SolverOptions` holds the tunables of :func:`._solver.solve_step` (and so of
:func:`._die.die_compaction`): tolerances at which one stage of a step hands over to the next,
iteration budgets and the parameters of the damped nonlocal dynamics.  None of them changes the
converged state of a step, only how (and whether) it is reached.  The measurements behind the
defaults are recorded in ``docs/packing-solver.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["SolverOptions", "StepControl"]


@dataclass(frozen=True)
class SolverOptions:
    """Tunables of the packing solver (defaults: those the benchmarks were measured with).

    Attributes
    ----------
    fire_tol : float
        Relative force residual to which FIRE relaxes a Hertz step before the Newton
        iterations (the first hand-over; later hand-overs go tighter, see ``newton_patience``).
    fire_steps : int
        FIRE steps at most of a Hertz predictor (a low cap leaves rearrangements to Newton,
        which is far slower at them).
    newton_patience : int
        Newton iterations after a FIRE hand-over without halving the best residual, after
        which FIRE takes over again (the hand-over can land near a saddle of the energy).
    preconditioner_shift : float
        Shift of the trust-region preconditioner relative to the mean contact stiffness
        (at least the floppy-mode regularisation): it bounds the physical size of steps along
        nearly floppy modes (particles held by tiny forces).
    follow_tol : tuple of float
        Contact-law and force residual (relative to the mean force) at which the damped
        nonlocal dynamics hands over to the Newton iterations, and the tighter ones to which
        it continues if the fixed point then fails.
    follow_interval : int
        FIRE steps between the first updates of the shifts that follow the state (a longer
        lag makes the dynamics oscillate).
    follow_interval_min : int
        Shortest interval between those updates.
    follow_patience : int
        Updates without a new low of the contact-law residual after which the interval halves
        (rearrangements near jamming also hold the residual on a plateau).
    follow_mixing : float
        Fraction of the change of the followed shifts applied at each update.
    follow_steps : int
        FIRE steps at most of the damped nonlocal dynamics (one per update included); a step
        that has not settled by then is cut back.
    stationary_stagnation : int
        Held-shift Newton iterations (:func:`._nonlocal._stationary_newton`) without halving
        the best residual after which they give up.
    fixed_point_iterations : int
        Outer iterations of the nonlocal fixed point at most.
    fixed_point_stagnation : int
        Outer iterations without halving the best residual after which the fixed point gives up.
    fixed_point_fire_tol : float
        Relative residual of the start of a fixed-point iteration above which FIRE relaxes it
        first (the rearrangements of a large change of the nonlocal displacements).
    anderson_depth : int
        Previous iterates combined by Anderson acceleration of the nonlocal fixed point.
    coupled_newton_max : int
        Largest number of unknowns (positions and contact forces) for which the coupled Newton
        polish of a nonlocal step solves with sparse LU.
    coupled_krylov_start : float
        Largest residual of the best fixed-point iterate from which a system too large for LU
        is polished by the coupled Newton iteration with GMRES.
    stagnation : int
        Coupled Newton iterations without halving the best residual after which a step gives
        up, so that the load step is cut back (a halved step is cheaper than a stalled one).
    plastic_max_iter : int
        Newton iterations at most of a load step of a plastic law in a die programme: without
        the FIRE predictor (its forces are Hertz's) Newton also does the rearrangements.
    active_set_passes : int
        Active-set passes at most of a load step of a plastic law (:mod:`._plastic`).
    plastic_fire : bool
        Relax a plastic load step in a die by FIRE on the branch forces before the Newton
        iterations (:mod:`._fire_plastic`); without it Newton does the rearrangements.
    plastic_fire_patience : int
        FIRE steps of a plastic step without halving the best relative force residual after
        which Newton tries to take over (a creeping relaxation, e.g. of the just-jammed start).
    plastic_newton_attempt : int
        Newton iterations of such an attempt; if they do not converge, FIRE goes on (the slow
        rearrangements at the onset of rigidity).
    plastic_fire_dt_scale : float
        Largest FIRE time step of a plastic step relative to 1 / sqrt of the Gershgorin bound
        of the Hessian (stable below 2; the Hertz FIRE keeps 1).
    """

    fire_tol: float = 1e-6
    fire_steps: int = 200_000
    newton_patience: int = 10
    preconditioner_shift: float = 1e-4
    follow_tol: tuple[float, ...] = (1e-4, 1e-6)
    follow_interval: int = 20
    follow_interval_min: int = 5
    follow_patience: int = 100
    follow_mixing: float = 1.0
    follow_steps: int = 40_000
    stationary_stagnation: int = 10
    fixed_point_iterations: int = 40
    fixed_point_stagnation: int = 6
    fixed_point_fire_tol: float = 1e-3
    anderson_depth: int = 5
    coupled_newton_max: int = 12000
    coupled_krylov_start: float = 1e-3
    stagnation: int = 20
    plastic_max_iter: int = 500
    active_set_passes: int = 8
    plastic_fire: bool = True
    plastic_fire_patience: int = 50_000
    plastic_newton_attempt: int = 20
    plastic_fire_dt_scale: float = 1.8


@dataclass(frozen=True)
class StepControl:
    """Tolerance and limits of one load step's solve, shared by its stages.

    Attributes
    ----------
    tol : float
        Required relative residual (:func:`._system.relative_residual`).
    max_iter : int
        Newton iterations at most.
    longest_move : float
        Largest displacement of a particle in one iteration, mm.
    R_min : float
        Smallest particle radius, mm.
    regularisation : float
        Floppy-mode shift relative to the mean contact stiffness.
    options : SolverOptions
    """

    tol: float
    max_iter: int
    longest_move: float
    R_min: float
    regularisation: float
    options: SolverOptions = field(default_factory=SolverOptions)
