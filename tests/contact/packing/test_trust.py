"""Trust-region Newton of the Hertz step: energy, consistent Hessian, Steihaug-Toint CG."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from contact.packing import ContactLaw, SolverOptions, Spheres, random_packing, solve_step
from contact.packing import _hertz as hertz_module
from contact.packing._die import die_walls
from contact.packing._hertz import _minimise_energy
from contact.packing._linear import LinearSolver
from contact.packing._options import StepControl
from contact.packing._system import StepSystem, relative_residual
from contact.packing._trust import steihaug_cg


def _system(seed=0, n=12, law=None):
    rng = np.random.default_rng(seed)
    x = rng.uniform([-0.4, -0.4, 0.1], [0.4, 0.4, 0.9], (n, 3))
    R = rng.uniform(0.2, 0.3, n)
    law = ContactLaw() if law is None else law
    system = StepSystem(Spheres(x.copy(), R, 1.5, 0.3), die_walls(0.6, 1.0), law, 0.3)
    return system, x


@pytest.mark.parametrize(("terms", "shifted"), [(1, False), (4, False), (1, True), (4, True)])
def test_force_is_minus_the_gradient_of_the_contact_energy(terms, shifted):
    """Hertz, the 4-term law and both with held approach shifts (the nonlocal fixed point)."""
    system, x = _system(law=ContactLaw("hertz", terms))
    c = system.contacts(x.copy())
    if shifted:
        # shifts that close some open candidates and open some closed contacts
        shift = np.random.default_rng(3).uniform(-0.02, 0.02, len(c))
        nearest_open = np.flatnonzero(c.gamma < 0)[np.argmax(c.gamma[c.gamma < 0])]
        shift[nearest_open] = 0.01 - c.gamma[nearest_open]
        system.set_shift(c, shift)
        assert np.any((c.gamma < 0) & (c.gamma + shift > 0))
    out = system.evaluate(x.copy(), None, c)
    assert out.P.max() > 0.0

    def energy(z):
        xx = z.reshape(-1, 3)
        cc = system.contacts(xx)
        return system.evaluate(xx, None, cc, energy=True).U

    h = 1e-6
    z0 = x.ravel()
    grad = np.array([(energy(z0 + h * e) - energy(z0 - h * e)) / (2 * h) for e in np.eye(z0.size)])
    np.testing.assert_allclose(-out.r, grad, atol=1e-6 * np.abs(grad).max())


def test_consistent_hessian_is_symmetric_and_indefinite_the_preconditioner_psd():
    system, x = _system(seed=2)
    c = system.contacts(x.copy())
    H = -system.evaluate(x.copy(), None, c, jacobian=True).J.toarray()
    M = -system.evaluate(x.copy(), None, c, jacobian=True, geometric="psd").J.toarray()
    np.testing.assert_allclose(H, H.T, atol=1e-12 * np.abs(H).max())
    eig_H = np.linalg.eigvalsh(0.5 * (H + H.T))
    eig_M = np.linalg.eigvalsh(0.5 * (M + M.T))
    # compressed pairs: the geometric term makes the consistent Hessian indefinite
    assert eig_H.min() < -1e-8 * eig_H.max()
    assert eig_M.min() > -1e-10 * eig_M.max()


def test_steihaug_cg_newton_step_inside_and_negative_curvature_to_the_boundary():
    rng = np.random.default_rng(0)
    Q = np.linalg.qr(rng.normal(size=(8, 8)))[0]
    g = rng.normal(size=8)
    identity = np.array  # M = I

    spd = sp.csr_matrix(Q @ np.diag(np.linspace(1.0, 5.0, 8)) @ Q.T)
    p, norm, boundary, _ = steihaug_cg(spd, g, identity, 1e6, rtol=1e-12, maxiter=50)
    np.testing.assert_allclose(p, np.linalg.solve(spd.toarray(), -g), rtol=1e-8)
    assert not boundary
    assert norm == pytest.approx(np.linalg.norm(p))

    indefinite = sp.csr_matrix(Q @ np.diag(np.linspace(-2.0, 5.0, 8)) @ Q.T)
    p, norm, boundary, _ = steihaug_cg(indefinite, g, identity, 0.5, rtol=1e-12, maxiter=50)
    assert boundary
    assert np.linalg.norm(p) == pytest.approx(0.5)
    assert g @ p + 0.5 * p @ (indefinite @ p) < 0.0


def test_newton_converges_in_a_few_iterations_near_equilibrium():
    packing = random_packing(40, seed=0)
    height = 0.96 * packing.height
    walls = die_walls(packing.die_radius, height)
    x = packing.spheres.position.copy()
    x[:, 2] *= 0.96
    s = packing.spheres
    law = ContactLaw("hertz")
    ref = solve_step(Spheres(x, s.radius, s.E, s.nu), walls, law, tol=1e-12)
    assert ref.converged
    # perturb the equilibrium and let the trust-region Newton method alone bring it back
    rng = np.random.default_rng(1)
    start = ref.position + 1e-3 * float(s.radius.min()) * rng.normal(size=ref.position.shape)
    system = StepSystem(Spheres(start, s.radius, s.E, s.nu), walls, law, 0.5 * s.radius.min())
    residuals = []
    for max_iter in range(0, 11):
        *_, res, iterations, _ = _minimise_energy(
            system,
            start.copy(),
            system.contacts(start.copy()),
            LinearSolver(),
            StepControl(
                tol=1e-8,
                max_iter=max_iter,
                longest_move=0.25 * s.radius.min(),
                R_min=float(s.radius.min()),
                regularisation=1e-9,
            ),
        )
        residuals.append(res)
        if res <= 1e-8:
            break
    assert residuals[0] > 1e-3
    assert residuals[-1] <= 1e-8
    assert len(residuals) <= 11
    # the first Newton iterations gain more than an order of magnitude each
    assert residuals[2] < 1e-2 * residuals[0]


def test_multigrid_preconditioner_is_the_same_in_every_run():
    """pyamg draws random start vectors from NumPy's global generator; the hierarchy, and so
    the Newton iterates at scale, must not depend on its state, which is left as it was."""
    packing = random_packing(400, seed=0)  # 400 block rows: more than one level
    s = packing.spheres
    x = s.position * np.array([1.0, 1.0, 0.97])
    walls = die_walls(packing.die_radius, 0.97 * packing.height)
    system = StepSystem(Spheres(x, s.radius, s.E, s.nu), walls, ContactLaw(), 0.5 * s.radius.min())
    J = system.evaluate(x, None, system.contacts(x), jacobian=True, geometric="psd").J
    M = (-J + sp.identity(J.shape[0])).tocsr()
    b = np.random.default_rng(2).normal(size=M.shape[0])
    applied = []
    for seed in (1, 2):  # the legacy global generator, which pyamg draws from
        np.random.seed(seed)  # noqa: NPY002
        untouched = np.random.rand()  # noqa: NPY002
        np.random.seed(seed)  # noqa: NPY002
        solver = LinearSolver(direct_max=0)
        applied.append(solver.preconditioner(M)(b))
        assert len(solver.hierarchy.levels) > 1
        assert np.random.rand() == untouched  # noqa: NPY002
    assert np.array_equal(applied[0], applied[1])


class _StalePreconditioner(LinearSolver):
    """A preconditioner far too weak for the stiffness (as a multigrid hierarchy kept from an
    earlier load step can be): its gradient step, the first trust radius, is tiny."""

    def preconditioner(self, M):
        scale = 1e-12 / float(M.diagonal().max())
        return lambda r: scale * r


def test_newton_converges_from_steps_below_the_round_off_of_the_energy():
    """Near equilibrium a short step changes the energy by less than its round-off; the
    decrease is then measured from the forces (trapezoidal rule), so the trust region grows
    back. Measured as an energy difference it read 0, every step was rejected and the radius
    shrank for 200 iterations (N = 10,000, from a residual of 1e-6)."""
    packing = random_packing(40, seed=0)
    walls = die_walls(packing.die_radius, 0.96 * packing.height)
    s = packing.spheres
    x = s.position * np.array([1.0, 1.0, 0.96])
    law = ContactLaw("hertz")
    ref = solve_step(Spheres(x, s.radius, s.E, s.nu), walls, law, tol=1e-12)
    R_min = float(s.radius.min())
    start = ref.position + 1e-9 * R_min * np.random.default_rng(1).normal(size=x.shape)
    system = StepSystem(Spheres(start, s.radius, s.E, s.nu), walls, law, 0.5 * R_min)
    contacts = system.contacts(start.copy())
    out = system.evaluate(start.copy(), None, contacts, energy=True)
    assert relative_residual(out.r, None, out.P) > 1e-7
    *_, res, iterations, _ = _minimise_energy(
        system,
        start.copy(),
        contacts,
        _StalePreconditioner(),
        StepControl(
            tol=1e-11, max_iter=200, longest_move=0.25 * R_min, R_min=R_min, regularisation=1e-9
        ),
    )
    assert res <= 1e-11
    assert iterations < 100


def test_newton_stalled_after_fire_hands_back_to_fire_and_the_step_converges(monkeypatch):
    """A Newton polish that does not halve its residual in ``newton_patience`` iterations (here:
    a useless preconditioner, at N = 10,000 a saddle) returns to FIRE at a tighter tolerance."""
    packing = random_packing(40, seed=0)
    walls = die_walls(packing.die_radius, 0.96 * packing.height)
    s = packing.spheres
    start = Spheres(s.position * np.array([1.0, 1.0, 0.96]), s.radius, s.E, s.nu)
    tolerances = []
    fire = hertz_module.fire_predictor
    fire_tol_default = SolverOptions().fire_tol

    def counted(*args, fire_tol=None, **kwargs):
        tolerances.append(fire_tol)
        return fire(*args, fire_tol=fire_tol, **kwargs)

    monkeypatch.setattr(hertz_module, "fire_predictor", counted)
    law = ContactLaw("hertz")
    result = solve_step(start, walls, law, tol=1e-9, linear_solver=_StalePreconditioner())
    assert result.converged
    assert tolerances[0] == fire_tol_default
    assert len(tolerances) >= 2
    assert all(b <= a for a, b in zip(tolerances, tolerances[1:], strict=False))
    assert tolerances[1] < fire_tol_default
    assert tolerances[-1] >= 1e-9
