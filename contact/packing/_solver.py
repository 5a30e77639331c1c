r"""Quasi-static equilibrium of one load step (thesis Ch. 1.2; Gonzalez & Cuitiño 2016).

Unknowns are the particle centres :math:`\mathbf{x}` and, for the nonlocal law, the contact
forces :math:`P_c`, which depend on each other through :math:`\gamma_\mathrm{NL}` (Eq. 2.17).
The equations are the force balance of every particle and, for the nonlocal law, the contact
law of every contact:

.. math:: \mathbf{r}_k = -\sum_{c \ni k} P_c\,\mathbf{n}^k_c = \mathbf{0},\qquad
          g_c = P_c - P_n\Big(\gamma_c(\mathbf{x})
          + \sum_{o} \frac{P_o}{n^\mathrm{NL}(\theta_{co}(\mathbf{x}))}\Big) = 0

(for Hertz :math:`P_c = P_1(\gamma_c)` is substituted and only :math:`\mathbf{r}` remains).
For Hertz the force balance is the stationarity of the elastic energy
:math:`U = \sum_c \tfrac25 P_c\gamma_c` (with curvature terms, :math:`\sum_c W_c`); a step
in a die of spheres of one material is first relaxed by FIRE on that energy
(:func:`_fire_predictor`, the rearrangements of the step), then minimised by a trust-region
Newton method with the consistent, indefinite Hessian (normal stiffness plus the geometric term
of every contact) and Steihaug-Toint CG (:mod:`._trust`, :func:`_minimise_energy`).
A nonlocal step is a fixed point of such conservative problems
(:func:`_nonlocal_fixed_point`): with the nonlocal displacements :math:`\gamma_\mathrm{NL}`
held fixed, the force balance is the stationarity of :math:`\sum_c W_c(\gamma_c +
\gamma_{\mathrm{NL},c})` (:func:`contact.curvature.contact_energy`);
:math:`\gamma_\mathrm{NL}` is then updated from the forces, with Anderson acceleration,
until the contact law holds as well.  The rearrangements of the step are found first by damped
dynamics of the nonlocal law (FIRE whose shifts follow the state, :class:`_FollowedShifts`),
and the held-shift problems are solved to their nearest stationary point, which need not be a
minimum, by Newton iterations with MINRES (:func:`_stationary_newton`).  Every linear solve
is then symmetric (sparse LU for small systems, multigrid-preconditioned Krylov iterations at
scale), whereas the coupled Jacobian in positions and forces is not symmetric and needs a
sparse LU whose fill-in grows like :math:`N^2`.  That coupled Newton iteration (analytic
sparse Jacobian, sparse LU, a trust region on the particle displacements and a backtracking
line search on :math:`\|\mathbf{r}\|_2`) polishes a fixed point that stagnated: with sparse
LU up to :data:`COUPLED_NEWTON_MAX` unknowns, and beyond, from an iterate within
:data:`COUPLED_KRYLOV_START`, with GMRES and a block preconditioner (:func:`_coupled_krylov`).
Hertz with curvature terms is conservative too and is minimised directly.

Rattlers and floppy modes (particles without contacts, or frictionless directions without
stiffness) make the Jacobian singular.  The rows of a rattler (a particle without a closed
contact, hence without force) are replaced by the identity, so it stays put.  A shift
:math:`-\mu\mathbf{I}` of the position block (:math:`\mu = 10^{-9}` of the mean contact
stiffness) regularises only the *step*: the residual that must vanish is unchanged, so the
converged state is not biased.  When no step along the Newton direction lowers the merit (the
direction is dominated by a floppy mode), :math:`\mu` grows a hundredfold, as in a
Levenberg-Marquardt trust region, turning the step towards steepest descent; it shrinks again
after full steps.  When the walls leave the packing without load (no contact closed by more
than :data:`_TOUCH` of the smallest radius), the step ends in the zero-force state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import LinearOperator, gmres, minres

from contact.curvature import contact_energy

from ._contacts import (
    CYLINDER,
    PAIR,
    Contacts,
    candidate_pairs,
    compliance_and_slope,
    contact_key,
    detect_contacts,
    evaluate_law,
    law_at,
    lookup,
    nonlocal_sum,
    refresh_geometry,
    triplets,
)
from ._jamming import relax
from ._linear import IterationCount, LinearSolver
from ._model import ContactLaw, CylindricalDie, Plane, Spheres
from ._trust import steihaug_cg

__all__ = ["StepResult", "relative_residual", "solve_step"]

_REGULARISATION = 1e-9
_TOUCH = 1e-8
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


def _force_balance(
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


class _System:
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
        jacobian: bool,
        geometric: bool = True,
        energy: bool = False,
    ):
        """Residual, Jacobian, forces, radii, gamma_eff for positions ``x`` and forces ``P``.

        ``geometric=False`` leaves out the terms of the Jacobian from turning normals (the
        geometric stiffness), which keeps the Hertz stiffness positive semi-definite.
        ``energy`` adds the elastic energy ``U`` of a conservative law (for the trust-region
        test of :func:`_minimise_energy`; with curvature terms it costs as much as the forces).
        """
        N3 = 3 * self.N
        if not self.law.nonlocal_:
            gamma_eff = contacts.gamma
            if self.shift is not None:
                gamma_eff = gamma_eff + self.shift_on(contacts)
            a, Pn, k = evaluate_law(gamma_eff, contacts)
            r, blocks, _ = _force_balance(contacts, Pn, k, self.N, geometric, jacobian)
            out = {"r": r, "r_law": None, "P": Pn, "a": a, "gamma_eff": gamma_eff}
            if energy and self.law.terms == 1:
                out["U"] = float(0.4 * np.sum(Pn * np.maximum(gamma_eff, 0.0)))
            elif energy:
                out["U"] = float(np.sum(contact_energy(a, contacts.coeffs, contacts.E_star)))
            if jacobian:
                J = sp.coo_matrix((blocks[2], (blocks[0], blocks[1])), shape=(N3, N3)).tocsc()
                out["J"] = J
                out["k"] = k
            return out
        C = len(contacts)
        if jacobian:
            gamma_nl, t, comp, slope = self.nonlocal_terms(contacts, P)
        else:
            gamma_nl = self.nonlocal_displacement(contacts, P)
        gamma_eff = contacts.gamma + gamma_nl
        a, Pn, k = evaluate_law(gamma_eff, contacts)
        r_x, blocks, (ec, ek, es, n) = _force_balance(
            contacts, P, None, self.N, geometric, jacobian
        )
        g = P - Pn
        out = {"r": np.concatenate([r_x, g]), "r_law": g, "P": P, "a": a, "gamma_eff": gamma_eff}
        if not jacobian:
            return out
        rows, cols, vals = blocks
        out["k"] = k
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
        out["J"] = J
        return out


def _carry_forces(previous: Contacts | None, P_previous: NDArray | None, contacts: Contacts):
    """Values on ``previous`` (e.g. forces) mapped onto ``contacts`` by key (0 for new ones)."""
    if previous is None or P_previous is None:
        return np.zeros(len(contacts))
    return _by_key(previous.key, P_previous, contacts.key)


def _by_key(keys: NDArray, values: NDArray, wanted: NDArray) -> NDArray:
    """``values`` (given at contact ``keys``, any order) at the ``wanted`` keys, 0 if absent."""
    order = np.argsort(keys)
    return lookup(keys[order], np.asarray(values)[order], wanted)


def _unloaded(contacts: Contacts, R_min: float) -> bool:
    """True when no contact is closed by more than :data:`_TOUCH` of the smallest radius."""
    return bool(np.max(contacts.gamma, initial=-np.inf) <= _TOUCH * R_min)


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
        stops after :data:`STAGNATION` iterations without halving its best residual).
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

    Returns
    -------
    StepResult
        ``converged`` tells whether ``tol`` was met; ``unloaded`` whether the walls leave the
        packing without load (all forces are then exactly zero).
    """
    R_min = float(spheres.radius.min())
    margin = 0.5 * R_min if margin is None else margin
    rho_max = 0.25 * R_min if trust_radius is None else trust_radius
    rho = rho_max
    if linear_solver is None:
        linear_solver = previous.linear_solver if previous is not None else None
    solver = LinearSolver() if linear_solver is None else linear_solver
    work = Spheres(spheres.position.copy(), spheres.radius, spheres.E, spheres.nu)
    system = _System(work, walls, law, margin)
    if previous is not None and previous.pairs is not None:
        system.pairs, system.anchor = previous.pairs, previous.anchor
    N3 = 3 * len(spheres)
    x = spheres.position.copy()
    P = None
    contacts = system.contacts(x)
    # Hertz is the gradient of the elastic energy; its decrease is the merit of the line search
    # (Armijo on -r.step), otherwise the norm of the residual.
    energy = not law.nonlocal_
    coupled = False
    if energy:
        x, contacts, out, res, iterations, unloaded = _relax_and_minimise(
            system,
            x,
            contacts,
            solver,
            tol=tol,
            max_iter=max_iter,
            longest_move=rho_max,
            R_min=R_min,
            regularisation=regularisation,
        )
    elif law.nonlocal_:
        x, contacts, out, res, iterations, unloaded = _nonlocal_fixed_point(
            system,
            x,
            contacts,
            previous,
            solver,
            tol=tol,
            max_iter=max_iter,
            longest_move=rho_max,
            R_min=R_min,
            regularisation=regularisation,
        )
        # the coupled Newton iteration: sparse LU for small systems, GMRES from a close iterate
        small = N3 + len(contacts) <= COUPLED_NEWTON_MAX
        coupled = res > tol and not unloaded and (small or res <= COUPLED_KRYLOV_START)
        if coupled:
            P = out["P"]
            out = system.evaluate(x, P, contacts, True)
    lam = regularisation
    best, best_iteration = res, iterations
    while coupled and res > tol and iterations < max_iter and not unloaded:
        if res < 0.5 * best:
            best, best_iteration = res, iterations
        elif iterations - best_iteration >= STAGNATION:
            break  # no progress: a shorter load step (cut-back) is cheaper than more iterations
        iterations += 1
        norm = np.linalg.norm(out["r"])
        accepted = False
        # full Newton, then without the geometric terms (the material stiffness)
        for geometric in (True, False):
            J = out["J"] if geometric else system.evaluate(x, P, contacts, True, False)["J"]
            active = out["k"][out["k"] > 0]
            k_mean = active.mean() if active.size else float(work.E.mean() * R_min)
            shift = np.r_[np.full(N3, lam * k_mean), np.zeros(J.shape[0] - N3)]
            A = (-J + sp.diags(shift, format="csc")).tocsc()
            if A.shape[0] <= COUPLED_NEWTON_MAX:
                step = solver.solve(A, out["r"], symmetric=False)
            else:
                step = _coupled_krylov(A, out, system, x, contacts, solver, regularisation, R_min)
            if step is None:
                continue
            longest = np.max(np.linalg.norm(step[:N3].reshape(-1, 3), axis=1), initial=0.0)
            if longest > rho:
                step = step * (rho / longest)
            alpha = 1.0
            for _ in range(10):
                x_try = x + alpha * step[:N3].reshape(-1, 3)
                c_try = system.contacts(x_try)
                P_try = None
                if law.nonlocal_:
                    P_try = _carry_forces(contacts, P + alpha * step[N3:], c_try)
                trial = system.evaluate(x_try, P_try, c_try, False)
                if np.linalg.norm(trial["r"]) < (1.0 - 1e-4 * alpha) * norm:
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
        lam = max(regularisation, 0.1 * lam) if alpha == 1.0 else lam
        rho = min(rho_max, 2.0 * rho) if alpha == 1.0 else max(0.5 * rho, 1e-6 * rho_max)
        x, contacts, P = x_try, c_try, P_try
        unloaded = _unloaded(contacts, R_min) and not law.nonlocal_
        if not unloaded:
            out = system.evaluate(x, P, contacts, True)
            res = relative_residual(out["r"][:N3], out["r_law"], out["P"])
    if unloaded:
        C = len(contacts)
        return StepResult(
            position=x,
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
            linear_solver=solver,
        )
    return StepResult(
        position=x,
        contacts=contacts,
        force=out["P"],
        radius=out["a"],
        gamma_eff=out["gamma_eff"],
        residual=res,
        iterations=iterations,
        converged=bool(res <= tol),
        pairs=system.pairs,
        anchor=system.anchor,
        linear_solver=solver,
    )


