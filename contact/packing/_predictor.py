r"""FIRE predictor of a load step in a die: its rearrangements by damped dynamics (Ch. 1.2).

For spheres of one material the jamming energy of :mod:`._jamming` is the Hertz energy of
Eqs 1.1-1.2 up to a constant factor (pair :math:`E^* = E/2(1-\nu^2)`, rigid wall twice that),
so its minimiser is the Hertz equilibrium.  FIRE (compiled) finds it through the rearrangements
of a load step far more cheaply than Newton iterations, whose trust region must follow every
change of the contact network; the Newton iterations then polish the state it hands over
(:mod:`._hertz`, :mod:`._nonlocal`).

With the approaches shifted by held nonlocal displacements :math:`s_c` (the conservative
problem of the nonlocal fixed point, :mod:`._nonlocal`) FIRE minimises the shifted overlaps,
the energy of the one-term law at :math:`\gamma_c + s_c`.  With shifts that follow the state
(:class:`_FollowedShifts`) it is damped dynamics of the nonlocal law itself: the shifts are
moved towards :math:`\gamma_\mathrm{NL}(\mathbf{P})` of Eq. 2.17 every few steps, and the
dynamics settles where both the forces and the shifts are at rest, the nonlocal equilibrium.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._contacts import (
    Contacts,
    contact_key,
    detect_contacts,
    law_at,
    lookup,
    nonlocal_sum,
    refresh_geometry,
)
from ._jamming import relax
from ._model import CylindricalDie, Plane, Spheres
from ._options import SolverOptions
from ._system import TOUCH, StepSystem, by_key, force_balance, relative_residual

__all__: list[str] = []


def die_geometry(walls: list) -> tuple[float, float] | None:
    """(die radius, punch height) if ``walls`` are those of :func:`._die.die_walls`."""
    if len(walls) != 3:
        return None
    bottom, top, die = walls
    if not (isinstance(bottom, Plane) and isinstance(top, Plane)):
        return None
    if not isinstance(die, CylindricalDie) or np.any(die.centre != 0.0):
        return None
    up = np.array([0.0, 0.0, 1.0])
    if not (np.allclose(bottom.normal, up) and np.allclose(top.normal, -up)):
        return None
    if bottom.point[2] != 0.0:
        return None
    return float(die.radius), float(top.point[2])


def fire_predictor(
    system: StepSystem,
    x: NDArray,
    contacts: Contacts,
    tol: float,
    *,
    options: SolverOptions,
    start_tol: float | None = None,
    coupled: StepSystem | None = None,
    follow_tol: float | None = None,
    fire_tol: float | None = None,
):
    r"""Relax a Hertz step in a die by FIRE before Newton (the rearrangements of the step).

    FIRE stops at ``fire_tol`` (default ``options.fire_tol``) of the mean contact force, once
    no contact is closed by more than :data:`._system.TOUCH` of the smallest radius (the walls
    leave the packing unloaded) or after ``options.fire_steps``, and the Newton iterations
    converge from there.  Other walls, mixtures, a plastic law, a ``tol`` not below
    ``options.fire_tol`` or a start already within ``start_tol`` (default
    ``options.fire_tol``) are returned unchanged.

    With a held shift of the approaches (the nonlocal fixed point) FIRE minimises the shifted
    overlaps, the same energy of the one-term law; with curvature terms that is the predictor
    only, and Newton converges to the *n*-term equilibrium.  Given the nonlocal system
    ``coupled``, the shifts follow the state (:class:`_FollowedShifts`): damped dynamics of the
    nonlocal law, for at most ``options.follow_steps`` FIRE steps.  They stop once the
    contact-law residual is within ``follow_tol`` (default ``options.follow_tol[0]``: the
    rearrangements are found; Newton converges from there), or at rest.
    """
    start_tol = options.fire_tol if start_tol is None else start_tol
    fire_tol = options.fire_tol if fire_tol is None else fire_tol
    follow_tol = options.follow_tol[0] if follow_tol is None else follow_tol
    s = system.spheres
    geometry = die_geometry(system.walls)
    # the compiled FIRE forces are Hertz's; a plastic law's steps have their own FIRE on the
    # branch forces (:mod:`._fire_plastic`, run by :class:`._plastic.PlasticSteps`)
    plastic = system.plastic is not None
    if geometry is None or plastic or np.ptp(s.E) != 0.0 or np.ptp(s.nu) != 0.0:
        return x, contacts
    if tol >= options.fire_tol:
        return x, contacts
    out = system.evaluate(x, None, contacts)
    start = relative_residual(out.r, None, out.P)
    if coupled is not None:
        full = coupled.evaluate(x, out.P, contacts)
        start = max(start, relative_residual(np.zeros(1), full.r_law, out.P))
    if start <= start_tol:
        return x, contacts
    R_min = float(s.radius.min())
    if coupled is None:
        shift = None if system.shift is None else _die_shift(system.shift, len(s))
    else:
        shift = _FollowedShifts(coupled, system, options, follow_tol)
    y, _ = relax(
        x,
        s.radius,
        *geometry,
        f_tol=1e-14 * R_min,
        rel_tol=fire_tol,
        max_steps=options.fire_steps if coupled is None else options.follow_steps,
        zero=TOUCH * R_min,
        shift=shift,
        follow=coupled is not None,
    )
    contacts = system.contacts(y)
    if coupled is not None:
        shift.store()
        # hold the nonlocal displacements of the forces FIRE settled with
        P = _hertz_force(contacts.gamma + system.shift_on(contacts), contacts)
        system.set_shift(contacts, coupled.nonlocal_displacement(contacts, P))
    return y, contacts


def _hertz_force(gamma: NDArray, contacts: Contacts, on: NDArray | slice = slice(None)) -> NDArray:
    r"""One-term (Hertz) force :math:`P_1 = \tfrac43 E^*\mathbb{A}_1 a^3`,
    :math:`\gamma = \mathbb{A}_1 a^2` (Eqs 2.25-2.35 with *n* = 1), the force of FIRE's
    overlaps, of contacts ``on`` (``gamma`` given there)."""
    A1 = contacts.coeffs[on, 0]
    return 4.0 / 3.0 * contacts.E_star[on] * A1 * (np.maximum(gamma, 0.0) / A1) ** 1.5


def _hertz_approach(P: NDArray, contacts: Contacts, on: NDArray | slice = slice(None)) -> NDArray:
    """Approach at which the one-term law gives the force ``P`` of contacts ``on`` (given
    there; :func:`_hertz_force`)."""
    A1 = contacts.coeffs[on, 0]
    return A1 * np.cbrt((0.75 * P / (contacts.E_star[on] * A1)) ** 2)


class _FollowedShifts:
    r"""Shifts for :func:`._jamming.relax` that follow the state (damped nonlocal dynamics).

    FIRE applies the one-term force :math:`P_c = P_1(\gamma_c + s_c)` of the shifts
    :math:`s_c`.  Each update computes the nonlocal displacements of those forces,
    :math:`\gamma_{\mathrm{NL},c}(\mathbf{P})` (Eq. 2.17), and moves the shifts by
    ``options.follow_mixing`` towards those at which the one-term law gives the force of the
    *n*-term law, :math:`P_1(\gamma_c + s_c) = P_n(\gamma_c + \gamma_{\mathrm{NL},c})`, so
    that at rest the forces are those of the nonlocal *n*-term law in balance.  (For *n* = 1,
    :math:`s_c = \gamma_{\mathrm{NL},c}`; an open contact gets :math:`s_c =
    \gamma_{\mathrm{NL},c}` too.)  The change reported is the contact-law residual
    :math:`\max_c|P_c - P_n(\gamma_c + \gamma_{\mathrm{NL},c})|` relative to the mean force
    (:func:`._system.relative_residual`); it sets the FIRE steps to the next update
    (:class:`_UpdateInterval`).  The dynamics stops (0 steps) once both this residual and that
    of the force balance of the one-term forces are within ``follow_tol``.

    The contacts are those of FIRE's Verlet list and every particle's contacts with the three
    walls, a structure kept until the list is rebuilt (the shifts are then carried over by
    contact key); an update refreshes only their geometry (compiled), cheaper than a fresh
    contact detection, and updates the contacts within the solver's margin
    (:math:`\gamma_c > -` ``held.margin``, those the solver's own contact detection lists);
    farther ones keep their shifts and carry no force.  The shifts start from those held in
    ``held`` and are stored back there by :meth:`store`.
    """

    def __init__(
        self,
        coupled: StepSystem,
        held: StepSystem,
        options: SolverOptions,
        follow_tol: float | None = None,
    ):
        self.coupled, self.held = coupled, held
        self.follow_tol = options.follow_tol[0] if follow_tol is None else follow_tol
        self.mixing = options.follow_mixing
        self.interval = _UpdateInterval(options)
        self.verlet = None  # FIRE's candidate pairs the contacts were built on
        self.contacts: Contacts | None = None
        self.s = np.zeros(0)

    def __call__(self, x: NDArray, i: NDArray, j: NDArray):
        held = self.held
        s = held.spheres
        n = len(s)
        if self.verlet is None or self.verlet[0] is not i or self.verlet[1] is not j:
            # the die walls of every particle: bottom, top, die (order of die_walls)
            contacts = detect_contacts(
                Spheres(x, s.radius, s.E, s.nu), held.walls, held.law.terms, np.inf, (i, j)
            )
            if self.contacts is None:
                self.s = held.shift_on(contacts)
            else:
                self.s = by_key(self.contacts.key, self.s, contacts.key)
            self.verlet, self.contacts = (i, j), contacts
        else:
            contacts = self.contacts
            refresh_geometry(contacts, x, s.radius, held.walls)
        # the contacts within the solver's margin (the others keep their shifts)
        near = np.flatnonzero(contacts.gamma > -held.margin)
        gamma = contacts.gamma[near]
        P = np.zeros(len(contacts))
        P[near] = _hertz_force(gamma + self.s[near], contacts, near)
        gamma_eff = gamma + nonlocal_sum(contacts, P, s, near)[near]
        Pn = np.zeros(near.size)
        on = np.flatnonzero(gamma_eff > 0.0)
        c_on = near[on]
        Pn[on] = law_at(gamma_eff[on], contacts.coeffs[c_on], contacts.E_star[c_on])[1]
        target = gamma_eff.copy()
        loaded = on[Pn[on] > 0.0]
        target[loaded] = _hertz_approach(Pn[loaded], contacts, near[loaded])
        self.s[near] += self.mixing * (target - gamma - self.s[near])
        change = relative_residual(np.zeros(1), P[near] - Pn, P)
        steps = self.interval.after(change)
        settled = change <= self.follow_tol
        if settled:  # and FIRE's forces, those of the one-term law, in balance
            r = force_balance(contacts, P, None, n, jacobian=False)[0]
            settled = relative_residual(r, None, P) <= self.follow_tol
        m = i.shape[0]
        walls = self.s[m:].reshape(3, n)
        ws = np.ascontiguousarray(walls[[2, 0, 1]].T)  # relax orders them die, bottom, top
        return self.s[:m], ws, change, 0 if settled else steps

    def store(self) -> None:
        """Hold the followed shifts in ``held`` (keyed by contact)."""
        if self.contacts is not None:
            self.held.set_shift(self.contacts, self.s)


class _UpdateInterval:
    """FIRE steps between updates of the followed shifts (:class:`_FollowedShifts`).

    They start at ``options.follow_interval`` and halve, down to
    ``options.follow_interval_min``, whenever ``options.follow_patience`` updates have not
    lowered the smallest residual seen by a tenth: the lag of the shifts between updates
    drives an oscillation that a shorter lag damps.
    """

    def __init__(self, options: SolverOptions):
        self.steps, self.smallest, self.since = options.follow_interval, np.inf, 0
        self.patience, self.shortest = options.follow_patience, options.follow_interval_min

    def after(self, change: float) -> int:
        """The steps to the next update, after an update with contact-law residual ``change``."""
        self.since += 1
        if change < 0.9 * self.smallest:
            self.smallest, self.since = change, 0
        elif self.since >= self.patience and self.steps > self.shortest:
            self.steps, self.since = max(self.shortest, self.steps // 2), 0
        return self.steps


def _die_shift(shift: tuple[NDArray, NDArray], n: int):
    """The held shifts as :func:`._jamming.relax` takes them: per candidate pair and per wall.

    The walls are those of :func:`._die.die_walls` (bottom punch 0, top punch 1, die 2);
    ``relax`` orders them die, bottom, top.
    """
    keys, values = shift
    k = np.arange(n)

    def overlaps(i, j):
        walls = [lookup(keys, values, contact_key(k, -1 - w)) for w in (2, 0, 1)]
        return lookup(keys, values, contact_key(i, j)), np.column_stack(walls)

    return overlaps
