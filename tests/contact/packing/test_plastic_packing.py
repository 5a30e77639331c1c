"""Path-dependent packing solver: elasto-plastic die compaction and unloading (issue 25)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contact import ContactError
from contact.packing import (
    ContactLaw,
    PlasticSteps,
    SolverOptions,
    die_compaction,
    die_walls,
    heckel_yield_pressure,
    random_packing,
    solve_step,
)
from contact.packing._history import ELASTIC_BRANCH, LOADING, BranchLaw
from contact.packing._plastic import _monotone

#: an MCC-like material of Table 3.1's range (E/sigma_y = 200)
MCC = {"E": 10000.0, "nu": 0.3, "sigma_y": 50.0}
LAW = ContactLaw("semimechanistic", sigma_y=MCC["sigma_y"], loading="DC")
RUN = {"target_density": 0.9, "loading_steps": 8, "unloading_steps": 4}


def _compaction():
    packing = random_packing(20, seed=1, E=MCC["E"], nu=MCC["nu"])
    return die_compaction(packing, LAW, **RUN)


@pytest.fixture(scope="module")
def run():
    return _compaction()


def test_compacts_to_the_target_and_unloads_to_zero_punch_force(run):
    ds = run
    assert ds.attrs["max_density"] == pytest.approx(RUN["target_density"])
    solved = np.isfinite(ds.residual.values)
    assert solved.all()
    assert np.all(ds.residual.values <= 1e-8)
    last = ds.isel(step=-1)
    assert str(last.phase.values) == "unloading"
    assert float(last.punch_pressure_MPa) <= 1e-3 * ds.attrs["max_punch_pressure_MPa"]
    assert ds.attrs["final_pressure_fraction"] <= 1e-3
    loading = ds.phase.values == "loading"
    assert ds.plastic_contacts.values[loading].max() > 0
    unloading = ds.phase.values == "unloading"
    # the first unloading step unloads (almost) every contact elastically
    first = np.flatnonzero(unloading)[0]
    assert ds.unloading_contacts.values[first] > 5 * ds.plastic_contacts.values[first]


def test_springback_and_residual_wall_pressure(run):
    a = run.attrs
    assert a["springback"] > 0.0
    assert a["unloaded_density"] < a["max_density"]
    assert a["residual_wall_pressure_MPa"] >= 0.0


def test_energy_balance_punch_work_is_stored_plus_plastic_work(run):
    work = run.punch_work_Nmm.values
    balance = run.elastic_energy_Nmm.values + run.dissipated_work_Nmm.values
    gap = np.diff(work - balance)
    # a loading step in which the punch force falls snapped through a rearrangement: the
    # energy it released is punch work no contact keeps; every other step balances to the
    # error of the Hermite rule over 8 coarse steps (test_single_particle checks fine steps)
    p = run.punch_pressure_MPa.values
    loading = run.phase.values[1:] == "loading"
    snap = loading & (np.diff(p) < 0.0)
    assert snap.sum() <= 1
    assert np.all(np.abs(gap[~snap]) <= 1e-2 * work.max())
    assert np.all(gap[snap] >= 0.0)  # released, not created
    assert run.attrs["energy_balance_error"] <= 6e-2
    # dissipated work does not fall while unloading elastically (SC-like regime of DC)
    assert run.dissipated_work_Nmm.values[-1] >= 0.99 * run.dissipated_work_Nmm.values.max()


def test_punch_work_of_every_loading_step_is_positive(run):
    # the limited slopes keep the Hermite correction within a quarter of the step's force
    # rise, so a step pressed on by a punch force >= 0 never does negative work
    work = np.diff(run.punch_work_Nmm.values)
    loading = run.phase.values[1:] == "loading"
    assert np.all(work[loading] > 0.0)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-10.0, 10.0),
    st.floats(-10.0, 10.0),
    st.floats(-1e3, 1e3),
    st.floats(-1e3, 1e3),
)
def test_limited_slopes_keep_the_hermite_cubic_monotone(F_a, F_b, m_a, m_b):
    h = 0.5
    secant = (F_b - F_a) / h
    m_a, m_b = _monotone(m_a, secant), _monotone(m_b, secant)
    u = np.linspace(0.0, 1.0, 401)
    cubic = (
        (2 * u**3 - 3 * u**2 + 1) * F_a
        + (u**3 - 2 * u**2 + u) * h * m_a
        + (-2 * u**3 + 3 * u**2) * F_b
        + (u**3 - u**2) * h * m_b
    )
    steps = np.diff(cubic) * np.sign(F_b - F_a)
    assert np.all(steps >= -1e-9 * (1.0 + abs(F_a) + abs(F_b)))
    # a smooth step's slopes are left alone
    assert _monotone(secant, secant) == pytest.approx(secant)


def test_compaction_is_reproducible(run):
    again = _compaction()
    np.testing.assert_array_equal(again.punch_pressure_MPa, run.punch_pressure_MPa)
    np.testing.assert_array_equal(again.dissipated_work_Nmm, run.dissipated_work_Nmm)
    assert again.attrs["springback"] == run.attrs["springback"]


def test_heckel_yield_pressure_of_a_heckel_material():
    # certified case: densities on Heckel's line with P_y = 80 MPa, plus a rearrangement start
    p = np.linspace(0.0, 200.0, 41)
    rho = 1.0 - np.exp(-(p / 80.0 + 0.5))
    rho[:5] = rho[:5] - 0.05 * np.linspace(1.0, 0.0, 5)
    fit = heckel_yield_pressure(p, rho)
    assert fit.yield_pressure == pytest.approx(80.0, rel=1e-10)
    assert fit.intercept == pytest.approx(0.5, rel=1e-10)
    assert fit.r2 == pytest.approx(1.0)
    with pytest.raises(ContactError, match="window"):
        heckel_yield_pressure(p[:2], rho[:2])


def test_heckel_fit_is_reported(run):
    assert run.attrs["heckel_yield_pressure_MPa"] > 0.0
    np.testing.assert_allclose(run.heckel, -np.log(1.0 - run.relative_density))


def test_branch_energy_is_the_integral_of_the_branch_force():
    packing = random_packing(12, seed=2, E=MCC["E"], nu=MCC["nu"])
    steps = PlasticSteps(LAW, packing.spheres)
    walls = die_walls(packing.die_radius, 0.8 * packing.height)
    result = steps.solve(packing.spheres, walls, LAW, tol=1e-8, max_iter=500)
    assert result.converged
    steps.accept(result, 0.0, 0.0)
    c = result.contacts
    for branch in (LOADING, ELASTIC_BRANCH):
        law = BranchLaw(steps.histories, c.key, np.full(len(c), branch))
        g = c.gamma * 0.9
        _, P, k, W = law.evaluate(g, c)
        h = 1e-7 * np.maximum(g, 1e-6)
        _, P1, _, W1 = law.evaluate(g + h, c)
        _, P0, _, W0 = law.evaluate(g - h, c)
        on = g > 0
        np.testing.assert_allclose(((W1 - W0) / (2 * h))[on], P[on], rtol=1e-5, atol=1e-12)
        np.testing.assert_allclose(((P1 - P0) / (2 * h))[on], k[on], rtol=1e-4, atol=1e-9)


def test_solve_step_asks_for_the_history_of_a_plastic_law():
    packing = random_packing(10, seed=0, E=MCC["E"], nu=MCC["nu"])
    walls = die_walls(packing.die_radius, packing.height)
    with pytest.raises(ContactError, match="PlasticSteps"):
        solve_step(packing.spheres, walls, LAW)


@pytest.mark.parametrize("kind", ["similarity", "semimechanistic"])
def test_fire_table_follows_the_loading_law(kind):
    from contact import PlasticContactLaw
    from contact.packing._fire_plastic import _unit_law, loading_table

    law = PlasticContactLaw(kind, MCC["E"], MCC["nu"], MCC["sigma_y"], 1.0, "DC")
    table = loading_table(law)
    x = np.geomspace(1e-7, 1.9, 2001)
    P, k, _, _ = law.loading_curve(x)
    got = np.array([_unit_law(v, table) for v in x])
    # the predictor's forces, not the solver's: Hermite interpolation between regime kinks
    np.testing.assert_allclose(got[:, 0], P, rtol=1e-4)
    np.testing.assert_allclose(got[:, 1], k, rtol=1e-2)
    assert _unit_law(0.0, table) == (0.0, 0.0)


@pytest.mark.parametrize("attempt", [1, 20])
def test_fire_goes_on_where_a_newton_attempt_fails(attempt):
    # a patience of 20 FIRE steps stops FIRE long before it has settled: an attempt of one
    # Newton iteration cannot converge from there, so FIRE goes on (several rounds) until
    # it converges itself; twenty iterations may converge where FIRE crept.  Either way the
    # step ends at the tolerance, at the same state as FIRE without patience
    packing = random_packing(12, seed=2, E=MCC["E"], nu=MCC["nu"])
    walls = die_walls(packing.die_radius, 0.95 * packing.height)
    reference = PlasticSteps(LAW, packing.spheres).solve(
        packing.spheres, walls, LAW, tol=1e-8, max_iter=500, options=SolverOptions()
    )
    options = SolverOptions(plastic_fire_patience=20, plastic_newton_attempt=attempt)
    result = PlasticSteps(LAW, packing.spheres).solve(
        packing.spheres, walls, LAW, tol=1e-8, max_iter=500, options=options
    )
    assert result.converged and result.residual <= 1e-8
    assert result.fire_steps > 20  # more than one round of FIRE
    if attempt == 1:
        np.testing.assert_allclose(result.force.sum(), reference.force.sum(), rtol=1e-6)


def test_fire_on_the_branch_forces_hands_a_step_over_to_newton():
    packing = random_packing(12, seed=2, E=MCC["E"], nu=MCC["nu"])
    walls = die_walls(packing.die_radius, 0.95 * packing.height)
    results = {}
    for fire in (True, False):
        steps = PlasticSteps(LAW, packing.spheres)
        options = SolverOptions(plastic_fire=fire)
        results[fire] = steps.solve(
            packing.spheres, walls, LAW, tol=1e-8, max_iter=500, options=options
        )
        assert results[fire].converged, fire
    assert results[True].fire_steps > 0 and results[False].fire_steps == 0
    # FIRE found the rearrangement: Newton polishes in a few iterations, a single pass
    assert results[True].iterations < results[False].iterations
    assert results[True].iterations <= 10 and results[True].passes == 1
