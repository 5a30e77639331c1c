"""The uniaxial endochronic-damage model checked against its defining equations (Ch. 5.3-5.4.1)."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

import mechanics
from mechanics import (
    EndochronicParameters,
    damage_variable,
    deformation_measure,
    presets,
    scale_function,
    simulate_uniaxial,
    simulate_uniaxial_history,
    strain_path,
)
from mechanics._kernel import internal_stress_update

PRESETS = ["85-00", "85-15", "85-30", "85-15-ch5"]
STARTS = ["zero", "elastic"]


def ogden_only(mu, alpha, damage=False, m=0.05, p=0.6):
    return EndochronicParameters(
        mu=mu, alpha=alpha, branch_mu=[], branch_alpha=[], gamma=[],
        c=10.0, s=2.0, beta_c=100.0, beta_s=10.0, m=m, p=p, damage=damage,
    )  # fmt: skip


def ogden_uniaxial_stress(mu, alpha, strain):
    """Closed form for an incompressible Ogden solid: sum mu_k (lam^(-a_k/2-1) - lam^(a_k-1))."""
    lam = 1.0 - np.asarray(strain)
    return sum(m * (lam ** (-a / 2 - 1) - lam ** (a - 1)) for m, a in zip(mu, alpha, strict=True))


def stretch_increment_norm(strain):
    """|C_n+1 - C_n| from the full tensor C = diag(lam^-1, lam^-1, lam^2), starting at C = I."""
    lam = 1.0 - np.r_[0.0, strain]
    C = np.stack([1 / lam, 1 / lam, lam**2], axis=1)
    return np.linalg.norm(np.diff(C, axis=0), axis=1)


def test_public_names():
    assert set(mechanics.__all__) >= {
        "EndochronicParameters", "simulate_uniaxial", "simulate_uniaxial_history",
        "strain_path", "cyclic_path", "presets", "scale_function", "UniaxialHistory",
    }  # fmt: skip


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("start", STARTS)
def test_stress_free_in_the_reference_configuration(name, start):
    params = presets.load(name)
    assert simulate_uniaxial(params, [0.0], initial_internal_stress=start)[0] == 0.0
    path = strain_path([0.001, -0.001], step=1e-4)
    stress = simulate_uniaxial(params, path, initial_internal_stress=start)
    assert stress[0] == 0.0
    assert np.all(stress[1:11] > 0) and stress[10] == stress[1:11].max()  # compression


@pytest.mark.parametrize(
    ("mu", "alpha"),
    [([1.1252], [9.2293]), ([0.5, -0.02], [3.0, -4.0]), ([0.3, 0.1, 0.05], [1.3, 5.0, 20.0])],
)
def test_pure_ogden_equals_closed_form_in_compression_and_tension(mu, alpha):
    strain = strain_path([0.4, -0.5, 0.2], step=1e-3)
    stress = simulate_uniaxial(ogden_only(mu, alpha), strain)
    expected = ogden_uniaxial_stress(mu, alpha, strain)
    nonzero = strain != 0.0
    np.testing.assert_allclose(stress[nonzero], expected[nonzero], rtol=1e-10)
    assert np.all(stress[~nonzero] == 0.0)
    assert np.all(np.sign(stress[nonzero]) == np.sign(strain[nonzero]))


def test_pure_ogden_with_damage_is_reduced_by_one_minus_D():
    mu, alpha, m, p = [1.0, -0.1], [8.0, -2.0], 0.05, 0.6
    strain = strain_path([0.2, 0.05, 0.25, -0.1], step=1e-3)
    stress = simulate_uniaxial(ogden_only(mu, alpha, damage=True, m=m, p=p), strain)
    lam = 1.0 - strain
    phi = np.sqrt(lam**4 + 2 / lam**2)  # (5.37)
    D = np.tanh((np.maximum.accumulate(phi) - phi) / m) ** p  # (5.13), (5.15)
    np.testing.assert_allclose(
        stress, (1 - D) * ogden_uniaxial_stress(mu, alpha, strain), rtol=1e-10, atol=1e-14
    )
    assert D.max() > 0.5  # the path unloads far enough to test the factor


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("levels", [[0.3], [-0.3]])
def test_no_damage_on_first_monotonic_loading(name, levels):
    params = presets.load(name)
    path = strain_path(levels)
    history = simulate_uniaxial_history(params, path)
    assert np.all(history.damage == 0.0)
    np.testing.assert_array_equal(history.phi, history.phi_max)
    undamaged = simulate_uniaxial(dataclasses.replace(params, damage=False), path)
    np.testing.assert_array_equal(history.stress, undamaged)
    assert np.all(history.z_ref == 0.0)  # no reversal of phi on a monotonic path


@pytest.mark.parametrize("name", PRESETS)
def test_history_variables_follow_their_definitions(name):
    params = presets.load(name)
    path = strain_path([0.12, 0.04, 0.14, 0.0, -0.05, 0.03])
    h = simulate_uniaxial_history(params, path)
    lam = 1.0 - path
    np.testing.assert_array_equal(h.strain, path)
    np.testing.assert_allclose(h.phi, np.sqrt(lam**4 + 2 / lam**2), rtol=1e-15)  # (5.37)
    np.testing.assert_allclose(h.phi, deformation_measure(lam), rtol=1e-15)
    np.testing.assert_array_equal(h.phi_max, np.maximum.accumulate(h.phi))  # (5.15)
    D = np.tanh((h.phi_max - h.phi) / params.m) ** params.p  # (5.13)
    np.testing.assert_allclose(h.damage, D, rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(h.damage, damage_variable(h.phi, h.phi_max, params.m, params.p))
    f = params.c / (params.s - (params.s - 1) * np.exp(-params.beta_s * h.z_ref))  # (5.27)
    f = f - (f - 1) * np.exp(-params.beta_c * (h.z - h.z_ref))
    np.testing.assert_allclose(h.f, f, rtol=1e-14, atol=1e-15 * params.c)
    assert np.all(np.diff(h.z) >= 0.0)  # intrinsic time never decreases
    assert set(h.as_dict()) == {"strain", "stress", "damage", "z", "z_ref", "f", "phi", "phi_max"}


@pytest.mark.parametrize("name", PRESETS)
def test_intrinsic_time_increment_solves_eq_5_33(name):
    params = presets.load(name)
    path = strain_path([0.16, 0.08, 0.16, 0.08, -0.02, 0.03], step=2e-4)
    h = simulate_uniaxial_history(params, path)
    dC = stretch_increment_norm(path)  # (5.38) from the full tensors
    z_n = np.r_[0.0, h.z[:-1]]
    dz = h.z - z_n
    f_inf = params.c / (params.s - (params.s - 1) * np.exp(-params.beta_s * h.z_ref))
    midpoint = f_inf - (f_inf - 1) * np.exp(-params.beta_c * (z_n + dz / 2 - h.z_ref))
    residual = dz * midpoint - dC  # (5.33)
    # Differencing the stored z costs up to two units in the last place of z.
    tolerance = 1e-13 * dC + 2 * np.spacing(h.z) * midpoint
    moving = dC > 0
    assert np.all(np.abs(residual[moving]) <= tolerance[moving])
    assert np.all(dz[~moving] == 0.0)


def test_reference_time_is_set_at_every_reversal_of_phi():
    params = presets.load("85-15")
    path = strain_path([0.16, 0.08, 0.16, 0.08, 0.12])
    h = simulate_uniaxial_history(params, path)
    turning = np.flatnonzero(np.diff(np.sign(np.diff(path))) != 0) + 1
    np.testing.assert_allclose(path[turning], [0.16, 0.08, 0.16, 0.08])
    expected = np.zeros_like(path)
    for k in turning:
        expected[k + 1 :] = h.z[k]  # (5.34): z_ref,n+1 = z_n at the reversal point n
    np.testing.assert_array_equal(h.z_ref, expected)
    assert np.all(h.f[turning + 1] < h.f[turning])  # f restarts from 1 after a reversal


def test_reversal_of_phi_when_passing_from_compression_to_tension():
    # phi = |C| has its minimum at lambda_3 = 1, so a monotonic path through zero strain
    # reverses phi (Eq. 5.34 is written for phi, not for the strain).
    path = strain_path([0.05, -0.05], step=1e-3)
    h = simulate_uniaxial_history(presets.load("85-15"), path)
    zero = 100  # index of the second visit of zero strain
    assert path[zero] == pytest.approx(0.0, abs=1e-15)
    assert h.z_ref[zero] == h.z[50] and h.z_ref[zero + 1] == h.z[zero]


@pytest.mark.parametrize("name", PRESETS)
def test_holds_change_nothing_even_at_reversals(name):
    # A repeated point is a zero increment: it leaves the state untouched and (unlike
    # Eq. 5.34 taken literally) does not hide the reversal that follows it.
    params = presets.load(name)
    path = strain_path([0.1, 0.05, 0.08], step=5e-4)
    repeat = np.ones(path.size, dtype=int)
    repeat[[0, 7, 200, 201, 300, 301]] = [2, 3, 4, 2, 2, 5]  # 200 and 300 are reversals
    held = np.repeat(path, repeat)
    plain = simulate_uniaxial_history(params, path)
    with_holds = simulate_uniaxial_history(params, held)
    first = np.cumsum(repeat) - repeat
    for name_ in ("stress", "z", "z_ref", "damage"):
        np.testing.assert_array_equal(getattr(with_holds, name_)[first], getattr(plain, name_))
    last = np.cumsum(repeat) - 1
    np.testing.assert_array_equal(with_holds.stress[last], plain.stress)


def test_path_not_starting_at_zero_starts_with_one_increment_from_zero():
    params = presets.load("85-00")
    path = strain_path([0.05, 0.02])[3:]
    np.testing.assert_array_equal(
        simulate_uniaxial(params, path), simulate_uniaxial(params, np.r_[0.0, path])[1:]
    )


def test_scale_function_limits_eq_5_27():
    c, s, beta_c, beta_s = 29.5182, 2.0384, 944.2924, 16.7109
    assert scale_function(0.0, 0.0, c, s, beta_c, beta_s) == 1.0
    assert scale_function(0.3, 0.3, c, s, beta_c, beta_s) == pytest.approx(1.0, abs=1e-15)
    # z_ref = 0: Wu & Yip (5.26), saturating to c.
    z = np.linspace(0, 0.05, 11)
    np.testing.assert_allclose(
        scale_function(z, 0.0, c, s, beta_c, beta_s), c - (c - 1) * np.exp(-beta_c * z)
    )
    assert scale_function(1.0, 0.0, c, s, beta_c, beta_s) == pytest.approx(c, rel=1e-15)
    # z_ref -> infinity: saturation value c/s.
    assert scale_function(10.0 + 1.0, 10.0, c, s, beta_c, beta_s) == pytest.approx(
        c / s, rel=1e-12
    )
    f_inf = [scale_function(zr + 1.0, zr, c, s, beta_c, beta_s) for zr in (0.0, 0.01, 0.1, 1.0)]
    assert np.all(np.diff(f_inf) < 0)  # c > s > 1: progressive cyclic softening


@settings(max_examples=200, deadline=None)
@given(
    s_tilde=st.floats(-10, 10),
    delta=st.floats(-1, 1),
    dz=st.floats(0, 1),
    gamma=st.floats(1e-3, 1.0),
)
def test_internal_stress_update_is_the_midpoint_rule_eq_5_32(s_tilde, delta, dz, gamma):
    new = internal_stress_update(s_tilde, delta, dz / (2 * gamma))
    residual = new - s_tilde + (dz / gamma) * (s_tilde + (new - s_tilde) / 2) - delta  # (5.32)
    assert abs(residual) <= 1e-13 * (1 + abs(s_tilde) + abs(delta) + abs(new) * dz / gamma)


def test_internal_stress_update_converges_to_the_convolution_eq_5_23_at_second_order():
    # Prescribed S_iso(z) = sin(omega z) and S-tilde(0) = 0.5: Eq. 5.23 is
    # S-tilde(z) = 0.5 exp(-z/gamma) + int_0^z omega cos(omega z') exp(-(z - z')/gamma) dz'.
    gamma, omega, z_end, s0 = 0.05, 8.0, 0.4, 0.5
    exact = s0 * np.exp(-z_end / gamma) + quad(
        lambda zp: omega * np.cos(omega * zp) * np.exp(-(z_end - zp) / gamma), 0.0, z_end,
        epsabs=1e-14, epsrel=1e-14,
    )[0]  # fmt: skip
    errors = []
    for n in (50, 100, 200, 400, 800):
        z = np.linspace(0.0, z_end, n + 1)
        s_tilde = s0
        for k in range(n):
            delta = np.sin(omega * z[k + 1]) - np.sin(omega * z[k])
            s_tilde = internal_stress_update(s_tilde, delta, (z[k + 1] - z[k]) / (2 * gamma))
        errors.append(abs(s_tilde - exact))
    orders = np.log2(np.array(errors[:-1]) / errors[1:])
    assert errors[-1] < 1e-5
    np.testing.assert_allclose(orders, 2.0, atol=0.1)


@pytest.mark.parametrize("name", ["85-00", "85-30"])
def test_stress_converges_at_second_order_in_the_strain_step(name):
    params = presets.load(name)
    steps = [2e-4, 1e-4, 5e-5, 2.5e-5]
    samples = []
    for step in steps:
        path = strain_path([0.10, 0.05], step)
        stress = simulate_uniaxial(params, path)
        samples.append([stress[round(0.10 / step)], stress[round(0.03 / step)], stress[-1]])
    differences = np.diff(np.array(samples), axis=0)
    ratios = differences[:-1] / differences[1:]
    assert np.all((ratios > 3.5) & (ratios < 4.5))
    assert np.all(np.abs(differences[-1]) < 1e-8)


def initial_modulus(params, start):
    """E = dsigma/deps at eps = 0 (first loading, no damage), derived from Eqs 5.29-5.40.

    With S-tilde(0) = S_iso,j(I) the branches start elastic: E = 3 mu (Ch. 6.2.1). With
    S-tilde(0) = 0, S_iso,j - S-tilde_j stays at A_j = sum_i mu_ij to first order and branch
    j adds 3 mu_j - (3 A_j / (4 mu_j)) sum_i mu_ij (alpha_ij - 2)^2.
    """
    if start == "elastic":
        return 3.0 * params.total_stiffness
    modulus = 3.0 * params.ground_state_modulus
    for mu_j, row_mu, row_alpha in zip(
        params.branch_moduli, params.branch_mu, params.branch_alpha, strict=True
    ):
        A = sum(row_mu)
        curvature = sum(m * (a - 2) ** 2 for m, a in zip(row_mu, row_alpha, strict=True))
        modulus += 3.0 * mu_j - 3.0 * A * curvature / (4.0 * mu_j)
    return modulus


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("start", STARTS)
@pytest.mark.parametrize("eps", [1e-8, -1e-8])
def test_initial_tangent_modulus(name, start, eps):
    params = presets.load(name)
    stress = simulate_uniaxial(params, [0.0, eps], initial_internal_stress=start)
    assert stress[1] / eps == pytest.approx(initial_modulus(params, start), rel=2e-4)


def test_elastic_start_is_stiffer_for_the_table_6_1_presets():
    for name in ("85-00", "85-15", "85-30"):
        params = presets.load(name)
        assert initial_modulus(params, "elastic") > initial_modulus(params, "zero")


@pytest.mark.parametrize(
    ("strain", "message"),
    [
        ([0.0, 1.0], "below 1"),
        ([0.0, np.nan], "finite"),
        ([[0.0, 0.1]], "1-D"),
    ],
)
def test_invalid_strain_is_rejected(strain, message):
    with pytest.raises(ValueError, match=message):
        simulate_uniaxial(presets.load("85-00"), strain)
    with pytest.raises(ValueError, match=message):
        simulate_uniaxial_history(presets.load("85-00"), strain)


def test_invalid_initial_internal_stress_is_rejected():
    with pytest.raises(ValueError, match="initial_internal_stress: expected 'zero' or 'elastic'"):
        simulate_uniaxial(presets.load("85-00"), [0.0], initial_internal_stress="ogden")


def test_empty_path_gives_empty_stress():
    assert simulate_uniaxial(presets.load("85-00"), []).shape == (0,)


def test_damage_off_and_no_branches_run_on_a_cyclic_path():
    params = dataclasses.replace(presets.load("85-15"), damage=False)
    stress = simulate_uniaxial(params, strain_path([0.16, 0.08, 0.16]))
    assert np.all(np.isfinite(stress))
    pure = ogden_only([0.7483], [10.8969])
    np.testing.assert_allclose(
        simulate_uniaxial(pure, strain_path([0.16, 0.08, 0.16])),
        ogden_uniaxial_stress([0.7483], [10.8969], strain_path([0.16, 0.08, 0.16])),
        rtol=1e-10, atol=1e-16,
    )  # fmt: skip


@pytest.mark.parametrize("start", STARTS)
def test_history_stress_equals_simulate_uniaxial(start):
    params, path = presets.load("85-15"), strain_path([0.16, 0.08, 0.16, -0.02])
    history = simulate_uniaxial_history(params, path, initial_internal_stress=start)
    stress = simulate_uniaxial(params, path, initial_internal_stress=start)
    np.testing.assert_array_equal(history.stress, stress)