STAGNATION = 20
"""Newton iterations (nonlocal law, curvature terms) without halving the best residual after
which a step gives up, so that the load step is cut back: at N = 1000 a nonlocal step of 3.4 %
punch strain spent 200 iterations (266 s) stalled near a relative residual of 6e-4 before the
cut-back, while the halved steps converged in 10-19 iterations."""

FIRE_TOL = 1e-6
"""Relative force residual to which FIRE relaxes a Hertz step before the Newton iterations
(the first hand-over; :func:`_relax_and_minimise` may continue FIRE to tighter ones)."""

FIRE_STEPS = 200_000
"""FIRE steps at most (a cap of 20,000 left rearrangements to Newton and was far slower)."""

PREDICTOR = "fire"
"""Minimiser of the FIRE predictor (:func:`._jamming.relax` ``method``)."""

PRECONDITIONER_SHIFT = 1e-4
"""Shift of the trust-region preconditioner relative to the mean contact stiffness: it bounds
the physical size of steps along nearly floppy modes (particles held by tiny forces)."""


FOLLOW_INTERVAL = 20
"""FIRE steps between the first updates of the shifts that follow the state.  The shifts lag
the state between updates, and a lag too long makes the dynamics oscillate: at N = 1000,
every 100 steps a particle in the corner of the die and a punch kept oscillating (contact-law
residual 1.5e-2 after 200,000 steps), while with 20 it settled to 1e-6 in 10,000 steps.  At
relative density 0.86 every 20 steps also oscillated (residual 0.05-0.3 over 20,000 steps,
thousands of contacts), every 5 steps settled: :class:`_UpdateInterval` halves the interval
whenever the residual stops falling.  (These were measured with half the change of the shifts
applied at each update, :data:`FOLLOW_MIXING`.)"""

