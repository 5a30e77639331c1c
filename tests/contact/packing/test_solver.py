"""Solver internals: analytic Jacobian, force balance and die compaction of a small packing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contact.curvature import corrected_contact
from contact.nonlocal_contact import nonlocal_compliance
from contact.packing import ContactLaw, SolverOptions, Spheres, solve_step
from contact.packing import _coupled as coupled_module
from contact.packing import _fire as K
from contact.packing import _jamming as J
from contact.packing import _march as march_module
from contact.packing import _nonlocal as nonlocal_module
from contact.packing import _predictor as F
from contact.packing._contacts import (
    candidate_pairs,
    detect_contacts,
    evaluate_law,
    nonlocal_sum,
    triplets,
)
from contact.packing._die import die_compaction, die_walls, random_packing, spatial_order
from contact.packing._system import StepSystem, relative_residual

OPTIONS = SolverOptions()


@pytest.mark.parametrize(("kind", "terms"), [("hertz", 1), ("nonlocal", 1), ("nonlocal", 3)])
def test_jacobian_matches_finite_differences(kind, terms):
    rng = np.random.default_rng(0)
    n = 10
    x = rng.uniform([-0.5, -0.5, 0.1], [0.5, 0.5, 0.9], (n, 3))
    R = rng.uniform(0.25, 0.35, n)
    E, nu = rng.uniform(1, 2, n), rng.uniform(0.2, 0.45, n)
    walls = die_walls(0.75, 1.0)
    law = ContactLaw(kind, terms)
    system = StepSystem(Spheres(x.copy(), R, E, nu), walls, law, 0.3)
    contacts = system.contacts(x.copy())
    P = None
    if law.nonlocal_:
        P = evaluate_law(contacts.gamma, contacts)[1] * rng.uniform(0.5, 1.5, len(contacts))
    J = system.evaluate(x.copy(), P, contacts, jacobian=True).J.toarray()
    z0 = np.r_[x.ravel(), [] if P is None else P]

    def residual(z):
        xx = z[: 3 * n].reshape(-1, 3)
        c = detect_contacts(Spheres(xx, R, E, nu), walls, terms, 0.3, system.pairs)
        return system.evaluate(xx, z[3 * n :] if law.nonlocal_ else None, c).r

    h = 1e-7
    J_fd = np.column_stack(
        [(residual(z0 + h * e) - residual(z0 - h * e)) / (2 * h) for e in np.eye(z0.size)]
    )
    np.testing.assert_allclose(J, J_fd, atol=1e-6 * np.abs(J).max())


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(2, 80), st.floats(0.0, 0.3))
def test_verlet_list_holds_exactly_the_pairs_within_the_skin(seed, n, skin):
    """Against all pairs: polydisperse radii (the tree's query radius is that of the two
    largest), gaps below the skin, each pair once with i < j."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1.0, 1.0, (n, 3))
    R = rng.uniform(0.05, 0.3, n)
    i, j = candidate_pairs(x, R, skin)
    a, b = np.triu_indices(n, 1)
    gap = np.linalg.norm(x[a] - x[b], axis=1) - R[a] - R[b]
    expected = {(p, q) for p, q, g in zip(a, b, gap, strict=True) if g < skin}
    assert np.all(i < j)
    assert len(set(zip(i.tolist(), j.tolist(), strict=True))) == i.size
    assert set(zip(i.tolist(), j.tolist(), strict=True)) == expected


def test_packing_forces_match_finite_differences_of_the_energy():
    rng = np.random.default_rng(1)
    n = 12
    x = rng.uniform([-0.4, -0.4, 0.1], [0.4, 0.4, 0.9], (n, 3))
    R = rng.uniform(0.2, 0.3, n)
    i, j = candidate_pairs(x, R, 0.1)
    F = np.zeros_like(x)
    U0 = K._forces(x, R, 0.6, 1.0, i, j, F)
    assert U0 > 0.0
    h = 1e-7
    F_fd = np.zeros_like(x)
    for k in range(n):
        for a in range(3):
            xp, xm = x.copy(), x.copy()
            xp[k, a] += h
            xm[k, a] -= h
            scratch = np.zeros_like(x)
            F_fd[k, a] = -(
                K._forces(xp, R, 0.6, 1.0, i, j, scratch)
                - K._forces(xm, R, 0.6, 1.0, i, j, scratch)
            ) / (2 * h)
    np.testing.assert_allclose(F, F_fd, atol=1e-6 * np.abs(F).max())


