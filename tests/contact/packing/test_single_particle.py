"""Single-particle programmes of Fig. 2.6 against the contact laws (thesis Ch. 2.5)."""

from __future__ import annotations

import numpy as np
import pytest

from contact import ContactHistory, PlasticContactLaw
from contact.hertz import effective_modulus, hertz_force, hertz_radius
from contact.packing import single_particle
from contact.plastic_contact import OPEN, UNLOADING

RUBBER = {"E": 1.85, "nu": 0.48, "R": 10.0}
GAMMA = 2.0 * RUBBER["R"] * np.linspace(0.01, 0.6, 40)


def test_simple_compression_hertz_equals_hertz_law():
    ds = single_particle("simple", "hertz", gamma=GAMMA, **RUBBER)
    # the plate contact at delta = gamma/2 is the two-sphere contact at gamma (DESIGN.md)
    E_star = effective_modulus(RUBBER["E"], RUBBER["nu"], RUBBER["E"], RUBBER["nu"])
    A = 2.0 / RUBBER["R"]
    expected = hertz_force(GAMMA, E_star, A)
    force = ds.force_N.sel(contact="vertical").values
    np.testing.assert_allclose(force, expected, rtol=1e-8)
    np.testing.assert_allclose(
        ds.radius_mm.sel(contact="vertical"), hertz_radius(GAMMA, A), rtol=1e-8
    )
    assert ds.converged.all()


@pytest.mark.parametrize("configuration", ["die", "hydrostatic", "die_oblique"])
def test_lateral_forces_grow_from_zero_in_nonlocal_runs(configuration):
    gamma = 2.0 * RUBBER["R"] * np.linspace(0.0, 0.14, 15)
    ds = single_particle(configuration, "nonlocal", gamma=gamma, **RUBBER)
    lateral = ds.force_N.sel(contact="lateral_x").values
    assert lateral[0] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(lateral) > 0)
    if configuration != "hydrostatic":
        hertz = single_particle(configuration, "hertz", gamma=gamma, **RUBBER)
        assert np.all(hertz.force_N.sel(contact="lateral_x").values == 0.0)
        assert np.all(lateral[1:] < ds.force_N.sel(contact="vertical").values[1:])


@pytest.mark.parametrize(
    ("configuration", "gain"), [("die", 0.04), ("hydrostatic", 0.01), ("die_oblique", 0.03)]
)
def test_curvature_correction_extends_the_range(configuration, gain):
    # Ch. 2.5: about +5 %, +2 %, +6 % of gamma/2R before the stiffening artifact
    gamma = 2.0 * RUBBER["R"] * np.linspace(0.0, 0.6, 121)
    plain = single_particle(configuration, "nonlocal", gamma=gamma, **RUBBER)
    corrected = single_particle(
        configuration, "nonlocal", gamma=gamma, terms=4, radius_correction=True, **RUBBER
    )
    limit_plain = plain.attrs["gamma_limit_mm"] / (2 * RUBBER["R"])
    limit_corrected = corrected.attrs["gamma_limit_mm"] / (2 * RUBBER["R"])
    assert limit_plain < 0.6
    assert limit_corrected > limit_plain + gain
    assert np.isnan(plain.force_N.values[-1]).all()


@pytest.mark.parametrize("configuration", ["simple", "die", "hydrostatic", "die_oblique"])
def test_force_balance_at_every_converged_step(configuration):
    gamma = 2.0 * RUBBER["R"] * np.linspace(0.0, 0.3, 13)
    ds = single_particle(configuration, "nonlocal", gamma=gamma, terms=2, **RUBBER)
    ok = ds.converged.values
    assert ok.any()
    assert np.all(ds.residual.values[ok] <= 1e-8)


def test_radius_correction_enlarges_the_contact():
    gamma = 2.0 * RUBBER["R"] * np.linspace(0.05, 0.3, 6)
    a = single_particle("simple", "nonlocal", gamma=gamma, terms=4, **RUBBER)
    a_prime = single_particle(
        "simple", "nonlocal", gamma=gamma, terms=4, radius_correction=True, **RUBBER
    )
    np.testing.assert_allclose(a.force_N, a_prime.force_N, rtol=1e-12)
    assert np.all(a_prime.radius_mm.values > a.radius_mm.values)


def test_bad_configuration_is_rejected():
    with pytest.raises(ValueError, match="configuration"):
        single_particle("triaxial", "hertz", gamma=[0.1], **RUBBER)


# -- elasto-plastic laws with history (issue 25) ------------------------------------------
MCC = {"E": 10000.0, "nu": 0.3, "R": 1.0, "sigma_y": 50.0}  # an MCC-like particle
LOADING_OF = {"simple": "SC", "die": "DC", "hydrostatic": "HC"}