FOLLOW_PATIENCE = 100
"""Updates without a new low of the contact-law residual after which the interval halves.
The rearrangements of a step near jamming also hold the residual on a plateau: at N = 10,000
(relative density 0.65) a patience of 20 updates took the interval to one step, and the
dynamics, 20 times as costly per FIRE step, had not settled after 8,000 updates."""

FOLLOW_INTERVAL_MIN = 5
"""Shortest interval between updates (the one that damped the oscillation at 0.86)."""

FOLLOW_TOL = (1e-4, 1e-6)
"""Contact-law and force residual (relative to the mean force) at which the damped dynamics
hands over to the Newton iterations, and the tighter one to which it continues if the fixed
point then fails.  By the first the rearrangements of a step are usually found, and the last
decades can be slow (at N = 1000, relative density 0.86, a mode of one punch contact decayed
by 0.8 per 100 updates, far slower than the Newton iterations that remove it); at 0.67 the
fixed point failed from 1e-4 (and from 1e-3) and converged after the dynamics had gone on to
1e-6."""

FOLLOW_MIXING = 1.0
"""Fraction of the change of the shifts applied at each update.  Half the change lagged: the
corrections of successive updates pointed the same way (cosine 0.85-0.95 between them, at
N = 10,000, relative densities 0.65 and 0.83).  The full change settled the step
0.83 -> 0.86 at N = 10,000 in 825 updates instead of 2,930 (76 s instead of 124 s), the
step 0.86 -> 0.90 at N = 1000 in 208 instead of 7,119 (5.0 s instead of 20.1 s), and the
step 0.646 -> 0.667 at N = 10,000 in 133 s instead of 141 s."""

FOLLOW_STEPS = 40_000
"""FIRE steps at most of the damped nonlocal dynamics (a step that has not settled by then is
cut back instead; the count includes one per update of the shifts).  At N = 10,000, relative
density 0.646 -> 0.667, the rearrangements held the contact-law residual at 1e-3 to 1e-2 for
5,200 updates (35,000 FIRE steps): with 20,000 the dynamics stopped there, both hand-overs
failed and the cut-back sub-steps took 128 s each; with 40,000 the step converged in 141 s
(with half the change of the shifts at each update; 133 s with :data:`FOLLOW_MIXING` 1)."""


def _die_geometry(walls: list) -> tuple[float, float] | None:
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


