r"""Residual and Jacobian of one load step at fixed walls (thesis Ch. 1.2; Eqs 1.1-1.5, 2.17).

Unknowns are the particle centres :math:`\mathbf{x}` and, for the nonlocal law, the contact
forces :math:`P_c`, which depend on each other through :math:`\gamma_\mathrm{NL}` (Eq. 2.17).
The equations are the force balance of every particle and, for the nonlocal law, the contact
law of every contact:

.. math:: \mathbf{r}_k = -\sum_{c \ni k} P_c\,\mathbf{n}^k_c = \mathbf{0},\qquad
          g_c = P_c - P_n\Big(\gamma_c(\mathbf{x})
          + \sum_{o} \frac{P_o}{n^\mathrm{NL}(\theta_{co}(\mathbf{x}))}\Big) = 0

(for Hertz :math:`P_c = P_n(\gamma_c)` is substituted and only :math:`\mathbf{r}` remains;
:math:`P_n` is the *n*-term law of Eqs 2.19-2.35, :math:`1/n^\mathrm{NL}` the compliance of
Eq. 2.18).  :class:`StepSystem` assembles them with their analytic sparse Jacobian: the normal
stiffness :math:`k_c = \mathrm{d}P/\mathrm{d}\gamma = 2E^*a` of every contact, the geometric
term :math:`(P_c/d_c)(\mathbf{I} - \mathbf{n}\otimes\mathbf{n})` of its turning normal and,
for the nonlocal law, the derivatives of Eq. 2.17 in the forces and the angles.  For a
conservative law (Hertz, or the *n*-term law with the nonlocal displacements held as shifts of
the approaches) it also evaluates the elastic energy :math:`U = \sum_c W_c` whose gradient is
:math:`-\mathbf{r}` (:func:`contact.curvature.contact_energy`; :math:`\tfrac25 P_c\gamma_c`
for one term).  A plastic law with its contacts frozen on a branch for the step
(:class:`._history.BranchLaw`, set as ``StepSystem.plastic``) supplies force, stiffness and
energy per contact in the same way.

Rattlers (particles without a closed contact) make the Jacobian singular; :func:`rattler_mask`
finds them.  When the walls leave the packing without load (no contact closed by more than
:data:`TOUCH` of the smallest radius, :func:`is_unloaded`), a step ends in the zero-force state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from contact.curvature import contact_energy

from ._contacts import (
    CYLINDER,
    PAIR,
    Contacts,
    candidate_pairs,
    compliance_and_slope,
    detect_contacts,
    evaluate_law,
    lookup,
    nonlocal_sum,
    triplets,
)
from ._linear import LinearSolver
from ._model import ContactLaw, Spheres

__all__ = ["Evaluation", "Iterate", "StepResult", "relative_residual"]

TOUCH = 1e-8
"""Overlap, relative to the smallest radius, below which a contact carries no load."""


@dataclass
class StepResult:
    r"""Converged (or last) state of one load step.

    Attributes
    ----------
    position : (N, 3) ndarray
        Particle centres, mm.
    contacts : Contacts
        Candidate contacts at ``position``.
    force : (C,) ndarray
        Contact forces, N.
    radius : (C,) ndarray
        Reference contact radii *a*, mm.
    gamma_eff : (C,) ndarray
        :math:`\\gamma + \\gamma_\\mathrm{NL}`, mm.
    residual : float
        Relative residual, see :func:`relative_residual`.
    iterations : int
    converged : bool
    state : (C,) int ndarray or None
        State of every contact of a plastic law (:data:`contact.plastic_contact.STATES`).
    history : ContactHistories or None
        Contact histories after this state (plastic laws, :mod:`._history`).
    elastic_energy, plastic_work : float
        Elastic energy stored in the contacts and plastic work dissipated so far, N mm
        (plastic laws; ``nan`` otherwise).
    work : float
        Work done by the walls since the start of the programme, N mm (plastic laws, set by
        the loading programme; ``nan`` otherwise).
    passes : int
        Active-set passes of a plastic step (:mod:`._plastic`).
    conflicts : int
        Contacts of a plastic step left at the kink of their law after switching back and
        forth between loading and elastic branches.
    """

    position: NDArray
    contacts: Contacts
    force: NDArray
    radius: NDArray
    gamma_eff: NDArray
    residual: float
    iterations: int
    converged: bool
    unloaded: bool = False
    pairs: tuple | None = field(default=None, repr=False)
    anchor: NDArray | None = field(default=None, repr=False)
    linear_solver: LinearSolver | None = field(default=None, repr=False)
    state: NDArray | None = None
    history: object | None = field(default=None, repr=False)
    elastic_energy: float = np.nan
    plastic_work: float = np.nan
    work: float = np.nan
    passes: int = 0
    conflicts: int = 0

    @classmethod
    def zero_force(cls, position, contacts, iterations, system, linear_solver) -> StepResult:
        """The converged state of a step whose walls have left the packing without load:
        every force exactly zero at ``position`` (``unloaded``)."""
        C = len(contacts)
        return cls(
            position=position,
            contacts=contacts,
            force=np.zeros(C),
            radius=np.zeros(C),
            gamma_eff=contacts.gamma.copy(),
            residual=0.0,
            iterations=iterations,
            converged=True,
            unloaded=True,
            pairs=system.pairs,
            anchor=system.anchor,
            linear_solver=linear_solver,
        )


class Evaluation(NamedTuple):
    r"""Residual of one state (:meth:`StepSystem.evaluate`).

    Attributes
    ----------
    r : (3N,) or (3N + C,) ndarray
        Force balance (N), followed by the contact-law residual for the nonlocal law.
    r_law : (C,) ndarray or None
        Contact-law residual :math:`g` of the nonlocal law, N (``None`` for Hertz).
    P : (C,) ndarray
        Contact forces, N (the unknowns for the nonlocal law, the law's otherwise).
    a : (C,) ndarray
        Contact radii of the law at ``gamma_eff``, mm.
    gamma_eff : (C,) ndarray
        :math:`\gamma + \gamma_\mathrm{NL}` (or the held shift), mm.
    k : (C,) ndarray
        Normal stiffness :math:`\mathrm{d}P_n/\mathrm{d}\gamma` at ``gamma_eff``, N/mm.
    J : sparse matrix or None
        :math:`\partial\mathbf{r}/\partial(\mathbf{x}, \mathbf{P})` (with ``jacobian``).
    U : float or None
        Elastic energy of a conservative law, N mm (with ``energy``).
    """

    r: NDArray
    r_law: NDArray | None
    P: NDArray
    a: NDArray
    gamma_eff: NDArray
    k: NDArray
    J: sp.csc_matrix | None = None
    U: float | None = None


class Iterate(NamedTuple):
    """State reached by one stage of a step's solve."""

    x: NDArray
    contacts: Contacts
    out: Evaluation
    residual: float
    iterations: int
    unloaded: bool


def _endpoints(contacts: Contacts):
    """(contact, body, other body or -1, sign) for every particle end of every contact."""
    c = np.arange(len(contacts))
    pair = contacts.kind == PAIR
    cp = c[pair]
    ec = np.concatenate([c, cp])
    ek = np.concatenate([contacts.i, contacts.j[pair]])
    eo = np.concatenate([np.where(pair, contacts.j, -1), contacts.i[pair]])
    es = np.concatenate([np.ones(c.size), -np.ones(cp.size)])
    return ec, ek, eo, es


def _blocks(rb, cb, B, shape):
    """COO triplets of 3x3 blocks ``B[m]`` at block row ``rb[m]``, block column ``cb[m]``."""
    a = np.arange(3)
    rows = (3 * rb[:, None, None] + a[None, :, None]) + 0 * a[None, None, :]
    cols = (3 * cb[:, None, None] + a[None, None, :]) + 0 * a[None, :, None]
    return rows.ravel(), cols.ravel(), B.ravel()


def force_balance(
    contacts: Contacts,
    P: NDArray,
    k_stiff: NDArray | None,
    n_bodies: int,
    geometric: bool | str = True,
    jacobian: bool = True,
):
    """Residual of the force balance and its Jacobian blocks (positions; forces if nonlocal).

    ``geometric``: True for the consistent Jacobian, False without the geometric term of the
    pairs, ``"psd"`` with that term of the opposite sign.  Without ``jacobian`` the blocks are
    ``None``.
    """
    ec, ek, eo, es = _endpoints(contacts)
    n = contacts.n[ec]
    push = -(P[ec] * es)[:, None] * n
    r = np.column_stack([np.bincount(ek, push[:, a], minlength=n_bodies) for a in range(3)])
    if not jacobian:
        return r.ravel(), None, (ec, ek, es, n)
    nn = n[:, :, None] * n[:, None, :]
    kind = contacts.kind[ec]
    d = contacts.d[ec]
    eye = np.eye(3)
    proj = np.where(kind[:, None, None] == CYLINDER, np.diag([1.0, 1.0, 0.0]), eye)
    with np.errstate(divide="ignore", invalid="ignore"):
        geo = np.where(np.isfinite(d)[:, None, None], (P[ec] / d)[:, None, None] * (proj - nn), 0)
    # -P dn^k/dx: +P(I-nn)/d on (k, k) and -P(I-nn)/d on (k, other) for a pair; the die
    # normal turns the other way, -P(P2-nn)/rho on (k, k).
    sign_kk = np.where(kind == CYLINDER, -1.0, 1.0)[:, None, None]
    if geometric == "psd":
        # the pair term with the opposite sign: k n(x)n + (P/d)(I - n(x)n), positive
        # semi-definite (the preconditioner of the trust-region Newton method, :mod:`._trust`)
        geo = np.where((kind == PAIR)[:, None, None], -geo, geo)
    elif not geometric:
        # keep the die-wall term: it is positive semi-definite, unlike that of a pair
        geo = np.where((kind == CYLINDER)[:, None, None], geo, 0.0)
    B_kk = sign_kk * geo
    B_ko = -geo
    if k_stiff is not None:
        B_kk = B_kk - k_stiff[ec][:, None, None] * nn
        B_ko = B_ko + k_stiff[ec][:, None, None] * nn
    has_other = eo >= 0
    rb = np.concatenate([ek, ek[has_other]])
    cb = np.concatenate([ek, eo[has_other]])
    B = np.concatenate([B_kk, B_ko[has_other]])
    return r.ravel(), _blocks(rb, cb, B, None), (ec, ek, es, n)


def _normal_derivative_terms(contacts: Contacts, t, v_c, v_o):
    """Bodies and vectors of :math:`\\partial\\cos\\theta/\\partial\\mathbf{x}` for triplets ``t``.

    ``v_c`` = :math:`n^k_o - \\cos\\theta\\,n^k_c` and ``v_o`` likewise with the roles swapped.
    """
    bodies, vectors, which = [], [], []
    for cc, v in ((t.c, v_c), (t.o, v_o)):
        kind = contacts.kind[cc]
        d = contacts.d[cc]
        other = np.where(contacts.i[cc] == t.k, contacts.j[cc], contacts.i[cc])
        pair = kind == PAIR
        cyl = kind == CYLINDER
        with np.errstate(divide="ignore", invalid="ignore"):
            w = v / d[:, None]
        w_cyl = w.copy()
        w_cyl[:, 2] = 0.0
        idx = np.flatnonzero(pair)
        bodies += [other[idx], t.k[idx]]
        vectors += [w[idx], -w[idx]]
        which += [idx, idx]
        idx = np.flatnonzero(cyl)
        bodies.append(t.k[idx])
        vectors.append(w_cyl[idx])
        which.append(idx)
    return np.concatenate(which), np.concatenate(bodies), np.concatenate(vectors)


def relative_residual(r_force: NDArray, r_law: NDArray | None, P: NDArray) -> float:
    r"""Largest force residual relative to the mean contact force.

    Parameters
    ----------
    r_force : (3N,) ndarray
        Net force on every particle, N.
    r_law : (C,) ndarray or None
        Residual of the nonlocal contact law, N.
    P : (C,) ndarray
        Contact forces, N.

    Returns
    -------
    float
        :math:`\max(\|\mathbf{r}\|_\infty, \|g\|_\infty) / \bar P` with :math:`\bar P` the mean
        of the positive contact forces; 0 without any force.
    """
    worst = np.max(np.abs(r_force), initial=0.0)
    if r_law is not None:
        worst = max(worst, np.max(np.abs(r_law), initial=0.0))
    positive = P[P > 0]
    if positive.size == 0:
        return 0.0 if worst == 0.0 else np.inf
    return float(worst / positive.mean())


class StepSystem:
    """Residual and Jacobian of one load step at fixed walls."""

    def __init__(self, spheres: Spheres, walls: list, law: ContactLaw, margin: float):
        self.spheres = spheres
        self.walls = walls
        self.law = law
        self.margin = margin
        self.N = len(spheres)
        self.pairs = None
        self.anchor = None
        self.shift: tuple[NDArray, NDArray] | None = None
        # the frozen branches of a plastic law (:class:`._history.BranchLaw`), set per pass
        self.plastic = None

    def set_shift(self, contacts: Contacts, shift: NDArray) -> None:
        """Hold the approaches of ``contacts`` shifted by ``shift`` (mm), keyed by contact."""
        keys = contacts.key
        order = np.argsort(keys)
        self.shift = (keys[order], np.asarray(shift, dtype=float)[order])

    def shift_on(self, contacts: Contacts) -> NDArray:
        """The held shift on ``contacts`` (0 for contacts it does not know, or without one)."""
        if self.shift is None:
            return np.zeros(len(contacts))
        return lookup(*self.shift, contacts.key)

    def contacts(self, x: NDArray) -> Contacts:
        """Candidate contacts at centres ``x`` (the candidate pairs are kept until a particle
        has moved half the margin from where they were found)."""
        moved = np.inf if self.anchor is None else np.max(np.abs(x - self.anchor), initial=0.0)
        if self.pairs is None or moved > 0.5 * self.margin:
            self.pairs = candidate_pairs(x, self.spheres.radius, self.margin)
            self.anchor = x.copy()
        s = self.spheres
        s.position = x
        return detect_contacts(s, self.walls, self.law.terms, self.margin, self.pairs)

    def nonlocal_displacement(self, contacts: Contacts, P: NDArray) -> NDArray:
        r""":math:`\gamma_{\mathrm{NL},c} = \sum_o P_o/n^\mathrm{NL}(\theta_{co})` (Eq. 2.17)."""
        return nonlocal_sum(contacts, P, self.spheres)

    def nonlocal_terms(self, contacts: Contacts, P: NDArray):
        """:meth:`nonlocal_displacement` with the terms of its derivatives.

        Returns ``(gamma_nl, triplets, compliance, slope)``
        (:func:`._contacts.compliance_and_slope`).
        """
        s = self.spheres
        t = triplets(contacts)
        comp, slope = compliance_and_slope(t.cos_theta, s.E[t.k], s.nu[t.k], s.radius[t.k])
        return np.bincount(t.c, comp * P[t.o], minlength=len(contacts)), t, comp, slope

    def evaluate(
        self,
        x: NDArray,
        P: NDArray | None,
        contacts: Contacts,
        *,
        jacobian: bool = False,
        geometric: bool | Literal["psd"] = True,
        energy: bool = False,
    ) -> Evaluation:
        """Residual (and with ``jacobian`` its Jacobian) at positions ``x`` and forces ``P``.

        Parameters
        ----------
        x : (N, 3) ndarray
            Particle centres, mm.
        P : (C,) ndarray or None
            Contact forces of the nonlocal law, N (``None`` for Hertz).
        contacts : Contacts
            Candidate contacts at ``x`` (:meth:`contacts`).
        jacobian : bool
            Assemble :math:`\\partial\\mathbf{r}/\\partial(\\mathbf{x}, \\mathbf{P})`.
        geometric : bool or "psd"
            True for the consistent Jacobian; False leaves out the terms from turning normals
            of the pairs (the geometric stiffness), which keeps the Hertz stiffness positive
            semi-definite; ``"psd"`` takes that term with the opposite sign (the
            preconditioner of the trust-region Newton method, :mod:`._trust`).
        energy : bool
            Add the elastic energy ``U`` of a conservative law (for the trust-region test of
            :func:`._hertz._minimise_energy`; with curvature terms it costs as much as the
            forces).

        Returns
        -------
        Evaluation
        """
        N3 = 3 * self.N
        if not self.law.nonlocal_:
            gamma_eff = contacts.gamma
            if self.shift is not None:
                gamma_eff = gamma_eff + self.shift_on(contacts)
            W = None
            if self.plastic is not None:
                a, Pn, k, W = self.plastic.evaluate(gamma_eff, contacts)
            else:
                a, Pn, k = evaluate_law(gamma_eff, contacts)
            r, blocks, _ = force_balance(contacts, Pn, k, self.N, geometric, jacobian)
            U = None
            if energy and W is not None:
                U = float(np.sum(W))
            elif energy and self.law.terms == 1:
                U = float(0.4 * np.sum(Pn * np.maximum(gamma_eff, 0.0)))
            elif energy:
                U = float(np.sum(contact_energy(a, contacts.coeffs, contacts.E_star)))
            J = None
            if jacobian:
                J = sp.coo_matrix((blocks[2], (blocks[0], blocks[1])), shape=(N3, N3)).tocsc()
            return Evaluation(r, None, Pn, a, gamma_eff, k, J, U)
        C = len(contacts)
        if jacobian:
            gamma_nl, t, comp, slope = self.nonlocal_terms(contacts, P)
        else:
            gamma_nl = self.nonlocal_displacement(contacts, P)
        gamma_eff = contacts.gamma + gamma_nl
        a, Pn, k = evaluate_law(gamma_eff, contacts)
        r_x, blocks, (ec, ek, es, n) = force_balance(
            contacts, P, None, self.N, geometric, jacobian
        )
        g = P - Pn
        r = np.concatenate([r_x, g])
        if not jacobian:
            return Evaluation(r, g, P, a, gamma_eff, k)
        rows, cols, vals = blocks
        # dr_x/dP: column c holds -s n at the rows of particle k
        rows_xp = (3 * ek[:, None] + np.arange(3)).ravel()
        cols_xp = np.repeat(N3 + ec, 3)
        vals_xp = (-(es[:, None]) * n).ravel()
        # dg/dP = I - k_c / n_NL(c, o)
        rows_pp = np.concatenate([np.arange(C), t.c]) + N3
        cols_pp = np.concatenate([np.arange(C), t.o]) + N3
        vals_pp = np.concatenate([np.ones(C), -k[t.c] * comp])
        # dg/dx: -k_c [d gamma_c/dx + sum_o P_o d(1/n_NL)/dcos * dcos/dx]
        rows_g = np.repeat(N3 + ec, 3)
        cols_g = (3 * ek[:, None] + np.arange(3)).ravel()
        vals_g = (-(k[ec] * es)[:, None] * n).ravel()
        nc = contacts.n[t.c] * t.sc[:, None]
        no = contacts.n[t.o] * t.so[:, None]
        q = t.cos_theta[:, None]
        which, bodies, vecs = _normal_derivative_terms(contacts, t, no - q * nc, nc - q * no)
        scale = -k[t.c[which]] * P[t.o[which]] * slope[which] * float(geometric)
        rows_n = np.repeat(N3 + t.c[which], 3)
        cols_n = (3 * bodies[:, None] + np.arange(3)).ravel()
        vals_n = (scale[:, None] * vecs).ravel()
        n_unknowns = N3 + C
        J = sp.coo_matrix(
            (
                np.concatenate([vals, vals_xp, vals_pp, vals_g, vals_n]),
                (
                    np.concatenate([rows, rows_xp, rows_pp, rows_g, rows_n]),
                    np.concatenate([cols, cols_xp, cols_pp, cols_g, cols_n]),
                ),
            ),
            shape=(n_unknowns, n_unknowns),
        ).tocsc()
        return Evaluation(r, g, P, a, gamma_eff, k, J)


def carry_forces(previous: Contacts | None, P_previous: NDArray | None, contacts: Contacts):
    """Values on ``previous`` (e.g. forces) mapped onto ``contacts`` by key (0 for new ones)."""
    if previous is None or P_previous is None:
        return np.zeros(len(contacts))
    return by_key(previous.key, P_previous, contacts.key)


def by_key(keys: NDArray, values: NDArray, wanted: NDArray) -> NDArray:
    """``values`` (given at contact ``keys``, any order) at the ``wanted`` keys, 0 if absent."""
    order = np.argsort(keys)
    return lookup(keys[order], np.asarray(values)[order], wanted)


def is_unloaded(contacts: Contacts, R_min: float) -> bool:
    """True when no contact is closed by more than :data:`TOUCH` of the smallest radius."""
    return bool(np.max(contacts.gamma, initial=-np.inf) <= TOUCH * R_min)


def rattler_mask(contacts: Contacts, k: NDArray, n: int) -> NDArray:
    """(N,) bool: particles without a closed contact (no stiffness, no force)."""
    closed = k > 0
    touched = np.bincount(contacts.i[closed], minlength=n)
    pair = closed & (contacts.j >= 0)
    touched = touched + np.bincount(contacts.j[pair], minlength=n)
    return touched == 0


def held_system(system: StepSystem) -> StepSystem:
    """The conservative problem of a nonlocal ``system`` with its nonlocal displacements held
    (set by :meth:`StepSystem.set_shift`): the *n*-term law of the same contacts and candidates."""
    held = StepSystem(
        system.spheres, system.walls, ContactLaw("hertz", system.law.terms), system.margin
    )
    held.pairs, held.anchor = system.pairs, system.anchor
    return held