def test_random_packing_is_just_below_jamming():
    packing = random_packing(40, seed=0)
    x, R = packing.spheres.position, packing.spheres.radius
    # free: no load at the packing's height (overlaps at most the requested 1e-4 R_min)
    assert J._max_overlap(x, R, packing.die_radius, packing.height) <= 1e-4 * R.min()
    # lowering the punch by 0.5 % (beyond the 0.2 % bisection tolerance) jams it: overlaps
    # remain at a force-balanced minimum of U
    y = x.copy()
    y[:, 2] *= 0.995
    _, worst = J.relax(
        y, R, packing.die_radius, 0.995 * packing.height, f_tol=1e-12 * R.min(), rel_tol=1e-3
    )
    assert worst > 1e-4 * R.min()


@pytest.mark.parametrize("jammed", [False, True])
def test_random_packing_numbers_neighbours_close_together(jammed):
    packing = random_packing(1500, seed=2, jammed=jammed)
    x, R = packing.spheres.position, packing.spheres.radius
    i, j = candidate_pairs(x, R, R.min())
    # in random order the index distance of two neighbours would be N / 3 on average
    assert np.mean(np.abs(i - j)) < 0.1 * len(R)
    assert np.median(np.abs(i - j)) < 0.01 * len(R)
    order = spatial_order(x)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(R)))
    shuffled = np.random.default_rng(0).permutation(len(R))
    again = shuffled[spatial_order(x[shuffled])]
    k, m = candidate_pairs(x[again], R[again], R.min())
    assert np.mean(np.abs(k - m)) < 0.1 * len(R)
    assert np.median(np.abs(k - m)) < 0.01 * len(R)


@pytest.fixture(scope="module")
def small_run():
    packing = random_packing(30, seed=3)
    return packing, die_compaction(
        packing, ContactLaw("hertz"), target_density=0.7, loading_steps=4, unloading_steps=2
    )


def test_small_packing_compacts_and_unloads(small_run):
    packing, ds = small_run
    loading = ds.punch_pressure_MPa.values[:5]
    assert np.all(np.isfinite(loading))
    assert np.all(np.diff(loading) > 0)
    solved = np.isfinite(ds.residual.values)
    assert np.all(ds.residual.values[solved] <= 1e-8)
    assert ds.relative_density.values[4] == pytest.approx(0.7)
    # half-way back the packing still carries load, less than it did at that height loading
    assert ds.punch_displacement_mm.values[5] == pytest.approx(ds.punch_displacement_mm.values[2])
    assert 0.0 < ds.punch_pressure_MPa.values[5] < ds.punch_pressure_MPa.values[4]


def test_small_packing_is_reproducible(small_run):
    packing, ds = small_run
    again = random_packing(30, seed=3)
    np.testing.assert_array_equal(again.spheres.position, packing.spheres.position)
    ds2 = die_compaction(
        again, ContactLaw("hertz"), target_density=0.7, loading_steps=4, unloading_steps=2
    )
    np.testing.assert_array_equal(ds2.punch_pressure_MPa, ds.punch_pressure_MPa)


@pytest.mark.parametrize("terms", [1, 4])
def test_nonlocal_packing_compacts_stiffer_than_hertz(small_run, terms):
    packing, hertz = small_run
    ds = die_compaction(
        packing,
        ContactLaw("nonlocal", terms, terms > 1),
        target_density=0.7,
        loading_steps=4,
        unloading_steps=0,
    )
    loading = ds.punch_pressure_MPa.values
    assert np.all(np.isfinite(loading))
    assert np.all(ds.residual.values <= 1e-8)
    assert np.all(np.diff(loading) > 0)
    # the nonlocal displacements of a confined particle stiffen the die response (Ch. 2.5)
    assert loading[-1] > hertz.punch_pressure_MPa.values[4]