def _fire_predictor(
    system: _System,
    x: NDArray,
    contacts: Contacts,
    tol: float,
    start_tol: float = FIRE_TOL,
    coupled: _System | None = None,
    follow_tol: float = FOLLOW_TOL[0],
    fire_tol: float = FIRE_TOL,
):
    r"""Relax a Hertz step in a die by FIRE before Newton (the rearrangements of the step).

    For spheres of one material the jamming energy of :mod:`._jamming` is the Hertz energy of
    Eqs 1.1-1.2 up to a constant factor (pair :math:`E^* = E/2(1-\nu^2)`, rigid wall twice
    that), so its minimiser is the Hertz equilibrium.  FIRE (compiled) finds it through the
    rearrangements of a load step far more cheaply than Newton iterations, whose trust region
    must follow every change of the contact network; it stops at ``fire_tol`` of the mean
    contact force, once no contact is closed by more than :data:`_TOUCH` of the smallest
    radius (the walls leave the packing unloaded) or after :data:`FIRE_STEPS`, and the
    trust-region Newton method converges from there.  Other walls,
    mixtures or a start already within ``start_tol`` are returned unchanged.

    With a held shift of the approaches (the nonlocal fixed point, :func:`_nonlocal_fixed_point`)
    FIRE minimises the shifted overlaps, the same energy of the one-term law; with curvature
    terms that is the predictor only, and Newton converges to the *n*-term equilibrium.  Given
    the nonlocal system ``coupled``, the shifts follow the state instead
    (:class:`_FollowedShifts`): damped dynamics of the nonlocal law, which settles where both
    the forces and the shifts are at rest.  They stop once the contact-law residual is within
    ``follow_tol`` (the rearrangements are found; Newton converges from there), or at rest.
    """
    s = system.spheres
    geometry = _die_geometry(system.walls)
    if geometry is None or np.ptp(s.E) != 0.0 or np.ptp(s.nu) != 0.0 or tol >= FIRE_TOL:
        return x, contacts
    out = system.evaluate(x, None, contacts, False)
    start = relative_residual(out["r"], None, out["P"])
    if coupled is not None:
        full = coupled.evaluate(x, out["P"], contacts, False)
        start = max(start, relative_residual(np.zeros(1), full["r_law"], out["P"]))
    if start <= start_tol:
        return x, contacts
    R_min = float(s.radius.min())
    if coupled is None:
        shift = None if system.shift is None else _die_shift(system.shift, len(s))
    else:
        shift = _FollowedShifts(coupled, system, follow_tol)
    y, _ = relax(
        x,
        s.radius,
        *geometry,
        f_tol=1e-14 * R_min,
        rel_tol=fire_tol,
        max_steps=FIRE_STEPS if coupled is None else FOLLOW_STEPS,
        zero=_TOUCH * R_min,
        method=PREDICTOR,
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
    :data:`FOLLOW_MIXING` towards those at which the one-term law gives the force of the
    *n*-term law, :math:`P_1(\gamma_c + s_c) = P_n(\gamma_c + \gamma_{\mathrm{NL},c})`, so
    that at rest the forces are those of the nonlocal *n*-term law in balance.  (For *n* = 1,
    :math:`s_c = \gamma_{\mathrm{NL},c}`; an open contact gets :math:`s_c =
    \gamma_{\mathrm{NL},c}` too.)  The change reported is the contact-law residual
    :math:`\max_c|P_c - P_n(\gamma_c + \gamma_{\mathrm{NL},c})|` relative to the mean force
    (:func:`relative_residual`); it sets the FIRE steps to the next update
    (:class:`_UpdateInterval`).  The dynamics stops (0 steps) once both this residual and that
    of the force balance of the one-term forces are within ``follow_tol``.

    The contacts are those of FIRE's Verlet list and every particle's contacts with the three
    walls, a structure kept until the list is rebuilt (the shifts are then carried over by
    contact key); an update refreshes only their geometry (compiled) and updates the contacts
    within the solver's margin (:math:`\gamma_c > -` ``held.margin``, those the solver's own
    contact detection lists); farther ones keep their shifts and carry no force.  An update
    at N = 10,000 takes 8.5-12 ms, about ten FIRE steps, most of it the sum of Eq. 2.17 (28 ms
    with a fresh contact detection and key look-ups at every update).  The shifts start from
    those held in ``held`` and are stored back there by :meth:`store`.
    """

    def __init__(self, coupled: _System, held: _System, follow_tol: float = FOLLOW_TOL[0]):
        self.coupled, self.held, self.follow_tol = coupled, held, follow_tol
        self.interval = _UpdateInterval()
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
                self.s = _by_key(self.contacts.key, self.s, contacts.key)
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
        self.s[near] += FOLLOW_MIXING * (target - gamma - self.s[near])
        change = relative_residual(np.zeros(1), P[near] - Pn, P)
        steps = self.interval.after(change)
        settled = change <= self.follow_tol
        if settled:  # and FIRE's forces, those of the one-term law, in balance
            r = _force_balance(contacts, P, None, n, jacobian=False)[0]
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

    They start at :data:`FOLLOW_INTERVAL` and halve, down to :data:`FOLLOW_INTERVAL_MIN`,
    whenever :data:`FOLLOW_PATIENCE` updates have not lowered the smallest residual seen by a
    tenth: the lag of the shifts between updates drives an oscillation that a shorter lag
    damps.
    """

    def __init__(self):
        self.steps, self.smallest, self.since = FOLLOW_INTERVAL, np.inf, 0

    def after(self, change: float) -> int:
        """The steps to the next update, after an update with contact-law residual ``change``."""
        self.since += 1
        if change < 0.9 * self.smallest:
            self.smallest, self.since = change, 0
        elif self.since >= FOLLOW_PATIENCE and self.steps > FOLLOW_INTERVAL_MIN:
            self.steps, self.since = max(FOLLOW_INTERVAL_MIN, self.steps // 2), 0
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


def _newton_system(
    system: _System,
    x: NDArray,
    contacts: Contacts,
    out: dict,
    solver: LinearSolver,
    regularisation: float,
    R_min: float,
):
    r"""Hessian, gradient, preconditioner and rattler rows of a Newton step on the energy.

    The Hessian is the consistent :math:`-\partial\mathbf{r}/\partial\mathbf{x}`; the
    preconditioner solves with the positive semi-definite stiffness (``geometric="psd"``) plus
    :data:`PRECONDITIONER_SHIFT` (at least ``regularisation``) times the mean contact stiffness
    (``None`` if it cannot be built).  A rattler (no closed contact) gets identity rows scaled
    by that stiffness and no gradient, so it stays put.
    """
    k = out["k"]
    active = k[k > 0]
    k_mean = float(active.mean()) if active.size else float(system.spheres.E.mean() * R_min)
    rattler = np.repeat(_rattlers(contacts, k, system.N), 3)
    fix = sp.diags(np.where(rattler, k_mean, 0.0))
    H = (-out["J"] + fix).tocsr()
    J_psd = system.evaluate(x, None, contacts, True, "psd")["J"]
    shift = max(regularisation, PRECONDITIONER_SHIFT) * k_mean
    M = (-J_psd + fix + sp.diags(np.full(3 * system.N, shift))).tocsc()
    g = -out["r"]
    g[rattler] = 0.0
    return H, g, solver.preconditioner(M), rattler


NEWTON_PATIENCE = 10
"""Newton iterations after a FIRE hand-over without halving the best residual, after which
FIRE takes over again (:func:`_relax_and_minimise`)."""


def _relax_and_minimise(
    system: _System,
    x: NDArray,
    contacts: Contacts,
    solver: LinearSolver,
    *,
    tol: float,
    max_iter: int,
    longest_move: float,
    R_min: float,
    regularisation: float,
):
    """FIRE (:func:`_fire_predictor`), then trust-region Newton (:func:`_minimise_energy`).

    FIRE can hand over near a saddle of the energy: at N = 10,000 the Newton iterations then
    followed the unstable direction in trust regions of about 1e-5 mm, 96 iterations (45 s)
    from a residual of 1e-6.  So after a hand-over Newton stops once :data:`NEWTON_PATIENCE`
    iterations have not halved its best residual, and FIRE continues to a tenth of the
    residual reached; Newton without that limit finishes when FIRE no longer moves the
    particles (another wall geometry, mixtures, or a start within the FIRE tolerance).  The
    preconditioner is rebuilt after FIRE has moved them (one kept from the previous load step
    gave a first trust radius 40 times too small).

    Returns
    -------
    x, contacts, out, residual, iterations, unloaded
    """
    fire_tol, iterations = FIRE_TOL, 0
    while True:
        relaxed = x
        if not _unloaded(contacts, R_min):
            relaxed, contacts = _fire_predictor(
                system, x, contacts, tol, fire_tol, fire_tol=fire_tol
            )
        hand_over = relaxed is not x
        solver.stale = solver.stale or hand_over
        x, contacts, out, res, its, unloaded = _minimise_energy(
            system,
            relaxed,
            contacts,
            solver,
            tol=tol,
            max_iter=max_iter - iterations,
            longest_move=longest_move,
            R_min=R_min,
            regularisation=regularisation,
            patience=NEWTON_PATIENCE if hand_over else None,
        )
        iterations += its
        if not hand_over or res <= tol or unloaded or iterations >= max_iter:
            return x, contacts, out, res, iterations, unloaded
        fire_tol = max(0.1 * min(fire_tol, res), tol)


def _minimise_energy(
    system: _System,
    x: NDArray,
    contacts: Contacts,
    solver: LinearSolver,
    *,
    tol: float,
    max_iter: int,
    longest_move: float,
    R_min: float,
    regularisation: float,
    patience: int | None = None,
):
    r"""Trust-region Newton minimisation of the Hertz energy (see :mod:`._trust`).

    Each iteration solves the trust-region subproblem with the consistent Hessian
    :math:`-\partial\mathbf{r}/\partial\mathbf{x}` by Steihaug-Toint CG (to the tolerance of
    :func:`_forcing`), preconditioned with the positive semi-definite stiffness
    ``geometric="psd"`` (plus :math:`\mu` times the mean contact stiffness); a step moves no
    particle further than ``longest_move``.  The step is accepted when the energy decrease is
    at least 5 % of the model's.  Once the predicted decrease is below the round-off of the
    energy, the decrease is measured from the forces instead, by the trapezoidal rule of
    :math:`U(\mathbf{x}+\mathbf{p}) - U(\mathbf{x}) = -\int_0^1 \mathbf{r}(\mathbf{x}+s
    \mathbf{p})\cdot\mathbf{p}\,\mathrm ds \approx -\tfrac12(\mathbf{r}_0+\mathbf{r}_1)
    \cdot\mathbf{p}` (exact for a quadratic energy), so the trust region keeps its usual
    rules.  (The energy difference reads 0 there; accepting a step only when it decreased the
    force residual left a 10,000-sphere step stalled at 1e-6 for 200 iterations, its trust
    radius shrinking, after a multigrid hierarchy kept from the previous load step gave a first
    radius 40 times too small.)  A rattler (no closed contact) is held in place by identity
    rows.  With ``patience``, the iteration also stops once that many iterations have not
    halved its best residual (:func:`_relax_and_minimise`).

    Returns
    -------
    x, contacts, out, residual, iterations, unloaded
    """
    out = system.evaluate(x, None, contacts, True, energy=True)
    res = relative_residual(out["r"], None, out["P"])
    unloaded = _unloaded(contacts, R_min)
    iterations = 0
    delta = None
    best, best_iteration = res, 0
    while res > tol and iterations < max_iter and not unloaded:
        if res < 0.5 * best:
            best, best_iteration = res, iterations
        elif patience is not None and iterations - best_iteration >= patience:
            break
        iterations += 1
        H, g, precondition, rattler = _newton_system(
            system, x, contacts, out, solver, regularisation, R_min
        )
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
            rtol=_forcing(res, tol),
            maxiter=400,
        )
        solver.report(cg_iterations)
        p[rattler] = 0.0
        longest = float(np.max(np.linalg.norm(p.reshape(-1, 3), axis=1), initial=0.0))
        if longest > longest_move:
            p *= longest_move / longest
            norm_M *= longest_move / longest
            boundary = True
        predicted = -float(g @ p + 0.5 * (p @ (H @ p)))
        x_try = x + p.reshape(-1, 3)
        c_try = system.contacts(x_try)
        trial = system.evaluate(x_try, None, c_try, False, energy=True)
        U0, U1 = out["U"], trial["U"]
        decrease = U0 - U1
        roundoff = predicted <= 1e-11 * abs(U0)
        if roundoff:
            decrease = 0.5 * float((out["r"] + trial["r"]) @ p)
        ratio = decrease / predicted if predicted > 0.0 else -np.inf
        accept = ratio > 0.05
        good = ratio > 0.75
        if ratio < 0.25:
            delta = 0.25 * norm_M
        elif good and boundary:
            delta = 2.0 * delta
        if accept:
            x, contacts = x_try, c_try
            unloaded = _unloaded(contacts, R_min)
            if not unloaded:
                out = system.evaluate(x, None, contacts, True, energy=True)
                res = relative_residual(out["r"], None, out["P"])
        elif delta <= 0.0 or not np.isfinite(delta):
            break
    return x, contacts, out, res, iterations, unloaded


