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
by the trapezoidal rule over the accepted sub-steps, :math:`\sum \frac12(F_a + F_b)(t_b -
t_a)` with the generalised force *F* conjugate to the load parameter *t*, so the balance holds
to that rule's error, second order in the sub-step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ._fire_plastic import relax_branches
from ._history import EITHER, ELASTIC_BRANCH, LOADING, BranchLaw, ContactHistories
from ._model import ContactLaw, Spheres
from ._options import SolverOptions
from ._predictor import _die_geometry
from ._solver import solve_step
from ._system import StepResult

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
    ):
        self.histories = ContactHistories(law, spheres)
        self.load_force = load_force
        self.max_passes = int(max_passes)
        self.work = 0.0
        self.elastic_start = False
        self._force = None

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
        geometry = _die_geometry(walls)
        options = kwargs.get("options", SolverOptions())
        if geometry is not None and options.plastic_fire:
            # FIRE on the branch forces finds the rearrangements; its state sets the branches
            y, fire_steps, _ = relax_branches(
                spheres.position,
                spheres.radius,
                *geometry,
                histories,
                rel_tol=options.fire_tol,
                max_steps=options.fire_steps,
            )
            start = Spheres(y, spheres.radius, spheres.E, spheres.nu)
            above = histories.approach_at(y, *geometry) >= histories.history.delta_max
            branch = np.where(above, LOADING, ELASTIC_BRANCH)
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
        new, state = histories.updated(result.contacts, result.contacts.gamma)
        result.history = new
        result.state = state
        result.elastic_energy = histories.elastic_energy(result.contacts)
        result.plastic_work = new.plastic_work()
        result.passes, result.conflicts = passes, conflicts
        result.fire_steps = fire_steps
        return result

    def accept(self, result: StepResult, t_old: float, t_new: float) -> None:
        """Commit the histories of an accepted step and add the work of the walls."""
        self.histories = result.history
        if self.load_force is not None:
            force = float(self.load_force(result))
            if self._force is not None:
                self.work += 0.5 * (self._force + force) * (t_new - t_old)
            self._force = force
        result.work = self.work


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