def test_force_balance_of_the_converged_packing(small_run):
    packing, _ = small_run
    # the packing is free at its own height; 3 % down it carries load
    walls = die_walls(packing.die_radius, 0.97 * packing.height)
    x = packing.spheres.position.copy()
    x[:, 2] *= 0.97
    spheres = Spheres(x, packing.spheres.radius, packing.spheres.E, packing.spheres.nu)
    result = solve_step(spheres, walls, ContactLaw("hertz"))
    assert not result.unloaded
    c, P = result.contacts, result.force
    net = np.zeros((len(spheres), 3))
    np.add.at(net, c.i, -P[:, None] * c.n)
    pair = c.j >= 0
    np.add.at(net, c.j[pair], P[pair, None] * c.n[pair])
    assert result.converged
    assert np.abs(net).max() <= 1e-8 * P[P > 0].mean()


def test_relax_reaches_a_force_balanced_minimum():
    packing = random_packing(40, seed=0)
    R = packing.spheres.radius
    x = packing.spheres.position.copy()
    x[:, 2] *= 0.97
    h = 0.97 * packing.height
    i, j = candidate_pairs(x, R, R.min())
    F = np.zeros_like(x)
    U_start = K._forces(x, R, packing.die_radius, h, i, j, F)
    y, _ = J.relax(x, R, packing.die_radius, h, f_tol=1e-14 * R.min(), rel_tol=1e-7)
    i, j = candidate_pairs(y, R, R.min())
    local = np.empty((K._PAIR_BLOCKS, len(R), 3))
    ps, ws = np.zeros(i.size), np.zeros((len(R), 3))
    U, mean_force, _ = K._overlap_forces(y, R, packing.die_radius, h, i, j, ps, ws, F, local)
    assert 0.0 < U < U_start
    assert np.abs(F).max() <= 1e-7 * mean_force


def _violent_start(n=40, squeeze=0.8):
    """A random packing squeezed by 20 %: deep overlaps, fast rearrangements."""
    packing = random_packing(n, seed=0)
    R = packing.spheres.radius
    x = packing.spheres.position.copy()
    x[:, 2] *= squeeze
    return x, R, packing.die_radius, squeeze * packing.height


def _fire_calls(x, R, die_radius, h, i, j, chunks, max_move=np.inf):
    """FIRE from rest in calls of ``chunks`` steps, carrying the velocities and the state."""
    v, state = np.zeros_like(x), np.array([0.02, 0.1, 0.0, 0.1, 0.0])
    ps, ws = np.zeros(i.size), np.zeros((len(R), 3))
    for steps in chunks:
        done, _ = K.fire_relax(x, v, state, R, die_radius, h, i, j, ps, ws, 0.0, max_move, steps)
    return x, done


def test_fire_in_short_calls_follows_the_trajectory_of_one_call():
    """The followed shifts run FIRE in calls of a few steps: the state carried across them
    (time step, its bound, the count of steps that times the stiffness refresh) makes the
    split run the same dynamics as one call."""
    x, R, die_radius, h = _violent_start()
    i, j = candidate_pairs(x, R, 10.0 * R.max())  # no particle leaves this list
    one, _ = _fire_calls(x.copy(), R, die_radius, h, i, j, [300])
    split, _ = _fire_calls(x.copy(), R, die_radius, h, i, j, [7, 5] * 25)
    assert np.abs(one - x).max() > R.min()  # the particles did move
    np.testing.assert_allclose(split, one, rtol=0.0, atol=1e-12 * R.min())


def test_fire_stops_before_a_particle_moves_past_max_move():
    """The Verlet list of :func:`relax` stays valid: a FIRE call returns before any particle
    is farther than ``max_move`` from where it started, even from deep overlaps."""
    x, R, die_radius, h = _violent_start()
    i, j = candidate_pairs(x, R, R.min())
    max_move = 0.3 * R.min()
    y, steps = _fire_calls(x.copy(), R, die_radius, h, i, j, [100_000], max_move)
    assert steps < 100_000
    moved = np.linalg.norm(y - x, axis=1).max()
    assert max_move - 2 * K.STEP_CAP * R.min() < moved <= max_move