def _forcing(res: float, tol: float) -> float:
    r"""Relative residual at which the Krylov solve of a Newton step stops (its forcing term).

    :math:`\eta = \max(r, 0.1\,\mathrm{tol}/r)`, within [1e-10, 0.1], for the relative
    force residual *r* of the iterate (an inexact Newton step, Eisenstat & Walker 1996):
    quadratic convergence far from ``tol``, and near it no more than the factor the step has
    to gain.  With :math:`\eta = r` alone, the steps near ``tol`` of a nonlocal load step at
    N = 10,000 took 90-160 MINRES iterations each, 37 multigrid set-ups and 88 of the 158 s
    of the step; with this choice 10-45, 8 set-ups, and the step took 95 s.
    """
    return float(np.clip(max(res, 0.1 * tol / res), 1e-10, 0.1))


STATIONARY_STAGNATION = 10
"""Newton iterations of :func:`_stationary_newton` without halving the best residual after which
it gives up (at N = 1000 it otherwise spent 200 iterations, 37 s, near 3e-5 while contacts of
tiny force switched; the coupled Newton iteration converged from there in two)."""


def _stationary_newton(
    system: _System,
    x: NDArray,
    contacts: Contacts,
    solver: LinearSolver,
    *,
    tol: float,
    max_iter: int,
    longest_move: float,
    R_min: float,
    regularisation: float,
):
    r"""Newton iteration to the nearest stationary point of the energy, minimum or not.

    The nonlocal equilibrium, held at its shifts, can be a saddle of the held-shift energy
    (the damped nonlocal dynamics settle there; energy minimisation leaves it).  Each
    iteration solves :math:`\mathbf{H}\mathbf{p} = -\mathbf{g}` by MINRES (symmetric,
    possibly indefinite), preconditioned like :func:`_minimise_energy` and to the tolerance
    of :func:`_forcing`, and halves the step until the force residual decreases; when 20
    halvings do not, the (reused) preconditioner is rebuilt once before the iteration gives up.

    Returns
    -------
    x, contacts, out, residual, iterations, unloaded
    """
    out = system.evaluate(x, None, contacts, True)
    res = relative_residual(out["r"], None, out["P"])
    unloaded = _unloaded(contacts, R_min)
    iterations = 0
    count = IterationCount()  # MINRES iterations of the current Newton iteration
    best, best_iteration = res, 0
    fresh = False  # the preconditioner was rebuilt after a failed line search
    while res > tol and iterations < max_iter and not unloaded:
        if res < 0.5 * best:
            best, best_iteration = res, iterations
        elif iterations - best_iteration >= STATIONARY_STAGNATION:
            break
        iterations += 1
        H, g, precondition, rattler = _newton_system(
            system, x, contacts, out, solver, regularisation, R_min
        )
        if precondition is None:
            break
        count.n = 0
        p, _ = minres(
            H,
            -g,
            M=LinearOperator(H.shape, matvec=precondition),
            rtol=_forcing(res, tol),
            maxiter=400,
            callback=count,
        )
        solver.report(count.n)
        p[rattler] = 0.0
        longest = float(np.max(np.linalg.norm(p.reshape(-1, 3), axis=1), initial=0.0))
        if longest > longest_move:
            p *= longest_move / longest
        norm0 = float(np.linalg.norm(out["r"]))
        for _ in range(20):
            x_try = x + p.reshape(-1, 3)
            c_try = system.contacts(x_try)
            trial = system.evaluate(x_try, None, c_try, False)
            if float(np.linalg.norm(trial["r"])) < norm0:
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
        unloaded = _unloaded(contacts, R_min)
        if not unloaded:
            out = system.evaluate(x, None, contacts, True)
            res = relative_residual(out["r"], None, out["P"])
    return x, contacts, out, res, iterations, unloaded


