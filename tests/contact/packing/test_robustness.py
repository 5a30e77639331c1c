"""Packing solver robustness: rattlers, unjamming on unloading, cut-back, reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from contact.packing import ContactLaw, Spheres, die_compaction, random_packing, solve_step
from contact.packing._die import die_walls

# packings whose first load step failed before rattlers, unjamming and the wall stiffness of
# the jamming energy were handled
CASES = [(40, 0), (30, 1), (30, 3)]


def _run(n, seed):
    packing = random_packing(n, seed=seed)
    ds = die_compaction(
        packing, ContactLaw("hertz"), target_density=0.62, loading_steps=3, unloading_steps=3
    )
    return packing, ds


@pytest.fixture(scope="module", params=CASES, ids=[f"n{n}-seed{s}" for n, s in CASES])
def run(request):
    return (*request.param, *_run(*request.param))


def test_every_step_converges_to_tolerance(run):
    *_, ds = run
    assert np.all(np.isfinite(ds.punch_pressure_MPa.values))
    assert np.all(ds.residual.values <= 1e-8)
    loading = ds.punch_pressure_MPa.values[:4]
    assert np.all(np.diff(loading) > 0)


def test_unloading_to_the_start_ends_without_load(run):
    *_, ds = run
    # back at the jamming height, after rearrangements under load, the packing no longer
    # fills the die: a clean zero-force state, not nan
    last = ds.isel(step=-1)
    assert float(last.punch_displacement_mm) == pytest.approx(0.0)
    for name in ("punch_pressure_MPa", "bottom_pressure_MPa", "wall_pressure_MPa"):
        assert np.isfinite(float(last[name]))
    unloading = ds.punch_pressure_MPa.values[3:]
    assert np.all(np.diff(unloading) <= 0)
    assert unloading[-1] < 1e-2 * unloading[0]


def test_same_seed_gives_identical_dataset(run):
    n, seed, _, ds = run
    _, again = _run(n, seed)
    assert again.identical(ds)


def test_force_balance_at_every_converged_step():
    packing = random_packing(30, seed=1)
    law = ContactLaw("hertz")
    previous, previous_height = None, packing.height
    for s in np.linspace(0.0, 0.06 * packing.height, 4):
        height = packing.height - s
        x = packing.spheres.position.copy() if previous is None else previous.position.copy()
        if previous is not None:
            x[:, 2] *= height / previous_height
        spheres = Spheres(x, packing.spheres.radius, packing.spheres.E, packing.spheres.nu)
        result = solve_step(spheres, die_walls(packing.die_radius, height), law, previous=previous)
        assert result.converged
        previous, previous_height = result, height
        c, P = result.contacts, result.force
        # the packing starts just below jamming: no load until the punch moves
        assert result.unloaded == (s == 0.0)
        if result.unloaded:
            assert np.all(P == 0.0)
            continue
        net = np.zeros((len(spheres), 3))
        np.add.at(net, c.i, -P[:, None] * c.n)
        pair = c.j >= 0
        np.add.at(net, c.j[pair], P[pair, None] * c.n[pair])
        assert np.abs(net).max() <= 1e-8 * P[P > 0].mean()


def test_regularisation_does_not_change_the_converged_forces():
    packing = random_packing(30, seed=1)
    walls = die_walls(packing.die_radius, 0.95 * packing.height)
    x = packing.spheres.position.copy()
    x[:, 2] *= 0.95
    spheres = Spheres(x, packing.spheres.radius, packing.spheres.E, packing.spheres.nu)
    results = [
        solve_step(spheres, walls, ContactLaw("hertz"), regularisation=mu) for mu in (1e-9, 1e-5)
    ]
    assert all(r.converged for r in results)
    # same equilibrium: punch and die-wall forces agree (a rattler may sit anywhere in its
    # cage, so positions are not compared)
    for wall in (1, 2):
        total = [r.force[r.contacts.wall == wall].sum() for r in results]
        assert total[0] == pytest.approx(total[1], rel=1e-6)


def test_lifted_punch_gives_exact_zero_forces():
    packing = random_packing(30, seed=3)
    walls = die_walls(packing.die_radius, 1.05 * packing.height)
    result = solve_step(packing.spheres, walls, ContactLaw("nonlocal", 4, True))
    assert result.converged and result.unloaded
    assert np.all(result.force == 0.0)
    assert result.residual == 0.0