def _compressed(n=30, seed=3, squeeze=0.97):
    packing = random_packing(n, seed=seed)
    walls = die_walls(packing.die_radius, squeeze * packing.height)
    x = packing.spheres.position.copy()
    x[:, 2] *= squeeze
    return (
        packing,
        walls,
        Spheres(x, packing.spheres.radius, packing.spheres.E, packing.spheres.nu),
    )


def test_fire_with_held_shifts_balances_the_shifted_forces():
    """The FIRE predictor of the nonlocal fixed point minimises the shifted overlaps."""
    packing, walls, spheres = _compressed()
    system = StepSystem(spheres, walls, ContactLaw(), 0.5 * spheres.radius.min())
    x = spheres.position.copy()
    c = system.contacts(x)
    closed = c.gamma > 0
    shift = 0.3 * c.gamma[closed].mean() * np.random.default_rng(0).uniform(-1, 1, len(c))
    system.set_shift(c, shift)
    y, c_y = F.fire_predictor(system, x, c, 1e-8, options=OPTIONS)
    shifted = system.evaluate(y, None, c_y)
    assert relative_residual(shifted.r, None, shifted.P) <= 1.01 * OPTIONS.fire_tol
    system.shift = None
    plain = system.evaluate(y, None, c_y)
    assert relative_residual(plain.r, None, plain.P) > 1e3 * OPTIONS.fire_tol


@pytest.mark.parametrize("terms", [1, 4])
def test_nonlocal_fixed_point_solves_force_balance_and_contact_law(terms):
    """The converged state of the fixed point satisfies the coupled equations (Eq. 2.17)."""
    options = SolverOptions(coupled_newton_max=0)  # no fallback to the coupled Newton
    packing, walls, spheres = _compressed()
    result = solve_step(spheres, walls, ContactLaw("nonlocal", terms), options=options)
    _assert_nonlocal_equilibrium(result, spheres)


def test_first_inner_solve_of_the_fixed_point_stops_at_a_hundredth_of_the_start_residual(
    monkeypatch,
):
    """An inexact fixed point from its first iterate: the held-shift Newton iteration is asked
    for a hundredth of the coupled residual of the start, not of ``tol`` (which cost a
    10,000-sphere step 190 s), and the step still converges to ``tol``."""
    starts, tolerances = [], []
    fixed_point, newton = nonlocal_module._fixed_point, nonlocal_module._stationary_newton

    def spy_fixed_point(inner, system, x, contacts, solver, control):
        # the coupled residual of the start, from the forces of the held shifts
        held = inner.evaluate(x, None, contacts)
        full = system.evaluate(x, held.P, contacts)
        starts.append(relative_residual(full.r[: 3 * system.N], full.r_law, full.P))
        tolerances.append([])
        return fixed_point(inner, system, x, contacts, solver, control)

    def spy_newton(system, x, contacts, solver, control):
        tolerances[-1].append(control.tol)
        return newton(system, x, contacts, solver, control)

    monkeypatch.setattr(nonlocal_module, "_fixed_point", spy_fixed_point)
    monkeypatch.setattr(nonlocal_module, "_stationary_newton", spy_newton)
    packing, walls, spheres = _compressed()
    tol = 1e-8
    result = solve_step(spheres, walls, ContactLaw("nonlocal", 4), tol=tol)
    _assert_nonlocal_equilibrium(result, spheres)
    assert starts[0] > 100.0 * tol  # the start is off balance
    for start, asked in zip(starts, tolerances, strict=True):
        assert asked[0] == pytest.approx(1e-2 * max(tol, start), rel=1e-12)


