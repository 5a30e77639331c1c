"""Ultimate strength, residual strain and toe compensation (thesis Ch. 4.1, 4.3, 5.4.2)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.cyclic import compensate_toe, detect_toe, residual_strain, ultimate_strength

STEP = 1e-4  # strain per sample at 0.001/s and 10 Hz (Ch. 4.2.2)


def softening_curve(strain, sigma_u, eps_u):
    """σ = σ_u (ε/ε_u) exp(1 - ε/ε_u): rises to its maximum σ_u at ε_u, then softens."""
    return sigma_u * strain / eps_u * np.exp(1.0 - strain / eps_u)


def toe_curve(strain, offset, modulus, eps_linear, softening):
    """A mating toe σ = E ε²/(4 ε_o) up to 2 ε_o, tangent to the line σ = E (ε - ε_o),
    which holds up to ``eps_linear``; beyond, σ = E (ε - ε_o) - c (ε - ε_l)²."""
    toe = modulus * strain**2 / (4.0 * offset)
    line = modulus * (strain - offset)
    soft = line - softening * np.clip(strain - eps_linear, 0.0, None) ** 2
    return np.where(strain < 2.0 * offset, toe, soft)


# --- ultimate strength ---------------------------------------------------------------


def test_ultimate_strength_of_a_softening_curve():
    strain = np.arange(0, 3001) * STEP  # 0 to 30 %
    stress = softening_curve(strain, 0.8, 0.1014)  # 85-00-01: ε_ultimate 10.14 %
    sigma, eps = ultimate_strength(strain, stress)
    assert eps == pytest.approx(0.1014, abs=1e-12)
    assert sigma == pytest.approx(0.8, rel=1e-12)


def test_ultimate_strength_with_load_cell_noise():
    rng = np.random.default_rng(4)
    strain = np.arange(0, 3001) * STEP
    stress = softening_curve(strain, 0.8, 0.12) + rng.normal(0.0, 5e-4, strain.size)
    sigma, eps = ultimate_strength(strain, stress)
    assert sigma == pytest.approx(0.8, abs=3e-3)
    # near a smooth maximum the curve is flat: ±3σ noise spans ±0.5 % strain of it
    assert eps == pytest.approx(0.12, abs=0.006)


def test_no_ultimate_strength_while_the_stress_still_rises():
    # 85-30: no ultimate strength within 30 % (Ch. 4.3)
    strain = np.arange(0, 3001) * STEP
    stress = 2.0 * (1.0 - np.exp(-strain / 0.05)) + 0.5 * strain
    assert np.isnan(ultimate_strength(strain, stress)).all()
    # ... and the unloading of a loading-unloading test is not softening
    down = np.linspace(0.3, 0.2, 1001)[1:]
    unload = stress[-1] - 30.0 * (0.3 - down)
    assert np.isnan(ultimate_strength(np.r_[strain, down], np.r_[stress, unload])).all()


def test_ultimate_strength_ignores_noise_on_a_plateau():
    rng = np.random.default_rng(5)
    strain = np.arange(0, 3001) * STEP
    stress = np.minimum(10.0 * strain, 1.0) + rng.normal(0.0, 1e-3, strain.size)
    assert np.isnan(ultimate_strength(strain, stress)).all()
    with pytest.raises(InputError, match="drop"):
        ultimate_strength(strain, stress, drop=-1.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.05, 0.25), st.floats(0.05, 5.0), st.floats(1e-3, 1e3))
def test_ultimate_strength_scales_with_stress(eps_u, sigma_u, scale):
    strain = np.arange(0, 3001) * STEP
    stress = softening_curve(strain, sigma_u, eps_u)
    sigma, eps = ultimate_strength(strain, stress)
    k = int(np.argmax(stress))
    assert (sigma, eps) == (stress[k], strain[k])
    assert abs(eps - eps_u) <= STEP
    scaled = ultimate_strength(strain, scale * stress)
    assert scaled[0] == pytest.approx(scale * sigma, rel=1e-12)
    assert scaled[1] == eps


# --- residual strain -----------------------------------------------------------------


def loading_unloading(residual, peak_stress=0.6, eps_max=0.09, clamp=True, n_down=777):
    """Concave loading to ε_max, then a straight unloading σ = E_u (ε - ε_res)."""
    up = np.linspace(0.0, eps_max, 901)
    load = peak_stress * np.sin(0.5 * np.pi * up / eps_max)
    down = np.linspace(eps_max, 0.0, n_down)[1:]
    unload = peak_stress * (down - residual) / (eps_max - residual)
    if clamp:  # the platen leaves the specimen: the load cell reads zero
        unload = np.maximum(unload, 0.0)
    return np.r_[up, down], np.r_[load, unload]


def test_residual_strain_exact_for_a_straight_unloading():
    strain, stress = loading_unloading(0.0123, clamp=False)
    assert residual_strain(strain, stress, stress_tol=0.0) == pytest.approx(0.0123, abs=1e-12)
    # the default tolerance (3 x the noise estimate) is negligible on noise-free data
    assert residual_strain(strain, stress) == pytest.approx(0.0123, abs=1e-6)


def test_residual_strain_when_the_load_cell_reads_zero_once_free():
    # extrapolated from the last loaded samples: exact, not just to a sample spacing
    strain, stress = loading_unloading(0.0123, clamp=True)
    assert residual_strain(strain, stress) == pytest.approx(0.0123, abs=1e-12)
    assert residual_strain(strain, stress, stress_tol=0.0) == pytest.approx(0.0123, abs=1e-12)


def test_residual_strain_with_noise_and_tolerance():
    # a flat unloading (0.1 MPa over 7 % strain): reading the strain where the noisy
    # stress first falls below 3 sigma would be late by 1.5e-3 MPa / 1.43 MPa = 1e-3
    rng = np.random.default_rng(11)
    strain, stress = loading_unloading(0.02, peak_stress=0.1, clamp=True)
    errors = np.array(
        [
            [
                residual_strain(strain, noisy) - 0.02,
                residual_strain(strain, noisy, stress_tol=0.01) - 0.02,
            ]
            for noisy in stress + rng.normal(0.0, 5e-4, (20, stress.size))
        ]
    )
    assert np.all(np.abs(errors.mean(axis=0)) < 2.5e-4)
    assert np.all(np.abs(errors) < 7e-4)


def test_residual_strain_nan_when_never_unloaded_and_errors():
    strain, stress = loading_unloading(0.02)
    keep = stress > 0.1
    keep[:901] = True
    assert np.isnan(residual_strain(strain[keep], stress[keep]))
    with pytest.raises(InputError, match="loaded specimen"):
        residual_strain(strain, np.zeros_like(stress))
    with pytest.raises(InputError, match="stress_tol"):
        residual_strain(strain, stress, stress_tol=-1.0)


# --- toe -----------------------------------------------------------------------------


def test_detect_toe_recovers_a_known_offset():
    strain = np.arange(0, 901) * STEP
    stress = toe_curve(strain, offset=0.012, modulus=12.0, eps_linear=0.05, softening=60.0)
    assert detect_toe(strain, stress) == pytest.approx(0.012, rel=1e-3)


def test_detect_toe_with_noise_and_in_a_cyclic_record():
    rng = np.random.default_rng(3)
    up = np.arange(0, 901) * STEP
    cycles = np.r_[np.linspace(0.09, 0.05, 401)[1:], np.linspace(0.05, 0.09, 401)[1:]]
    strain = np.r_[up, np.tile(cycles, 3)]
    stress = toe_curve(strain, offset=0.012, modulus=12.0, eps_linear=0.05, softening=60.0)
    stress[901:] *= 0.8  # softer reloading must not matter: only the first loading counts
    strain = strain + rng.normal(0.0, 2e-5, strain.size)
    stress = stress + rng.normal(0.0, 5e-4, strain.size)
    assert detect_toe(strain, stress) == pytest.approx(0.012, abs=1e-4)


def test_no_toe_gives_zero():
    strain = np.arange(0, 901) * STEP
    assert detect_toe(strain, 10.0 * strain) == pytest.approx(0.0, abs=1e-12)
    assert detect_toe(strain, 10.0 * strain + 0.05) == 0.0  # would be negative: clipped


@settings(max_examples=25, deadline=None)
@given(
    st.floats(0.003, 0.02),
    st.floats(1.0, 100.0),
    st.integers(0, 200),
    st.floats(1e-2, 1e2),
)
def test_detect_toe_shift_and_scale(offset, modulus, shift, scale):
    # the whole first loading is searched: this toe curve turns linear only at 6 %
    strain = np.arange(0, 1001) * STEP
    stress = toe_curve(strain, offset, modulus, eps_linear=0.06, softening=5.0 * modulus)
    found = detect_toe(strain, stress, max_strain=None)
    assert found == pytest.approx(offset, rel=1e-3)
    # an extra gap of `shift` samples before contact moves the offset by as much
    gap = np.r_[np.arange(shift) * STEP, shift * STEP + strain]
    shifted = detect_toe(gap, np.r_[np.zeros(shift), stress], max_strain=None)
    assert shifted == pytest.approx(offset + shift * STEP, rel=1e-3)
    # the toe is a strain: scaling the stress does not move it
    assert detect_toe(strain, scale * stress, max_strain=None) == pytest.approx(found, rel=1e-9)


def test_compensate_toe():
    strain = np.arange(0, 901) * STEP
    stress = toe_curve(strain, offset=0.012, modulus=12.0, eps_linear=0.05, softening=60.0)
    offset = detect_toe(strain, stress)
    shifted, load = compensate_toe(strain, stress, offset)
    assert shifted.shape == load.shape == strain.shape
    toe = strain < offset
    assert np.all(shifted[toe] == 0.0) and np.all(load[toe] == 0.0)
    np.testing.assert_allclose(shifted[~toe], strain[~toe] - offset, atol=1e-15)
    np.testing.assert_array_equal(load[~toe], stress[~toe])
    # the linear region now passes through the origin: σ = E ε'
    linear = (strain > 0.03) & (strain < 0.05)
    # (to the accuracy of the offset, 1e-3 of 0.012: 1.2e-5 strain, 1.5e-4 MPa)
    np.testing.assert_allclose(load[linear], 12.0 * shifted[linear], rtol=0, atol=1.5e-4)
    with pytest.raises(InputError, match="toe_offset_1"):
        compensate_toe(strain, stress, -0.01)
    with pytest.raises(InputError, match="exceeds the largest strain"):
        compensate_toe(strain, stress, 0.5)
