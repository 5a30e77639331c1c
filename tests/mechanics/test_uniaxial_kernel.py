"""The numba kernel against the plain-Python reference implementation, and its Newton solver."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mechanics import (
    EndochronicParameters,
    presets,
    simulate_uniaxial,
    simulate_uniaxial_history,
    strain_path,
)
from mechanics._kernel import solve_intrinsic_time_increment, uniaxial_stress
from mechanics._reference import reference_history, reference_stress

PATHS = {
    "cyclic": strain_path([0.16, 0.08, 0.16, 0.08, 0.16, 0.08], step=2e-4),
    "tension-compression": strain_path([-0.1, 0.1, -0.05, 0.2, 0.0], step=5e-4),
}


def assert_close_to_reference(actual, expected, rtol=1e-12, floor=0.0):
    """Agreement to rtol of the largest value; `floor` is the size of the terms whose
    difference makes the stress (round-off there is absolute, not relative)."""
    expected = np.asarray(expected)
    scale = max(np.max(np.abs(expected)), floor)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=rtol * scale)


def term_size(params):
    return sum(map(abs, params.mu)) + sum(abs(mu) for row in params.branch_mu for mu in row)


@pytest.mark.parametrize("name", ["85-00", "85-15", "85-30", "85-15-ch5"])
@pytest.mark.parametrize("path", sorted(PATHS))
def test_kernel_matches_reference(name, path):
    params, strain = presets.load(name), PATHS[path]
    kernel = simulate_uniaxial_history(params, strain)
    reference = reference_history(params, 1.0 - strain)
    assert_close_to_reference(kernel.stress, reference["stress"])
    for key in ("damage", "z", "z_ref", "f", "phi", "phi_max"):
        assert_close_to_reference(getattr(kernel, key), reference[key])


@pytest.mark.parametrize("start", ["zero", "elastic"])
@pytest.mark.parametrize("damage", [True, False])
def test_kernel_matches_reference_for_each_option(start, damage):
    params = dataclasses.replace(presets.load("85-15"), damage=damage)
    strain = PATHS["cyclic"]
    assert_close_to_reference(
        simulate_uniaxial(params, strain, initial_internal_stress=start),
        reference_stress(params, 1.0 - strain, s0_elastic=start == "elastic"),
    )


def test_kernel_called_directly_as_a_calibration_would():
    params = presets.load("85-30")
    lam3 = 1.0 - PATHS["cyclic"]
    out = np.full_like(lam3, np.nan)
    uniaxial_stress(lam3, *params.kernel_arguments(), params.damage, False, out)
    np.testing.assert_array_equal(out, simulate_uniaxial(params, PATHS["cyclic"]))


@st.composite
def models(draw):
    M, N, P = draw(st.integers(1, 2)), draw(st.integers(0, 3)), draw(st.integers(1, 2))

    def ogden_term():
        sign = draw(st.sampled_from([-1.0, 1.0]))
        mu = draw(st.floats(1e-3, 5.0))
        alpha = draw(st.floats(0.05, 12.0))
        return sign * mu, sign * alpha

    elastic = [ogden_term() for _ in range(M)]
    branches = [[ogden_term() for _ in range(P)] for _ in range(N)]
    return EndochronicParameters(
        mu=[t[0] for t in elastic],
        alpha=[t[1] for t in elastic],
        branch_mu=[[t[0] for t in row] for row in branches],
        branch_alpha=[[t[1] for t in row] for row in branches],
        gamma=[draw(st.floats(1e-3, 1.0)) for _ in range(N)],
        c=draw(st.floats(0.2, 600.0)),
        s=draw(st.floats(1.0, 10.0)),
        beta_c=draw(st.floats(0.5, 1000.0)),
        beta_s=draw(st.floats(0.5, 250.0)),
        m=draw(st.floats(0.005, 0.2)),
        p=draw(st.floats(0.2, 1.5)),
        damage=draw(st.booleans()),
    )


levels = st.lists(st.floats(-0.3, 0.4), min_size=1, max_size=5)
steps = st.sampled_from([5e-4, 1e-3, 4e-3])


@settings(max_examples=40, deadline=None)
@given(params=models(), levels=levels, step=steps, elastic=st.booleans())
def test_kernel_matches_reference_for_random_models_and_paths(params, levels, step, elastic):
    strain = strain_path(levels, step)
    assume(strain.size < 800)
    start = "elastic" if elastic else "zero"
    stress = simulate_uniaxial(params, strain, initial_internal_stress=start)
    assert np.all(np.isfinite(stress))
    assert stress[0] == 0.0  # stress-free at lambda = 1 on first loading
    expected = reference_stress(params, 1.0 - strain, elastic)
    assert_close_to_reference(stress, expected, 1e-12, floor=term_size(params))


@settings(max_examples=40, deadline=None)
@given(params=models(), levels=levels, data=st.data())
def test_repeating_points_leaves_the_response_unchanged(params, levels, data):
    strain = strain_path(levels, 2e-3)
    repeat = np.array(
        data.draw(st.lists(st.integers(1, 3), min_size=strain.size, max_size=strain.size))
    )
    held = simulate_uniaxial(params, np.repeat(strain, repeat))
    np.testing.assert_array_equal(held[np.cumsum(repeat) - 1], simulate_uniaxial(params, strain))


@settings(max_examples=300, deadline=None)
@given(
    dC=st.floats(1e-12, 1.0),
    z_since_reversal=st.floats(0.0, 5.0),
    c=st.floats(0.05, 1000.0),
    s=st.floats(1.0, 20.0),
    z_ref=st.floats(0.0, 5.0),
    beta_c=st.floats(0.1, 1e4),
    beta_s=st.floats(0.1, 300.0),
)
def test_newton_solves_eq_5_33(dC, z_since_reversal, c, s, z_ref, beta_c, beta_s):
    f_inf = c / (s - (s - 1.0) * math.exp(-beta_s * z_ref))
    E = math.exp(-beta_c * z_since_reversal)
    kE = (f_inf - 1.0) * E
    assume(abs(kE) > 1e-17 * min(f_inf, 1.0))  # otherwise the kernel needs no solve
    dz, decay = solve_intrinsic_time_increment(dC, kE, f_inf, beta_c / 2)
    F = f_inf - kE * math.exp(-beta_c * dz / 2)  # f at the midpoint z_n + dz/2 (5.27)
    assert abs(dz * F - dC) <= 1e-13 * dC  # (5.33)
    assert min(1.0, f_inf) * dz <= dC * (1 + 1e-15) and dC <= max(1.0, f_inf) * dz * (1 + 1e-15)
    assert decay == pytest.approx(math.exp(-beta_c * dz), rel=1e-13, abs=1e-300)