def _held(system: _System) -> _System:
    """The conservative problem of a nonlocal ``system`` with its nonlocal displacements held
    (set by :meth:`_System.set_shift`): the *n*-term law of the same contacts and candidates."""
    held = _System(
        system.spheres, system.walls, ContactLaw("hertz", system.law.terms), system.margin
    )
    held.pairs, held.anchor = system.pairs, system.anchor
    return held


COUPLED_KRYLOV_START = 1e-3
"""Largest residual of the best fixed-point iterate from which a system too large for LU is
polished by the coupled Newton iteration with GMRES (:func:`_coupled_krylov`).  The polish
runs only once the fixed point has failed from both tolerances of :data:`FOLLOW_TOL`, so that
a larger bound only tries it where the step would otherwise be cut back: at N = 10,000,
relative density 0.83 -> 0.86, the best iterate was 1.5e-4 off and the polish converged from
it in two iterations (6 s), whereas with a bound of 1e-4 the step failed after 123 s."""


def _coupled_krylov(A, out, system, x, contacts, solver, regularisation, R_min):
    r"""Coupled Newton step by GMRES with a block preconditioner (systems too large for LU).

    With :math:`\mathbf{A} = -\partial(\mathbf{r}, \mathbf{g})/\partial(\mathbf{x},
    \mathbf{P})` in blocks, the preconditioner is the block factorisation with the diagonal
    :math:`\mathbf{D}` of :math:`\mathbf{A}_{PP} = -(\mathbf{I} - k\,\mathbf{C})` and, for
    the Schur complement :math:`\mathbf{A}_{xx} - \mathbf{A}_{xP}\mathbf{D}^{-1}
    \mathbf{A}_{Px}` (the stiffness of the problem with the nonlocal displacements held), the
    preconditioner of the held-shift Newton iteration (:func:`_newton_system`: multigrid on the
    positive semi-definite stiffness).  ``None`` if GMRES does not converge.
    """
    N3 = 3 * system.N
    held = _held(system)
    held.set_shift(contacts, out["gamma_eff"] - contacts.gamma)
    held_out = held.evaluate(x, None, contacts, True)
    _, _, precondition, _ = _newton_system(
        held, x, contacts, held_out, solver, regularisation, R_min
    )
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
        out["r"],
        M=LinearOperator(A.shape, matvec=apply),
        rtol=1e-3,
        restart=60,
        maxiter=10,
        callback=count,
        callback_type="pr_norm",
    )
    solver.report(count.n)
    return step if info == 0 and np.all(np.isfinite(step)) else None