def test_coupled_newton_with_gmres_converges_from_a_fixed_point_iterate(monkeypatch):
    """The polish of systems too large for LU: block-preconditioned GMRES Newton steps."""
    options = SolverOptions(
        coupled_newton_max=0,  # no sparse LU of the coupled Jacobian
        coupled_krylov_start=1.0,
        fixed_point_iterations=1,  # the fixed point cannot converge
    )
    calls = []
    krylov = coupled_module._coupled_krylov
    spy = lambda *a: calls.append(1) or krylov(*a)  # noqa: E731
    monkeypatch.setattr(coupled_module, "_coupled_krylov", spy)
    packing, walls, spheres = _compressed()
    result = solve_step(spheres, walls, ContactLaw("nonlocal", 4), options=options)
    assert calls
    _assert_nonlocal_equilibrium(result, spheres)


def _assert_nonlocal_equilibrium(result, spheres):
    assert result.converged and not result.unloaded
    c, P = result.contacts, result.force
    mean = P[P > 0].mean()
    net = np.zeros((len(spheres), 3))
    np.add.at(net, c.i, -P[:, None] * c.n)
    pair = c.j >= 0
    np.add.at(net, c.j[pair], P[pair, None] * c.n[pair])
    assert np.abs(net).max() <= 1e-8 * mean
    # the contact law recomputed from its definition: P_c = P_n(gamma_c + sum_o P_o / n_NL)
    t = triplets(c)
    s = spheres
    theta = np.arccos(t.cos_theta)
    gamma_nl = np.bincount(
        t.c, nonlocal_compliance(theta, s.E[t.k], s.nu[t.k], s.radius[t.k]) * P[t.o], len(c)
    )
    _, P_law = corrected_contact(c.gamma + gamma_nl, c.coeffs, c.E_star)
    assert np.abs(P - P_law).max() <= 1e-8 * mean
    assert np.abs(gamma_nl[P > 0]).max() > 1e-3 * c.gamma[P > 0].max()  # a real correction


def _eq_2_17(c, P, s):
    """gamma_NL of every contact by Eq. 2.17 over the triplets, from the compliance of Eq. 2.18."""
    t = triplets(c)
    theta = np.arccos(t.cos_theta)
    return np.bincount(
        t.c, nonlocal_compliance(theta, s.E[t.k], s.nu[t.k], s.radius[t.k]) * P[t.o], len(c)
    )


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_compiled_nonlocal_sum_is_eq_2_17(seed):
    """The compiled sum of the nonlocal displacements equals Eq. 2.17 summed over the triplets,
    for a mixture (per-particle E, nu) with forces of either sign (Newton iterates)."""
    rng = np.random.default_rng(seed)
    _, walls, spheres = _compressed(squeeze=0.95)
    n = len(spheres)
    s = Spheres(
        spheres.position, spheres.radius, rng.uniform(1.0, 3.0, n), rng.uniform(0.2, 0.45, n)
    )
    c = StepSystem(s, walls, ContactLaw("nonlocal"), 0.5 * s.radius.min()).contacts(s.position)
    P = rng.normal(size=len(c)) * (rng.uniform(size=len(c)) < 0.8)
    expected = _eq_2_17(c, P, s)
    assert triplets(c).c.size > 2 * len(c) and (c.j < 0).any()  # pairs and walls share particles
    np.testing.assert_allclose(
        nonlocal_sum(c, P, s), expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max()
    )


@settings(max_examples=50, deadline=None)
@given(gamma=st.floats(1e-6, 0.05), R=st.floats(0.05, 0.2))
def test_hertz_force_is_the_one_term_law_and_its_approach_the_inverse(gamma, R):
    """FIRE's force (n = 1) as the packing law computes it, and the approach of a force."""
    x = np.array([[0.0, 0.0, R - 0.5 * gamma], [0.0, 0.0, 2.1 * R - gamma]])
    spheres = Spheres(x, np.array([R, 1.1 * R]), 2.0, 0.3)
    c = detect_contacts(spheres, die_walls(5.0, 10.0), 1, 0.5 * R, None)
    closed = c.gamma > 0
    assert np.any(closed & (c.j >= 0)) and np.any(closed & (c.j < 0))  # the pair and the punch
    P = F._hertz_force(c.gamma, c)
    np.testing.assert_allclose(P, evaluate_law(c.gamma, c)[1], rtol=1e-12, atol=0.0)
    back = F._hertz_approach(P, c)
    np.testing.assert_allclose(back[closed], c.gamma[closed], rtol=1e-10)


