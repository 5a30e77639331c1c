r"""Path-dependent load steps of elasto-plastic contacts: an active set of branches (Ch. 3).

A contact of a plastic law (:class:`contact.PlasticContactLaw`) is on its loading law while
its approach exceeds the largest it has reached, :math:`\gamma_\mathrm{max}`, and on the elastic
(Mesarovic-Johnson) branch of that history below it.  Which contacts load in a step is part of
its solution.  :class:`PlasticSteps` finds it by an active set:

1. freeze every contact on a branch (:class:`._history.BranchLaw`): the branch it ended the
   last accepted step on (loading if it reached a new maximum there; elastic when the
   programme reverses, :attr:`PlasticSteps.elastic_start`), loading for a new contact;
2. solve the step with the branches frozen: each force is then a function of its approach
   only, so the step minimises the energy :math:`U = \sum_c W_c(\gamma_c)` of
   :mod:`._history`, and the Hertz trust-region machinery (:mod:`._hertz`) solves it;
3. recheck: a contact frozen elastic whose approach exceeds :math:`\gamma_\mathrm{max}`
   switches to loading, one frozen loading whose approach fell below the
   :math:`\gamma_{\mathrm{max},n}` of the start of the step switches to elastic; re-solve from
   the state reached.

A contact that has switched once and asks to switch back is frozen at the kink (the loading law
above :math:`\gamma_{\mathrm{max},n}`, the elastic branch below, continuous in force), so no
contact chatters; the passes are capped at ``max_passes``, and what is left is reported as
conflicts.  The histories of an accepted step are then committed (:meth:`PlasticSteps.accept`):
the contacts keep them by pair of bodies, also when they leave the candidate list.

**Energy balance.**  Each contact's work is its stored elastic energy plus its plastic work
(:class:`contact.PlasticContactLaw`), so the work of the walls is

.. math:: W_\mathrm{walls} = \sum_c W_{e,c} + \sum_c W_{p,c}

(frictionless spheres, quasi-static steps; the plastic work is whatever the law gives, which
near the zero porosity limit of DC and HC need not grow).  The work of the walls is integrated
over the accepted sub-steps by the Hermite (corrected trapezoidal) rule of the generalised
force *F* conjugate to the load parameter *t*, with the slopes of the equilibrium path limited
to keep its cubic monotone (:meth:`PlasticSteps.accept`), so the balance holds to that rule's
error where the path is continuous; a step that snaps through a rearrangement releases energy
no contact keeps.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ._fire_plastic import relax_branches
from ._history import EITHER, ELASTIC_BRANCH, LOADING, BranchLaw, ContactHistories
from ._linear import LinearSolver
from ._model import ContactLaw, Spheres
from ._options import SolverOptions
from ._predictor import die_geometry
from ._solver import solve_step
from ._system import TOUCH, StepResult, StepSystem, rattler_mask

__all__ = ["PlasticSteps"]

#: Approach, relative to the pair radius, by which a contact must pass its maximum to switch
SWITCH_TOL = 1e-12


class PlasticSteps:
    """Solver of the load steps of a plastic law with the contact histories it keeps.

    Parameters
    ----------
    law : ContactLaw
        A plastic law (``law.plastic``).
    spheres : Spheres
        The particles (one material).
    load_force : callable, optional
        ``load_force(result)``: the generalised force conjugate to the load parameter of the
        programme (e.g. the punch force for the punch displacement), N; with it the work of
        the walls is integrated (:attr:`work`).
    max_passes : int
        Active-set passes at most per step.
    walls_at : callable, optional
        ``walls_at(t)``: the walls at load parameter *t*; with it the work of the walls is the
        Hermite quadrature of *F* (:meth:`accept`), without it the trapezoidal rule.

    Attributes
    ----------
    histories : ContactHistories
        Histories after the last accepted step.
    work : float
        Work of the walls over the accepted steps, N mm.
    elastic_start : bool
        Start every contact with a history on its elastic branch (the first guess of a
        programme that reverses, e.g. unloading); otherwise on the branch it ended the last
        accepted step on.

    Notes
    -----
    :meth:`solve` has the signature of :func:`contact.packing.solve_step` and
    :meth:`accept` that of the ``accept`` callback of :func:`contact.packing.march`.
    """

    def __init__(
        self,
        law: ContactLaw,
        spheres: Spheres,
        load_force: Callable[[StepResult], float] | None = None,
        max_passes: int = 8,
        walls_at: Callable[[float], list] | None = None,
    ):
        self.law = law
        self.histories = ContactHistories(law, spheres)
        self._E, self._nu = spheres.E, spheres.nu
        self.load_force = load_force
        self.walls_at = walls_at
        self.max_passes = int(max_passes)
        self.work = 0.0
        self.elastic_start = False
        self._force = None
        self._start = None

    def solve(
        self, spheres: Spheres, walls: list, law: ContactLaw, *, previous=None, **kwargs
    ) -> StepResult:
        """Solve one step from the accepted histories (active set, module docstring).

        Keyword arguments are those of :func:`contact.packing.solve_step`.  The result carries
        the histories the step would commit (``history``), the contact states, the stored
        elastic energy and the plastic work; ``passes`` and ``conflicts`` report the active set.
        """
        histories = self.histories
        loading = histories.loading & (not self.elastic_start)
        keys, branch = histories.keys, np.where(loading, LOADING, ELASTIC_BRANCH)
        start, fire_steps = spheres, 0
        geometry = die_geometry(walls)
        options = kwargs.get("options", SolverOptions())
        if geometry is not None and options.plastic_fire:
            # FIRE on the branch forces finds the rearrangements; its state sets the branches
            y, fire_steps, unloaded, branch = self._relax(
                spheres, walls, law, geometry, previous, kwargs
            )
            start = Spheres(y, spheres.radius, spheres.E, spheres.nu)
            if unloaded:
                # the walls have left the packing: the zero-force state (Newton would balance
                # the round-off forces of a mechanism)
                return self._finish(_unloaded(start, walls, law, previous), 0, 0, fire_steps, None)
        switched = np.zeros(keys.size, np.int64)
        result, passes = None, 0
        while passes < self.max_passes:
            passes += 1
            law_n = BranchLaw(histories, keys, branch)
            result = solve_step(start, walls, law, previous=previous, plastic=law_n, **kwargs)
            if not result.converged:
                break
            c = result.contacts
            history, _, _ = histories.on(c)
            R, f = histories.pair_of(c)
            g = f * c.gamma
            frozen = law_n.branch_of(c, history)
            margin = SWITCH_TOL * R
            up = (frozen == ELASTIC_BRANCH) & (g > history.delta_max + margin)
            down = (
                (frozen == LOADING) & (history.delta_max > 0.0) & (g < history.delta_max - margin)
            )
            if not (up.any() or down.any()):
                break
            keys, branch, switched = _switch(keys, branch, switched, c.key, up, down)
            start = Spheres(result.position, spheres.radius, spheres.E, spheres.nu)
            previous = result
        conflicts = int(np.sum(branch == EITHER))
        if result.converged and passes == self.max_passes and (up.any() or down.any()):
            conflicts += int(up.sum() + down.sum())
            result.converged = False
        return self._finish(result, passes, conflicts, fire_steps, law_n)

    def _relax(self, spheres, walls, law, geometry, previous, kwargs):
        """FIRE on the branch forces (:func:`._fire_plastic.relax_branches`), with Newton
        attempts where it creeps.

        FIRE stops when ``options.plastic_fire_patience`` steps have not halved its best
        residual.  A creeping relaxation may be the tiny forces of a settled contact network,
        which a few Newton iterations (``options.plastic_newton_attempt``) balance at once; or
        the slow rearrangements of a packing at the onset of rigidity, which only FIRE gets
        through: then FIRE goes on from where it stopped, within ``options.fire_steps`` in all.

        Returns the positions, the FIRE steps, whether the walls have left the packing without
        load, and the branches (of ``histories.keys``) the positions set.
        """
        options = kwargs.get("options", SolverOptions())
        histories = self.histories
        y, fire_steps = spheres.position, 0
        zero = TOUCH * float(spheres.radius.min())
        while True:
            y, steps, converged, unloaded = relax_branches(
                y,
                spheres.radius,
                *geometry,
                histories,
                rel_tol=options.fire_tol,
                max_steps=options.fire_steps - fire_steps,
                zero=zero,
                patience=options.plastic_fire_patience,
                dt_scale=options.plastic_fire_dt_scale,
            )
            fire_steps += steps
            above = histories.approach_at(y, *geometry) >= histories.history.delta_max
            branch = np.where(above, LOADING, ELASTIC_BRANCH)
            if converged or unloaded or fire_steps >= options.fire_steps:
                return y, fire_steps, unloaded, branch
            attempt = {**kwargs, "max_iter": options.plastic_newton_attempt}
            trial = solve_step(
                Spheres(y, spheres.radius, spheres.E, spheres.nu),
                walls,
                law,
                previous=previous,
                plastic=BranchLaw(histories, histories.keys, branch),
                **attempt,
            )
            if trial.converged:
                return trial.position, fire_steps, False, branch

    def _finish(self, result, passes, conflicts, fire_steps, law_n):
        """``result`` with the histories it would commit, its energies and its counts."""
        histories = self.histories
        if law_n is None:
            law_n = BranchLaw(histories, histories.keys, np.full(histories.keys.size, EITHER))
        new, state = histories.updated(result.contacts, result.contacts.gamma)
        result.history = new
        result.state = state
        result.elastic_energy = histories.elastic_energy(result.contacts)
        result.plastic_work = new.plastic_work()
        result.passes, result.conflicts = passes, conflicts
        result.fire_steps = fire_steps
        result.branch_law = law_n
        return result

    def accept(self, result: StepResult, t_old: float, t_new: float) -> None:
        r"""Commit the histories of an accepted step and add the work of the walls.

        The work of the step is the corrected trapezoidal rule (Hermite quadrature) of the
        generalised force *F* over the load parameter, :math:`\frac h2(F_a + F_b) +
        \frac{h^2}{12}(F'_a - F'_b)`, with the slopes :math:`F' = \mathrm{d}F/\mathrm{d}t`
        along the equilibrium path of the step's branches (:meth:`load_slope`, given
        ``walls_at``; otherwise the trapezoidal rule).  One-sided slopes at the ends keep the
        kinks there (contacts switching branch as a step starts) out of the error.

        The slopes are limited as in monotone cubic interpolation (Fritsch & Carlson 1980):
        each to between 0 and 3 times the secant :math:`S = (F_b - F_a)/h`, the bounds within
        which the cubic Hermite interpolant of *F* is monotone.  A smooth step has slopes near
        *S*, far inside them.  A step through a rearrangement or the jamming of the packing
        does not: the end state is close to a mechanism, the linear solve of
        :meth:`load_slope` fails, and its bound, the stiffness at fixed positions, can be
        many times *S*.  Unlimited, its correction can outweigh the whole step.
        """
        if self.load_force is not None:
            force = float(self.load_force(result))
            if self._force is not None and t_new != t_old:
                h = t_new - t_old
                self.work += 0.5 * (self._force + force) * h
                if self.walls_at is not None and self._start is not None:
                    law_n = result.branch_law
                    secant = (force - self._force) / h
                    slope_a = _monotone(self.load_slope(self._start, t_old, law_n), secant)
                    slope_b = _monotone(self.load_slope(result.position, t_new, law_n), secant)
                    self.work += h * h / 12.0 * (slope_a - slope_b)
            self._force = force
            self._start = result.position
        self.histories = result.history
        result.work = self.work

    def load_slope(self, x: NDArray, t: float, branch_law: BranchLaw) -> float:
        r"""Slope :math:`\mathrm{d}F/\mathrm{d}t` of the load force along the equilibrium path
        at the equilibrium ``x`` ((N, 3), mm) of load parameter ``t``, the contacts frozen on
        the branches of ``branch_law``.

        With the residual :math:`\mathbf{r}(\mathbf{x}, t) = 0` and the Hessian
        :math:`\mathbf{H} = -\partial\mathbf{r}/\partial\mathbf{x}`, the path moves by
        :math:`\mathrm{d}\mathbf{x}/\mathrm{d}t = \mathbf{H}^{-1}\partial_t\mathbf{r}`, so
        :math:`F' = \partial_t F + \nabla_x F\cdot\mathrm{d}\mathbf{x}/\mathrm{d}t =
        \partial_t F - \partial_t\mathbf{r}\cdot\mathbf{H}^{-1}\partial_t\mathbf{r}`
        (the load force is :math:`\partial U/\partial t`, so :math:`\nabla_x F =
        -\partial_t\mathbf{r}`), within :math:`[0, \partial_t F]` at a stable equilibrium
        (the bounds are applied: near a mechanism the floppy modes spoil the solve).  The
        partial derivatives in *t* are central differences (step 1e-6 of the smallest radius),
        the solve is :class:`._linear.LinearSolver`'s.  Rattlers stay put.
        """
        radius = self.histories.radius
        R_min = float(radius.min())
        margin = 0.5 * R_min
        eps = 1e-6 * R_min

        def state(y, s, jacobian=False):
            system = StepSystem(
                Spheres(y.copy(), radius, self._E, self._nu), self.walls_at(s), self.law, margin
            )
            system.plastic = branch_law
            contacts = system.contacts(y)
            out = system.evaluate(y, None, contacts, jacobian=jacobian)
            return contacts, out, float(self.load_force(_Forces(contacts, out.P)))

        contacts, out, _ = state(x, t, jacobian=True)
        if not np.any(out.P > 0.0):
            return 0.0
        _, plus, F_plus = state(x, t + eps)
        _, minus, F_minus = state(x, t - eps)
        r_t = (plus.r - minus.r) / (2.0 * eps)
        F_t = (F_plus - F_minus) / (2.0 * eps)
        N = x.shape[0]
        rattler = np.repeat(rattler_mask(contacts, out.k, N), 3)
        k_mean = float(out.k[out.k > 0].mean())
        H = (-out.J + sp.diags(np.where(rattler, k_mean, 1e-10 * k_mean))).tocsr()
        r_t[rattler] = 0.0
        v = LinearSolver(rtol=1e-10).solve(H, r_t, symmetric=True)
        if v is None:
            return F_t
        # the load force is dU/dt, so grad F = -dr/dt and F' = F_t - r_t . H^-1 r_t, which a
        # stable equilibrium keeps in [0, F_t]; near a mechanism (the just-jammed start, the
        # compact the punch leaves) the floppy modes make the solve unreliable: the bounds hold
        return float(np.clip(F_t - r_t @ v, 0.0, max(F_t, 0.0)))


def _unloaded(spheres: Spheres, walls: list, law: ContactLaw, previous) -> StepResult:
    """The zero-force state at the centres of ``spheres`` (no contact loaded)."""
    R_min = float(spheres.radius.min())
    x = spheres.position
    system = StepSystem(
        Spheres(x.copy(), spheres.radius, spheres.E, spheres.nu), walls, law, 0.5 * R_min
    )
    solver = previous.linear_solver if previous is not None else LinearSolver()
    return StepResult.zero_force(x, system.contacts(x), 0, system, solver)


def _monotone(slope: float, secant: float) -> float:
    """``slope`` limited to between 0 and 3 times ``secant`` (Fritsch & Carlson 1980)."""
    if secant == 0.0:
        return 0.0
    return secant * min(max(slope / secant, 0.0), 3.0)


class _Forces:
    """Contacts and their forces, as a load force function reads them from a StepResult."""

    def __init__(self, contacts, force):
        self.contacts, self.force = contacts, force


def _switch(keys, branch, switched, contact_keys, up, down):
    """Branches after the switches ``up`` (to loading) and ``down`` (to elastic).

    A contact switching for the second time is frozen at the kink (:data:`EITHER`).
    """
    moving = up | down
    target = np.where(up, LOADING, ELASTIC_BRANCH)[moving]
    wanted = contact_keys[moving]
    known = np.isin(wanted, keys)
    # contacts without an entry (new ones, on their loading law by default) get one
    new_keys = wanted[~known]
    keys = np.concatenate([keys, new_keys])
    branch = np.concatenate([branch, np.full(new_keys.size, LOADING)])
    switched = np.concatenate([switched, np.zeros(new_keys.size, np.int64)])
    order = np.argsort(keys)
    keys, branch, switched = keys[order], branch[order], switched[order]
    pos = np.searchsorted(keys, wanted)
    switched[pos] += 1
    branch[pos] = np.where(switched[pos] >= 2, EITHER, target)
    return keys, branch, switched
