r"""Histories of elasto-plastic contacts in a packing, and the law of a step's frozen branches.

A contact of a plastic law (:class:`contact.PlasticContactLaw`) loads along its loading law
above the largest approach it has reached and unloads and reloads elastically below it
(Mesarovic & Johnson 2000; ``docs/packing-solver.md``).  :class:`ContactHistories` keeps that
history for every contact that has ever carried load, keyed by the contact's pair of bodies
(particle *i* and particle *j*, or particle *i* and a wall: :attr:`._contacts.Contacts.key`),
so that a contact that opens, leaves the candidate list and closes again keeps it.

Within a load step each contact is frozen on one branch (:class:`BranchLaw`): the loading law
:math:`P_\mathrm{L}(\gamma)` or the elastic branch of its history.  The contact force is then a
function of the approach alone, and the step is the minimisation of the energy

.. math:: U = \sum_c W_c(\gamma_c),\qquad
          W_c = \begin{cases} \int_0^{\gamma} P_\mathrm{L}\,\mathrm{d}\gamma'
          - \int_0^{\gamma_\mathrm{max}} P_\mathrm{L}\,\mathrm{d}\gamma'
          + \tfrac25 P_\mathrm{max} h_e & \text{loading} \\
          \tfrac25 P\,(\gamma - \gamma_p) & \text{elastic} \end{cases}

(the two equal at :math:`\gamma_\mathrm{max}`, where the forces meet), solved by the Hertz
machinery of :mod:`._hertz`.  The laws are those of the equal pair
(:func:`contact.equivalent_pair`: radius :math:`2R_1R_2/(R_1+R_2)`, or *R* and
:math:`\gamma = 2\delta` for a wall); in the contact's own variables the stiffness is the
factor times :math:`\mathrm{d}P/\mathrm{d}\gamma` and the energies are the pair's over the
factor.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from contact import ContactError, ContactHistory, PlasticContactLaw, equivalent_pair

from ._contacts import Contacts
from ._fire_plastic import loading_table
from ._model import ContactLaw, Spheres

__all__ = ["EITHER", "ELASTIC_BRANCH", "LOADING", "BranchLaw", "ContactHistories"]

#: Frozen branch of a contact within a step: the loading law, the elastic (unloading and
#: reloading) branch of its history, or whichever :math:`\gamma` gives (the kink, for a
#: contact that would otherwise switch back and forth between the two).
LOADING, ELASTIC_BRANCH, EITHER = 1, 2, 3


class ContactHistories:
    """Histories of the contacts of a packing, keyed by contact (immutable: updates copy).

    Parameters
    ----------
    law : ContactLaw
        A plastic law (``law.plastic``).
    spheres : Spheres
        The particles; one material (equal E and nu), the radii of the pairs from theirs.

    Attributes
    ----------
    law : PlasticContactLaw
        The contact law, set up for R = 1 (each contact takes its pair radius).
    keys : (K,) int64 ndarray
        Sorted keys of the contacts with a history.
    history : ContactHistory
        Their histories, in the equal pair's variables.
    R_pair, factor : (K,) ndarrays
        Pair radius (mm) and :math:`\\gamma/\\gamma_\\mathrm{contact}` of each (2 for walls).
    loading : (K,) bool ndarray
        Whether the contact was on its loading law at the end of the last accepted step (the
        first guess of its branch in the next one).
    fire_table : (n, 2) ndarray
        The unit loading law tabulated for the FIRE predictor
        (:func:`._fire_plastic.loading_table`).
    """

    def __init__(self, law: ContactLaw, spheres: Spheres):
        if not law.plastic:
            raise ContactError(f"ContactHistories: {law.kind!r} is not a plastic law")
        if np.ptp(spheres.E) != 0.0 or np.ptp(spheres.nu) != 0.0:
            raise ContactError("Spheres: the plastic laws need spheres of one material")
        self.law = PlasticContactLaw(
            law.kind, float(spheres.E[0]), float(spheres.nu[0]), law.sigma_y, 1.0, law.loading
        )
        self.radius = spheres.radius
        self.fire_table = loading_table(self.law)
        self.keys = np.zeros(0, np.int64)
        self.history = ContactHistory.empty(0)
        self.R_pair = np.zeros(0)
        self.factor = np.zeros(0)
        self.loading = np.zeros(0, bool)

    def pair_of(self, contacts: Contacts) -> tuple[NDArray, NDArray]:
        """Pair radius (mm) and approach factor of ``contacts`` (``equivalent_pair``)."""
        other = np.where(contacts.j >= 0, self.radius[np.maximum(contacts.j, 0)], np.inf)
        return equivalent_pair(self.radius[contacts.i], other)

    def on(self, contacts: Contacts) -> tuple[ContactHistory, NDArray, NDArray]:
        """History (empty for new contacts), loading flag and index of ``contacts`` in the store
        (-1 where they have none)."""
        C = len(contacts)
        if self.keys.size == 0:
            return ContactHistory.empty(C), np.ones(C, bool), np.full(C, -1)
        pos = np.clip(np.searchsorted(self.keys, contacts.key), 0, self.keys.size - 1)
        found = self.keys[pos] == contacts.key
        index = np.where(found, pos, -1)
        h = self.history
        history = ContactHistory(
            *(np.where(found, v[pos], 0.0) for v in (h.delta_max, h.force_max, h.radius_max))
        )
        loading = np.where(found, self.loading[pos], True)
        return history, loading, index

    def updated(self, contacts: Contacts, gamma: NDArray) -> tuple[ContactHistories, NDArray]:
        """The store after ``contacts`` reach approaches ``gamma`` (contact variables, mm), and
        their states (:data:`contact.plastic_contact.STATES`).  Contacts of the store not in
        ``contacts`` keep their histories."""
        history, _, index = self.on(contacts)
        R, f = self.pair_of(contacts)
        response = self.law.with_radius(R).force(f * gamma, history)
        new = response.history
        grew = new.delta_max > history.delta_max
        out = ContactHistories.__new__(ContactHistories)
        out.law, out.radius, out.fire_table = self.law, self.radius, self.fire_table
        # contacts that reached new maxima are on their loading law; keep the others' records
        keep = np.ones(self.keys.size, bool)
        keep[index[index >= 0]] = False
        fresh = (index >= 0) | (new.delta_max > 0.0)
        keys = np.concatenate([self.keys[keep], contacts.key[fresh]])
        order = np.argsort(keys)
        h = self.history

        def join(old, now):
            return np.concatenate([old[keep], now[fresh]])[order]

        out.keys = keys[order]
        out.history = ContactHistory(
            join(h.delta_max, new.delta_max),
            join(h.force_max, new.force_max),
            join(h.radius_max, new.radius_max),
        )
        out.R_pair = join(self.R_pair, R)
        out.factor = join(self.factor, f)
        out.loading = join(self.loading, grew)
        return out, response.state

    def approach_at(self, x: NDArray, die_radius: float, height: float) -> NDArray:
        """Approach of every stored contact at centres ``x`` ((N, 3), mm) in a die, mm, in the
        pair's variables (``factor`` times the contact's); the walls are those of
        :func:`._die.die_walls` with the top punch at ``height``."""
        i = self.keys >> 32
        other = (self.keys & ((1 << 32) - 1)) - (1 << 31)
        R = self.radius
        j = np.maximum(other, 0)
        gap = R[i] + R[j] - np.linalg.norm(x[j] - x[i], axis=1)
        wall = -1 - other
        z, r = x[i, 2], np.hypot(x[i, 0], x[i, 1])
        gap = np.where(wall == 0, R[i] - z, gap)
        gap = np.where(wall == 1, z + R[i] - height, gap)
        gap = np.where(wall == 2, R[i] + r - die_radius, gap)
        return self.factor * gap

    @property
    def recovery(self) -> NDArray:
        r"""Elastic recovery :math:`h_e = \gamma_\mathrm{max} - \gamma_p` of every stored
        history, mm (pair variables; :class:`contact.PlasticContactLaw`)."""
        return self.law._recovery(self.history)

    def plastic_work(self) -> float:
        """Plastic work dissipated by all contacts so far, N mm (what the law gives: near the
        zero porosity limit of DC and HC it can decrease, see ``docs/packing-solver.md``)."""
        if self.keys.size == 0:
            return 0.0
        work = self.law.with_radius(self.R_pair).plastic_work(self.history)
        return float(np.sum(work / self.factor))

    def elastic_energy(self, contacts: Contacts) -> float:
        """Elastic energy stored in ``contacts`` at their approaches, N mm."""
        history, _, _ = self.on(contacts)
        R, f = self.pair_of(contacts)
        W = self.law.with_radius(R).elastic_energy(f * contacts.gamma, history)
        return float(np.sum(W / f))


class BranchLaw:
    """Force, stiffness, radius and energy of contacts frozen on their branches for a step.

    Parameters
    ----------
    histories : ContactHistories
        Histories at the start of the step (not changed within it).
    keys : (B,) int64 ndarray
        Sorted keys of the contacts whose branch is set.
    branch : (B,) int ndarray
        :data:`LOADING`, :data:`ELASTIC_BRANCH` or :data:`EITHER`.  A contact not listed is on
        its loading law if it has never been loaded, on its elastic branch otherwise.
    """

    def __init__(self, histories: ContactHistories, keys: NDArray, branch: NDArray):
        self.histories = histories
        self.keys = np.asarray(keys, np.int64)
        self.branch = np.asarray(branch, np.int64)

    @property
    def virgin(self) -> bool:
        """Whether no contact has been loaded before this step."""
        return self.histories.keys.size == 0

    def branch_of(self, contacts: Contacts, history: ContactHistory) -> NDArray:
        """Frozen branch of every contact (see the class docstring for the default)."""
        default = np.where(history.delta_max > 0.0, ELASTIC_BRANCH, LOADING)
        if self.keys.size == 0:
            return default
        pos = np.clip(np.searchsorted(self.keys, contacts.key), 0, self.keys.size - 1)
        return np.where(self.keys[pos] == contacts.key, self.branch[pos], default)

    def evaluate(self, gamma: NDArray, contacts: Contacts):
        r"""``(a, P, k, W)`` of ``contacts`` at approaches ``gamma`` (contact variables).

        Radius (mm), force (N), stiffness :math:`\mathrm{d}P/\mathrm{d}\gamma_\mathrm{contact}`
        (N/mm) and energy (N mm) of the branch each contact is frozen on (module docstring).
        """
        histories = self.histories
        history, _, _ = histories.on(contacts)
        R, f = histories.pair_of(contacts)
        law = histories.law.with_radius(R)
        g = f * gamma
        branch = self.branch_of(contacts, history)
        branch = np.where(
            branch == EITHER,
            np.where(g >= history.delta_max, LOADING, ELASTIC_BRANCH),
            branch,
        )
        P_L, k_L, a_L, _ = law.loading_curve(g)
        W_L = law.loading_work(g)
        g_p, _ = law.unloading_parameters(history)
        h_e = history.delta_max - g_p
        loaded = history.delta_max > 0.0
        # the loading branch, its energy matched to the elastic one at the maximum
        W_top = law.loading_work(history.delta_max)
        offset = np.where(loaded, 0.4 * history.force_max * h_e - W_top, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(loaded, np.maximum(g - g_p, 0.0) / h_e, 0.0)
            P_e = history.force_max * x**1.5
            k_e = np.where(loaded, 1.5 * history.force_max * np.sqrt(x) / h_e, 0.0)
        a_e = history.radius_max * np.sqrt(x)
        W_e = 0.4 * P_e * np.maximum(g - g_p, 0.0)
        on_load = branch == LOADING
        P = np.where(on_load, P_L, P_e)
        k = np.where(on_load, k_L, k_e) * f
        a = np.where(on_load, a_L, a_e)
        W = np.where(on_load, W_L + offset, W_e) / f
        return a, P, k, W