@pytest.mark.parametrize("terms", [1, 4])
def test_damped_nonlocal_dynamics_settle_at_the_nonlocal_equilibrium(terms):
    """FIRE with shifts that follow the state comes to rest where the n-term nonlocal law holds.

    At rest the held shifts are gamma_NL of the forces (Eq. 2.17) and the forces of the
    n-term law at gamma + gamma_NL balance every particle: both recomputed here from their
    definitions, to the FIRE tolerance.
    """
    packing, walls, spheres = _compressed()
    margin = 0.5 * spheres.radius.min()
    law = ContactLaw("nonlocal", terms)
    coupled = StepSystem(spheres, walls, law, margin)
    held = StepSystem(spheres, walls, ContactLaw("hertz", terms), margin)
    x = spheres.position.copy()
    c = held.contacts(x)
    held.set_shift(c, np.zeros(len(c)))
    y, c = F.fire_predictor(
        held, x, c, 1e-8, options=OPTIONS, start_tol=0.0, coupled=coupled, follow_tol=0.0
    )
    s = held.shift_on(c)
    P = evaluate_law(c.gamma + s, c)[1]
    mean = P[P > 0].mean()
    gamma_nl = _eq_2_17(c, P, spheres)
    _, P_law = corrected_contact(c.gamma + gamma_nl, c.coeffs, c.E_star)
    assert np.abs(P - P_law).max() <= 1e-4 * mean
    net = np.zeros((len(spheres), 3))
    np.add.at(net, c.i, -P[:, None] * c.n)
    pair = c.j >= 0
    np.add.at(net, c.j[pair], P[pair, None] * c.n[pair])
    assert np.abs(net).max() <= 1e-4 * mean
    assert np.abs(gamma_nl[P > 0]).max() > 1e-3 * c.gamma[P > 0].max()  # a real correction


def _subset(c, keep):
    return type(c)(**{f.name: getattr(c, f.name)[keep] for f in dataclasses.fields(c)})


@pytest.mark.parametrize("terms", [1, 4])
def test_followed_shifts_step_towards_the_n_term_nonlocal_force(terms):
    """An update of the followed shifts, on FIRE's Verlet list and the three walls of every
    particle, is the mixed step towards the shifts at which the one-term force equals the
    n-term force at gamma + gamma_NL (Eq. 2.17), recomputed here from the definitions on the
    solver's contacts within its margin: for a new list (shifts carried by contact key) and
    for the same list with the particles moved (geometry refreshed)."""
    _, walls, spheres = _compressed(squeeze=0.95)
    R = spheres.radius
    margin = 0.5 * R.min()
    coupled = StepSystem(spheres, walls, ContactLaw("nonlocal", terms), margin)
    held = StepSystem(
        Spheres(spheres.position.copy(), R, spheres.E, spheres.nu),
        walls,
        ContactLaw("hertz", terms),
        margin,
    )
    rng = np.random.default_rng(1)
    x = spheres.position.copy()
    c = held.contacts(x)
    held.set_shift(c, 0.3 * c.gamma[c.gamma > 0].mean() * rng.uniform(-1.0, 1.0, len(c)))
    follow = F._FollowedShifts(coupled, held, OPTIONS)
    i, j = candidate_pairs(x, R, R.min())
    for moved in (False, True, True):
        if moved:
            x = x + rng.uniform(-0.02, 0.02, x.shape) * R.min()
        c = held.contacts(x)
        c = _subset(c, c.gamma > -margin)  # the solver's list may hold pairs that moved apart
        now = held.shift_on(c)
        P = F._hertz_force(c.gamma + now, c)
        gamma_eff = c.gamma + _eq_2_17(c, P, spheres)
        _, Pn = corrected_contact(np.maximum(gamma_eff, 0.0), c.coeffs, c.E_star)
        target = np.where(Pn > 0, F._hertz_approach(Pn, c), gamma_eff) - c.gamma
        expected = now + OPTIONS.follow_mixing * (target - now)
        ps, ws, change, steps = follow(x, i, j)
        follow.store()
        assert (P > 0).sum() > len(spheres) and steps == OPTIONS.follow_interval
        assert change == pytest.approx(np.abs(P - Pn).max() / P[P > 0].mean(), rel=1e-9)
        scale = np.abs(expected).max()
        np.testing.assert_allclose(held.shift_on(c), expected, rtol=0.0, atol=1e-12 * scale)
        # as FIRE gets them: by candidate pair, and per particle die, bottom, top
        pair = c.j >= 0
        keys, wanted = i * len(spheres) + j, c.i[pair] * len(spheres) + c.j[pair]
        order = np.argsort(keys)
        m = order[np.searchsorted(keys[order], wanted)]
        assert np.array_equal(keys[m], wanted)
        np.testing.assert_allclose(ps[m], expected[pair], rtol=0.0, atol=1e-12 * scale)
        column = np.array([1, 2, 0])[c.wall[~pair]]  # die_walls: bottom, top, die
        np.testing.assert_allclose(
            ws[c.i[~pair], column], expected[~pair], rtol=0.0, atol=1e-12 * scale
        )
        i, j = (i.copy(), j.copy()) if not moved else (i, j)  # first a new list, then the same


