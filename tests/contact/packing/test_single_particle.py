"""Single-particle programmes of Fig. 2.6 against the contact laws (thesis Ch. 2.5)."""

from __future__ import annotations

import numpy as np
import pytest

from contact.hertz import effective_modulus, hertz_force, hertz_radius
from contact.packing import single_particle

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