def _law_path(kind, loading, gamma, p=MCC):
    """Force, radius and state of one contact of the law along ``gamma`` (its history kept)."""
    law = PlasticContactLaw(kind, p["E"], p["nu"], p["sigma_y"], p["R"], loading)
    history = ContactHistory.empty(1)
    out = []
    for g in gamma:
        response = law.force(np.array([g]), history)
        history = response.history
        out.append((response.force[0], response.radius[0], response.state[0]))
    return np.array(out).T, law, history


@pytest.mark.parametrize("configuration", ["simple", "die", "hydrostatic"])
def test_semimechanistic_single_particle_is_the_law(configuration):
    # SC, DC, HC of Ch. 3.3: a sphere between plates, in a die, under hydrostatic pressure
    gamma = 2.0 * MCC["R"] * np.linspace(0.0, 0.18, 19)
    ds = single_particle(configuration, "semimechanistic", gamma=gamma, **MCC)
    assert ds.attrs["loading"] == LOADING_OF[configuration]
    (P, a, state), _, _ = _law_path("semimechanistic", LOADING_OF[configuration], gamma)
    moving = ["vertical"] + (["lateral_x", "lateral_y"] if configuration == "hydrostatic" else [])
    for family in moving:
        np.testing.assert_allclose(ds.force_N.sel(contact=family), P, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(ds.radius_mm.sel(contact=family), a, rtol=1e-8, atol=1e-12)
        np.testing.assert_array_equal(ds.state.sel(contact=family)[1:], state[1:])
    if configuration == "die":
        assert np.all(ds.force_N.sel(contact="lateral_x").values == 0.0)
    assert ds.converged.all()
    assert np.all(ds.residual.values <= 1e-8)
    assert "gamma" in ds.dims


@pytest.mark.parametrize("kind", ["semimechanistic", "similarity"])
def test_load_unload_reload_follows_the_mesarovic_johnson_unloading(kind):
    up = np.linspace(0.0, 0.3, 16)
    down = np.linspace(0.3, 0.2, 11)[1:]
    again = np.linspace(0.2, 0.4, 11)[1:]
    gamma = np.concatenate([up, down, again])
    ds = single_particle("simple", kind, gamma=gamma, **MCC)
    assert ds.sizes["step"] == gamma.size and "gamma" in ds.coords
    (P, a, state), law, _ = _law_path(kind, "SC", gamma)
    force = ds.force_N.sel(contact="vertical").values
    np.testing.assert_allclose(force, P, rtol=1e-8, atol=1e-12)
    states = ds.state.sel(contact="vertical").values
    np.testing.assert_array_equal(states[1:], state[1:])
    # unloading: the elastic branch P = P_max x^(3/2) of the maximum at gamma = 0.3
    top = law.force(np.array([0.3]), ContactHistory.empty(1)).history
    g_p, _ = law.unloading_parameters(top)
    h_e = 0.3 - g_p[0]
    x = np.clip((gamma[16:26] - g_p[0]) / h_e, 0.0, None)
    np.testing.assert_allclose(force[16:26], top.force_max[0] * x**1.5, rtol=1e-8, atol=1e-12)
    assert set(states[16:26]) <= {UNLOADING, OPEN}
    assert np.all(states[-5:] != UNLOADING)


@pytest.mark.parametrize("configuration", ["simple", "die", "hydrostatic"])
def test_plate_work_is_stored_energy_plus_plastic_work(configuration):
    gamma = np.concatenate([np.linspace(0.0, 0.3, 301), np.linspace(0.3, 0.25, 101)[1:]])
    ds = single_particle(configuration, "semimechanistic", gamma=gamma, **MCC)
    balance = ds.elastic_energy_Nmm + ds.plastic_work_Nmm
    # the Hermite rule of the plate work (slopes along the equilibrium path), order 2.5 in the
    # sub-step here: its first step, where P grows as gamma^(3/2), dominates the error (the
    # trapezoidal rule gave 1e-4 of the work)
    scale = float(ds.work_Nmm.max())
    np.testing.assert_allclose(ds.work_Nmm, balance, rtol=0, atol=3e-6 * scale)
    assert ds.plastic_work_Nmm[-1] > 0


def test_plastic_law_needs_a_yield_stress():
    with pytest.raises(ValueError, match="sigma_y"):
        single_particle("simple", "semimechanistic", gamma=[0.1], E=1e4, nu=0.3, R=1.0)


def test_hertz_path_that_reverses_has_a_step_dimension():
    gamma = [0.0, 0.2, 0.4, 0.2, 0.3]
    ds = single_particle("simple", "hertz", gamma=gamma, **RUBBER)
    E_star = effective_modulus(RUBBER["E"], RUBBER["nu"], RUBBER["E"], RUBBER["nu"])
    expected = hertz_force(np.array(gamma), E_star, 2.0 / RUBBER["R"])
    np.testing.assert_allclose(ds.force_N.sel(contact="vertical"), expected, rtol=1e-8)
    assert ds.gamma.dims == ("step",)