def test_update_interval_halves_only_while_the_residual_stops_falling():
    """The interval of the followed shifts stays while the residual falls and halves, down to
    ``follow_interval_min``, for every ``follow_patience`` updates without a new low (an
    oscillation)."""
    falling = F._UpdateInterval(OPTIONS)
    assert {falling.after(0.5**k) for k in range(500)} == {OPTIONS.follow_interval}
    stalled = F._UpdateInterval(OPTIONS)
    wait = OPTIONS.follow_patience
    steps = [stalled.after(0.1 * (1.0 + 0.5 * (k % 2))) for k in range(6 * wait + 1)]
    assert steps[:wait] == [OPTIONS.follow_interval] * wait
    assert steps[wait] == OPTIONS.follow_interval // 2  # PATIENCE updates after the first low
    assert steps[-1] == min(steps) == OPTIONS.follow_interval_min
    again = F._UpdateInterval(OPTIONS)
    for _ in range(wait + 1):
        again.after(0.1)
    assert again.after(0.01) == OPTIONS.follow_interval // 2  # a new low keeps the shorter lag


@pytest.mark.parametrize("seed", [3, 5])
def test_nonlocal_die_compaction_reaches_relative_density_0_9(seed):
    """The corrected nonlocal law (4 terms, a') compacts a small packing to 0.9, every load
    step converged to tolerance (the target of issue 6 in small)."""
    packing = random_packing(40, seed=seed)
    ds = die_compaction(
        packing,
        ContactLaw("nonlocal", 4, True),
        target_density=0.9,
        loading_steps=6,
        unloading_steps=0,
    )
    assert ds.relative_density.values[-1] == pytest.approx(0.9)
    assert np.all(ds.residual.values <= 1e-8)
    assert np.all(np.diff(ds.punch_pressure_MPa.values) > 0)


def test_solver_options_are_frozen_and_reach_every_load_step(monkeypatch):
    """die_compaction hands its SolverOptions to solve_step for every sub-step."""
    options = SolverOptions(fire_tol=2e-6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.fire_tol = 1e-6
    seen = []
    solve = march_module.solve_step

    def spy(*args, **kwargs):
        seen.append(kwargs.get("options"))
        return solve(*args, **kwargs)

    monkeypatch.setattr(march_module, "solve_step", spy)
    packing = random_packing(30, seed=3)
    ds = die_compaction(
        packing,
        ContactLaw("hertz"),
        target_density=0.62,
        loading_steps=2,
        unloading_steps=0,
        options=options,
    )
    assert np.all(ds.residual.values <= 1e-8)
    assert len(seen) >= 3 and all(o is options for o in seen)
