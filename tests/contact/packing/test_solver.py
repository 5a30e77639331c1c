"""Solver internals: analytic Jacobian, force balance and die compaction of a small packing."""

from __future__ import annotations

import numpy as np
import pytest

from contact.packing import ContactLaw, Spheres
from contact.packing import _solver as S
from contact.packing._die import die_compaction, die_walls, random_packing


@pytest.mark.parametrize(("kind", "terms"), [("hertz", 1), ("nonlocal", 1), ("nonlocal", 3)])
def test_jacobian_matches_finite_differences(kind, terms):
    rng = np.random.default_rng(0)
    n = 10
    x = rng.uniform([-0.5, -0.5, 0.1], [0.5, 0.5, 0.9], (n, 3))
    R = rng.uniform(0.25, 0.35, n)
    E, nu = rng.uniform(1, 2, n), rng.uniform(0.2, 0.45, n)
    walls = die_walls(0.75, 1.0)
    law = ContactLaw(kind, terms)
    system = S._System(Spheres(x.copy(), R, E, nu), walls, law, 0.3)
    contacts = system.contacts(x.copy())
    P = None
    if law.nonlocal_:
        P = S.evaluate_law(contacts.gamma, contacts)[1] * rng.uniform(0.5, 1.5, len(contacts))
    J = system.evaluate(x.copy(), P, contacts, True)["J"].toarray()
    z0 = np.r_[x.ravel(), [] if P is None else P]

    def residual(z):
        xx = z[: 3 * n].reshape(-1, 3)
        c = S.detect_contacts(Spheres(xx, R, E, nu), walls, terms, 0.3, system.pairs)
        return system.evaluate(xx, z[3 * n :] if law.nonlocal_ else None, c, False)["r"]

    h = 1e-7
    J_fd = np.column_stack(
        [(residual(z0 + h * e) - residual(z0 - h * e)) / (2 * h) for e in np.eye(z0.size)]
    )
    np.testing.assert_allclose(J, J_fd, atol=1e-6 * np.abs(J).max())


@pytest.fixture(scope="module")
def small_run():
    packing = random_packing(30, density=0.6, seed=3)
    return packing, die_compaction(
        packing, ContactLaw("hertz"), target_density=0.75, loading_steps=3, unloading_steps=2
    )


def test_small_packing_compacts_and_unloads(small_run):
    packing, ds = small_run
    assert np.all(np.isfinite(ds.punch_pressure_MPa))
    assert np.all(ds.residual <= 1e-8)
    loading = ds.punch_pressure_MPa.values[:4]
    assert np.all(np.diff(loading) > 0)
    assert ds.relative_density.values[3] == pytest.approx(0.75)
    assert ds.relative_density.values[-1] == pytest.approx(packing.relative_density)


def test_small_packing_is_reproducible(small_run):
    packing, ds = small_run
    again = random_packing(30, density=0.6, seed=3)
    np.testing.assert_array_equal(again.spheres.position, packing.spheres.position)
    ds2 = die_compaction(
        again, ContactLaw("hertz"), target_density=0.75, loading_steps=3, unloading_steps=2
    )
    np.testing.assert_array_equal(ds2.punch_pressure_MPa, ds.punch_pressure_MPa)


def test_force_balance_of_the_converged_packing(small_run):
    packing, _ = small_run
    walls = die_walls(packing.die_radius, packing.height)
    result = S.solve_step(packing.spheres, walls, ContactLaw("hertz"))
    c, P = result.contacts, result.force
    net = np.zeros((len(packing.spheres), 3))
    np.add.at(net, c.i, -P[:, None] * c.n)
    pair = c.j >= 0
    np.add.at(net, c.j[pair], P[pair, None] * c.n[pair])
    assert result.converged
    assert np.abs(net).max() <= 1e-8 * P[P > 0].mean()