COUPLED_NEWTON_MAX = 12000
"""Largest number of unknowns (positions and contact forces) of a nonlocal step for which the
coupled Newton iteration (sparse LU) follows a fixed-point iteration that did not converge.  At
N = 1000 (7,100-9,000 unknowns) one factorisation takes about 0.7 s.  Started from the Hertz
state it stalled at relative residuals of 1e-2 to 1e-4; started from the best fixed-point
iterate (residuals of 1e-7 to 1e-6, where the fixed point stagnates as contacts of tiny force
switch) it converges in one or two iterations."""

FIXED_POINT_ITERATIONS = 40
"""Outer iterations of the nonlocal fixed point at most."""

FIXED_POINT_STAGNATION = 6
"""Outer iterations without halving the best residual after which the fixed point gives up."""

FIXED_POINT_FIRE_TOL = 1e-3
"""Relative residual of the start of a fixed-point iteration above which FIRE relaxes it first
(the rearrangements that a large change of the nonlocal displacements causes: at N = 1000 the
Newton iterations alone ran out after 200 iterations)."""

ANDERSON_DEPTH = 5
"""Previous iterates combined by Anderson acceleration of the nonlocal fixed point."""


def _nonlocal_fixed_point(
    system: _System,
    x: NDArray,
    contacts: Contacts,
    previous: StepResult | None,
    solver: LinearSolver,
    *,
    tol: float,
    max_iter: int,
    longest_move: float,
    R_min: float,
    regularisation: float,
):
    r"""Nonlocal equilibrium as a fixed point of conservative problems in the displacements.

    With the nonlocal displacements :math:`s_c = \sum_o P_o/n^\mathrm{NL}(\theta_{co})`
    (Eq. 2.17) held fixed, the force balance with :math:`P_c = P_n(\gamma_c(\mathbf{x}) +
    s_c)` is the stationarity of the energy :math:`\sum_c W_c(\gamma_c + s_c)`
    (:func:`contact.curvature.contact_energy`, :math:`\mathrm{d}W/\mathrm{d}\gamma = P_n`).

    1. The rearrangements of the step are found first by damped dynamics of the nonlocal law
       (FIRE with shifts that follow the state, :func:`_fire_predictor` with ``coupled``),
       to the first contact-law and force residual of :data:`FOLLOW_TOL`.  Energy
       minimisation with the shifts held is not enough: the nonlocal equilibrium can be a
       saddle of the held-shift energy (at N = 1000 the trust-region minimiser, started
       0.98e-6 from it, left it and stalled at 5e-2), and iterating held-shift minimisations
       stagnated at residuals of 5e-2 as every minimisation found another rearrangement.
    2. From there the held-shift problem is solved to its nearest stationary point by Newton
       iterations (:func:`_stationary_newton`: MINRES, preconditioned by sparse LU for small
       systems and multigrid at scale), and the map :math:`s \mapsto
       \gamma_\mathrm{NL}(\mathbf{x}(s), \mathbf{P}(s))` is iterated to its fixed point
       with Anderson acceleration (Walker & Ni 2011, depth :data:`ANDERSON_DEPTH`;
       :func:`_fixed_point`).  Later iterations that start off balance by more than
       :data:`FIXED_POINT_FIRE_TOL` are relaxed by FIRE with the shifts held.
    3. If that fixed point fails, the dynamics continues from where it had stopped to the
       next, tighter tolerance of :data:`FOLLOW_TOL`, and step 2 starts again from there: a
       plain fixed-point step from a state still 3.5e-4 off could close 30 more contacts and
       land 0.3 off (N = 1000, relative density 0.67).

    At the fixed point both the force balance and the contact law
    :math:`g_c = P_c - P_n(\gamma_c + \gamma_{\mathrm{NL},c}) = 0` hold: the converged state
    is that of the coupled equations.  The inner tolerance is a hundredth of the outer
    residual (an inexact fixed point), down to a hundredth of ``tol``; the first is a hundredth
    of the coupled residual of the start.  (A first inner tolerance of a hundredth of ``tol``
    asked the held-shift Newton iteration for 1e-10 from a start 1e-4 off: at N = 10,000,
    relative density 0.77, it took 31 iterations, MINRES at its cap of 400 iterations in 17 of
    them, and 193 s before it stagnated at 3e-8, which ended the fixed point after one
    iteration; the load step took 298 s, and 102 s with the tolerance of the start.)  The
    iteration gives up after :data:`FIXED_POINT_STAGNATION` iterations without halving its
    best residual, so that the coupled Newton iteration (:func:`solve_step`) or a cut-back of
    the step takes over.

    The iteration starts from the positions given (the previous equilibrium, mapped to the new
    walls), not from the Hertz equilibrium of the step: that would undo, in every step, the
    contacts that the nonlocal displacements had closed.

    Returns
    -------
    x, contacts, out, residual, iterations, unloaded
        Best state found; ``out`` is the nonlocal evaluation there (forces in balance to the
        inner tolerance, ``r_law`` the contact-law residual).
    """
    inner = _held(system)
    s = np.zeros(len(contacts))
    if previous is not None:
        old = previous.contacts
        s = _carry_forces(old, previous.gamma_eff - old.gamma, contacts)
    inner.set_shift(contacts, s)
    if previous is None or previous.unloaded:
        # from rest (no shifts): first whether the walls leave the packing unloaded, an
        # equilibrium of every law (FIRE, which the followed shifts of tiny forces slow)
        x, contacts = _fire_predictor(inner, x, contacts, tol, FIXED_POINT_FIRE_TOL)
    best, iterations = None, 0
    options = dict(
        tol=tol,
        max_iter=max_iter,
        longest_move=longest_move,
        R_min=R_min,
        regularisation=regularisation,
    )
    # the damped dynamics hands over at the first tolerance; if the fixed point then fails,
    # the dynamics continues from where it stopped to the next
    for follow_tol in FOLLOW_TOL:
        if not _unloaded(contacts, R_min):
            x, contacts = _fire_predictor(
                inner,
                x,
                contacts,
                tol,
                min(FIXED_POINT_FIRE_TOL, follow_tol),
                coupled=system,
                follow_tol=follow_tol,
            )
        settled = (x, contacts, inner.shift)
        found = _fixed_point(inner, system, x, contacts, solver, **options)
        iterations += found[4]
        if best is None or found[3] < best[3]:
            best = found
        if found[5] or found[3] <= tol:
            break
        x, contacts, inner.shift = settled
    system.pairs, system.anchor = inner.pairs, inner.anchor
    return (*best[:4], iterations, best[5])


def _fixed_point(
    inner: _System,
    system: _System,
    x: NDArray,
    contacts: Contacts,
    solver: LinearSolver,
    *,
    tol: float,
    max_iter: int,
    longest_move: float,
    R_min: float,
    regularisation: float,
):
    """Anderson-accelerated fixed point of the held shifts of ``inner`` from their values now.

    Returns ``(x, contacts, out, residual, iterations, unloaded)``: the best iterate
    (:func:`_nonlocal_fixed_point`), with the inner Newton iterations spent in all.
    """
    N3 = 3 * system.N
    s = inner.shift_on(contacts)
    best, best_res, best_iteration = None, np.inf, 0
    keys = contacts.key
    shifts: list[NDArray] = []
    changes: list[NDArray] = []
    iterations = 0
    # the coupled residual of the start (the forces of the held shifts) sets the first inner
    # tolerance, as the residual of the last iterate sets the later ones
    held = inner.evaluate(x, None, contacts, False)
    start = system.evaluate(x, held["P"], contacts, False)
    res = relative_residual(start["r"][:N3], start["r_law"], start["P"])
    for outer in range(FIXED_POINT_ITERATIONS):
        inner.set_shift(contacts, s)
        if outer > 0 and not _unloaded(contacts, R_min):
            x, contacts = _fire_predictor(inner, x, contacts, tol, FIXED_POINT_FIRE_TOL)
        inner_tol = 1e-2 * max(tol, res)
        x, contacts, out, res_x, its, unloaded = _stationary_newton(
            inner,
            x,
            contacts,
            solver,
            tol=inner_tol,
            max_iter=max_iter,
            longest_move=longest_move,
            R_min=R_min,
            regularisation=regularisation,
        )
        iterations += its
        if unloaded:
            return x, contacts, out, 0.0, iterations, True
        s_in = inner.shift_on(contacts)
        full = system.evaluate(x, out["P"], contacts, False)
        res = relative_residual(full["r"][:N3], full["r_law"], full["P"])
        if res < best_res:
            if res < 0.5 * best_res:
                best_iteration = outer
            best_res = res
            best = (x, contacts, full, res, iterations, False)
        if not res_x <= inner_tol:
            break
        if res <= tol or outer - best_iteration >= FIXED_POINT_STAGNATION:
            break
        if not np.array_equal(contacts.key, keys):
            # another candidate list: the earlier iterates, by contact key (0 for new ones)
            shifts = [_by_key(keys, v, contacts.key) for v in shifts]
            changes = [_by_key(keys, v, contacts.key) for v in changes]
            keys = contacts.key
        f = (full["gamma_eff"] - contacts.gamma) - s_in
        shifts.append(s_in)
        changes.append(f)
        shifts, changes = shifts[-ANDERSON_DEPTH - 1 :], changes[-ANDERSON_DEPTH - 1 :]
        s = s_in + f
        if len(changes) > 1:
            dF = np.diff(np.array(changes), axis=0).T
            dS = np.diff(np.array(shifts), axis=0).T
            weights = np.linalg.lstsq(dF, f, rcond=None)[0]
            s = s - (dS + dF) @ weights
    if best is None:  # the first inner solve failed: no iterate of the fixed point
        full = system.evaluate(x, out["P"], contacts, False)
        best = (x, contacts, full, np.inf, iterations, False)
    return (*best[:4], iterations, best[5])


def _rattlers(contacts: Contacts, k: NDArray, n: int) -> NDArray:
    """(N,) bool: particles without a closed contact (no stiffness, no force)."""
    closed = k > 0
    touched = np.bincount(contacts.i[closed], minlength=n)
    pair = closed & (contacts.j >= 0)
    touched = touched + np.bincount(contacts.j[pair], minlength=n)
    return touched == 0
