"""The 3D endochronic-damage material checked against its definitions (thesis Ch. 5.2-5.4.1)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mechanics import EndochronicParameters, cyclic_path, presets, simulate_uniaxial, strain_path
from mechanics.material import (
    EndochronicDamage,
    MaterialError,
    homogeneous_uniaxial,
    literal_uniaxial,
)
from mechanics.material._spectral import eigh3, matrix_function

PRESETS = ["85-00", "85-15", "85-30", "85-15-ch5"]
# The Table 6.1 test programme of each preset: 20 cycles between its levels (Ch. 4.3) and
# monotonic compression to 30 %.
LEVELS = {"85-00": (0.09, 0.05), "85-15": (0.16, 0.08), "85-30": (0.09, 0.06)}
LEVELS["85-15-ch5"] = LEVELS["85-15"]
FORMS = ["consistent", "literal"]


def programme(name, step=1e-4):
    return [cyclic_path(*LEVELS[name], n_cycles=20, step=step), strain_path([0.30], step)]


def run_path(material, Fs):
    """States and (P, dPdF) along a sequence of deformation gradients."""
    state = material.initial_state(Fs[0].shape[0])
    states, results = [state], []
    for F in Fs:
        P, dPdF, state = material.update(F, state)
        states.append(state)
        results.append((P, dPdF))
    return states, results


def random_path(rng, n_points, n_load=6, n_unload=3, amplitude=0.12):
    """Loading along a random direction from F = I, then a reversal part of the way back."""
    H = amplitude * rng.standard_normal((n_points, 3, 3))
    t = np.r_[np.linspace(0.0, 1.0, n_load + 1)[1:], np.linspace(1.0, 0.5, n_unload + 1)[1:]]
    return [np.eye(3) + ti * H for ti in t]


def numerical_tangent(material, F, state, h=1e-6):
    num = np.empty(F.shape + (3, 3))
    for k in range(3):
        for L in range(3):
            Fp, Fm = F.copy(), F.copy()
            Fp[:, k, L] += h
            Fm[:, k, L] -= h
            Pp = material.update(Fp, state, tangent=False)[0]
            Pm = material.update(Fm, state, tangent=False)[0]
            num[:, :, :, k, L] = (Pp - Pm) / (2.0 * h)
    return num


def second_piola(F, P):
    return np.linalg.solve(F, P)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("start", ["zero", "elastic"])
def test_stress_free_at_the_identity(name, form, start):
    material = EndochronicDamage(presets.load(name), form=form, initial_internal_stress=start)
    P, dPdF, state = material.update(np.tile(np.eye(3), (4, 1, 1)), material.initial_state(4))
    assert np.abs(P).max() < 1e-12 * material.shear_modulus
    assert np.all(material.state_variables(state)["damage"] == 0.0)
    assert np.all(np.isfinite(dPdF))


def test_initial_tangent_is_that_of_linear_elasticity():
    """With S~_j(0) = f_j(I) the virgin tangent is lambda d_ij d_kl + mu (d_ik d_jl +
    d_il d_jk) with the total shear modulus mu of Ch. 6.2.1 (Eqs 5.12, 5.24) and
    lambda = K - 2 mu / 3."""
    params = presets.load("85-15")
    material = EndochronicDamage(params, bulk_modulus=500.0, initial_internal_stress="elastic")
    _, dPdF, _ = material.update(np.eye(3)[None], material.initial_state(1))
    mu, K = params.total_stiffness, 500.0
    d = np.eye(3)
    expected = (K - 2.0 * mu / 3.0) * np.einsum("ij,kl->ijkl", d, d) + mu * (
        np.einsum("ik,jl->ijkl", d, d) + np.einsum("il,jk->ijkl", d, d)
    )
    np.testing.assert_allclose(dPdF[0], expected, atol=1e-9 * K)


@pytest.mark.parametrize("name", PRESETS)
def test_initial_shear_modulus_matches_the_uniaxial_initial_slope(name):
    """With S~_j(0) = 0 the branches start with f_j - S~_j = sum_i mu_ij I, whose second
    derivative term changes the virgin shear modulus; the uniaxial model has the same
    initial slope 3 mu (incompressible)."""
    params = presets.load(name)
    material = EndochronicDamage(params, bulk_modulus=0.0)
    _, dPdF, _ = material.update(np.eye(3)[None], material.initial_state(1))
    slope = simulate_uniaxial(params, [1e-8])[0] / 1e-8
    assert 3.0 * dPdF[0, 0, 1, 0, 1] == pytest.approx(slope, rel=1e-4)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("seed", range(3))
def test_objective_and_symmetric(form, seed):
    """A superposed rotation Q(t) F, a new one at every step, leaves S and every internal
    variable unchanged, and S is symmetric (Eq. 5.3)."""
    rng = np.random.default_rng(seed)
    material = EndochronicDamage(presets.load("85-15"), form=form)
    Fs = random_path(rng, 5)
    rotations = [Rotation.random(5, random_state=seed + n).as_matrix() for n in range(len(Fs))]
    states, results = run_path(material, Fs)
    states_r, results_r = run_path(material, [Q @ F for Q, F in zip(rotations, Fs, strict=True)])
    for Q, F, (P, _), (P_r, _) in zip(rotations, Fs, results, results_r, strict=True):
        S = second_piola(F, P)
        np.testing.assert_allclose(S, np.swapaxes(S, 1, 2), atol=1e-12 * np.abs(S).max())
        np.testing.assert_allclose(second_piola(Q @ F, P_r), S, atol=1e-10 * np.abs(S).max())
    np.testing.assert_allclose(states_r[-1], states[-1], atol=1e-10)


@pytest.mark.parametrize("name", ["85-00", "85-15", "85-30"])
@pytest.mark.parametrize(("bulk", "measure"), [(None, "isochoric"), (0.0, "isochoric"),
                                               (None, "total")])  # fmt: skip
def test_tangent_equals_central_differences_along_loading_and_after_reversal(name, bulk, measure):
    rng = np.random.default_rng(7)
    material = EndochronicDamage(presets.load(name), bulk_modulus=bulk, damage_measure=measure)
    Fs = random_path(rng, 6)
    states, results = run_path(material, Fs)
    damaged = 0
    for n, (F, (_, dPdF)) in enumerate(zip(Fs, results, strict=True)):
        num = numerical_tangent(material, F, states[n])
        error = np.abs(num - dPdF).max(axis=(1, 2, 3, 4)) / np.abs(dPdF).max(axis=(1, 2, 3, 4))
        assert error.max() < 1e-6, (n, error)
        damaged += np.count_nonzero(material.state_variables(states[n + 1])["damage"] > 0.0)
    assert damaged > 0  # the reversal reached the damaged branch of Eq. 5.13


def test_literal_form_tangent_equals_central_differences():
    rng = np.random.default_rng(3)
    material = EndochronicDamage(presets.load("85-15"), form="literal")
    Fs = random_path(rng, 3)
    states, results = run_path(material, Fs)
    for n in (2, len(Fs) - 1):
        num = numerical_tangent(material, Fs[n], states[n], h=1e-5)
        np.testing.assert_allclose(results[n][1], num, atol=1e-5 * np.abs(num).max())


@pytest.mark.parametrize(
    "stretches",
    [(1.0, 1.0, 1.0), (1.1, 1.1, 1.1), (0.9, 1.05, 1.05), (1.2, 1.2, 0.7),
     (1.0, 1.0 + 1e-9, 1.0 - 1e-9), (0.8, 0.8 * (1 + 1e-7), 1.3), (1.1, 1.0, 0.9)],
)  # fmt: skip
def test_ogden_terms_robust_at_equal_stretches(stretches):
    """Stress and tangent at equal, nearly equal and distinct principal stretches (rotated
    off the axes) are continuous and their tangent matches central differences."""
    material = EndochronicDamage(presets.load("85-15"), bulk_modulus=200.0)
    R = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix()
    # A nonzero last increment: |C-bar_n+1 - C-bar_n| of Eq. 5.33 has a kink at zero.
    path = [R @ np.diag([1.05, 0.97, 1.0]), R @ np.diag(stretches)]
    Fs = [F[None] for F in path]
    states, results = run_path(material, Fs)
    P, dPdF = results[-1]
    num = numerical_tangent(material, Fs[-1], states[-2])
    assert np.all(np.isfinite(P)) and np.all(np.isfinite(dPdF))
    np.testing.assert_allclose(dPdF, num, atol=2e-6 * np.abs(dPdF).max())
    # Continuity across coalescing stretches: a perturbation of 1e-10 moves P by O(1e-10).
    Fp = Fs[-1] * (1.0 + 1e-10 * np.array([1.0, -1.0, 0.5]))
    Pp = material.update(Fp, states[-2], tangent=False)[0]
    assert np.abs(Pp - P).max() < 1e-8 * material.shear_modulus


@settings(max_examples=40, deadline=None)
@given(
    c=st.lists(st.floats(0.3, 3.0), min_size=3, max_size=3),
    spread=st.sampled_from([0.0, 1e-12, 1e-8, 1e-4, 1e-2, 0.05, 1.0]),
    alpha=st.floats(-6.0, 12.0).filter(lambda a: abs(a) > 0.05),
)
def test_divided_differences_equal_their_definitions(c, spread, alpha):
    """f1 and f2 of f = mu c^beta equal the quotient definitions where those are accurate
    (spread >= 1e-2) and the derivative limits where the arguments coincide."""
    base = np.sort(c)
    cv = base[0] * (1.0 + spread * (base / base[0] - 1.0))
    mu, beta = np.array([[1.3]]), np.array([[alpha / 2.0 - 1.0]])
    f, f1, f2 = np.empty(3), np.empty((3, 3)), np.empty((3, 3, 3))
    matrix_function(cv, np.log(cv), mu, beta, 0, True, f, f1, f2, np.empty(8), np.empty(3))

    def fn(x, k=0):
        coef = np.prod([beta[0, 0] - i for i in range(k)])
        return mu[0, 0] * coef * x ** (beta[0, 0] - k)

    np.testing.assert_allclose(f, fn(cv), rtol=1e-14)
    for a in range(3):
        assert f1[a, a] == pytest.approx(fn(cv[a], 1), rel=1e-13)
        assert f2[a, a, a] == pytest.approx(fn(cv[a], 2) / 2.0, rel=1e-10, abs=1e-13)
        for b in range(3):
            if abs(cv[a] - cv[b]) > 1e-2 * max(cv[a], cv[b]):
                quotient = (fn(cv[a]) - fn(cv[b])) / (cv[a] - cv[b])
                assert f1[a, b] == pytest.approx(quotient, rel=1e-12)
    if np.ptp(cv) < 1e-9 * cv.max():
        np.testing.assert_allclose(f2, fn(cv.mean(), 2) / 2.0, rtol=1e-6, atol=1e-12)
    lo, mid, hi = np.sort(cv)
    if hi - lo > 0.1 * hi and min(mid - lo, hi - mid) > 0.1 * hi:
        order = np.argsort(cv)
        quotient = ((fn(hi) - fn(mid)) / (hi - mid) - (fn(mid) - fn(lo)) / (mid - lo)) / (hi - lo)
        assert f2[order[0], order[1], order[2]] == pytest.approx(quotient, rel=1e-9)


@settings(max_examples=30, deadline=None)
@given(elements=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6))
def test_jacobi_eigendecomposition(elements):
    A = np.zeros((3, 3))
    A[np.triu_indices(3)] = elements
    A = A + np.triu(A, 1).T
    w, Q = np.empty(3), np.empty((3, 3))
    eigh3(A, w, Q)
    np.testing.assert_allclose(Q @ np.diag(w) @ Q.T, A, atol=1e-13)
    assert np.all(np.diff(w) >= 0.0)
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-13)


@pytest.mark.parametrize("name", PRESETS)
def test_homogeneous_uniaxial_equals_simulate_uniaxial_on_the_table_6_1_programme(name):
    """Incompressibility imposed exactly: the thesis-consistent form reduces to Eqs
    5.35-5.40, to 1e-5 of the peak stress on the preset's cyclic and monotonic tests."""
    params = presets.load(name)
    material = EndochronicDamage(params, bulk_modulus=0.0)
    for strain in programme(name):
        expected = simulate_uniaxial(params, strain)
        got = homogeneous_uniaxial(material, strain)
        assert np.abs(got - expected).max() <= 1e-5 * np.abs(expected).max()


@pytest.mark.parametrize("name", ["85-15", "85-00"])
def test_stiff_bulk_modulus_gives_the_incompressible_response(name):
    """A bulk modulus of 1e6 times the shear modulus: the lateral stress solved by Newton
    with the material's tangent, within 1e-5 of the peak stress."""
    params = presets.load(name)
    material = EndochronicDamage(params, bulk_modulus=1e6 * params.total_stiffness)
    strain = cyclic_path(*LEVELS[name], n_cycles=3, step=5e-4)
    expected = simulate_uniaxial(params, strain)
    got = homogeneous_uniaxial(material, strain)
    assert np.abs(got - expected).max() <= 1e-5 * np.abs(expected).max()


@pytest.mark.parametrize("name", PRESETS)
def test_literal_form_equals_its_uniaxial_reduction(name):
    params = presets.load(name)
    material = EndochronicDamage(params, bulk_modulus=0.0, form="literal")
    for strain in programme(name, step=5e-4):
        expected = literal_uniaxial(params, strain)
        got = homogeneous_uniaxial(material, strain)
        assert np.abs(got - expected).max() <= 1e-5 * np.abs(expected).max()


def test_literal_form_differs_from_the_thesis_by_several_peak_stresses():
    """The statement of issue 21: taken literally (DEV inside Eq. 5.20), 85-15's first
    cycle is several times stiffer than the thesis's uniaxial model."""
    params = presets.load("85-15")
    strain = cyclic_path(0.16, 0.08, n_cycles=2)
    thesis = simulate_uniaxial(params, strain)
    literal = literal_uniaxial(params, strain)
    assert np.abs(literal - thesis).max() > 2.0 * thesis.max()


def test_literal_and_consistent_forms_agree_without_endochronic_branches():
    """With N = 0 both forms are the same Ogden solid: the difference lies in the branches."""
    ogden = EndochronicParameters(
        mu=[0.7, -0.2], alpha=[10.9, -2.0], branch_mu=[], branch_alpha=[], gamma=[],
        c=10.0, s=2.0, beta_c=100.0, beta_s=10.0, m=0.05, p=0.6,
    )  # fmt: skip
    strain = strain_path([0.2, 0.05])
    np.testing.assert_allclose(literal_uniaxial(ogden, strain), simulate_uniaxial(ogden, strain))


def test_pressure_alone_does_not_damage_with_the_isochoric_measure():
    """J < 1 without distortion: |C-bar| = sqrt(3) stays at its maximum, whereas |C| drops
    below sqrt(3) and Eq. 5.13 would damage the virgin point."""
    params = presets.load("85-15")
    F = np.diag([0.98, 0.98, 0.98])[None]
    for measure, damaged in (("isochoric", False), ("total", True)):
        material = EndochronicDamage(params, damage_measure=measure)
        _, _, state = material.update(F, material.initial_state(1))
        assert (material.state_variables(state)["damage"][0] > 0.0) == damaged


def test_update_is_pure():
    material = EndochronicDamage(presets.load("85-30"))
    rng = np.random.default_rng(0)
    F = np.eye(3) + 0.05 * rng.standard_normal((8, 3, 3))
    state = material.initial_state(8)
    F0, state0 = F.copy(), state.copy()
    first = material.update(F, state)
    second = material.update(F, state)
    np.testing.assert_array_equal(F, F0)
    np.testing.assert_array_equal(state, state0)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


def test_update_into_reused_arrays_equals_fresh_ones():
    """``out=`` gives the same results as the allocating call, in the arrays passed, and
    refuses arrays of the wrong kind or ones that alias the input."""
    material = EndochronicDamage(presets.load("85-15"))
    rng = np.random.default_rng(1)
    F = np.eye(3) + 0.05 * rng.standard_normal((5, 3, 3))
    state = material.initial_state(5)
    fresh = material.update(F, state)
    out = (
        np.full((5, 3, 3), np.nan),
        np.full((5, 3, 3, 3, 3), np.nan),
        np.full_like(state, np.nan),
    )
    reused = material.update(F, state, out=out)
    for a, b, c in zip(fresh, reused, out, strict=True):
        np.testing.assert_array_equal(a, b)
        assert b is c
    P, dPdF, new_state = material.update(F, state, tangent=False, out=(out[0], None, out[2]))
    assert dPdF is None
    np.testing.assert_array_equal(P, fresh[0])
    with pytest.raises(MaterialError, match="out: dPdF must be"):
        material.update(F, state, out=(out[0], np.empty((5, 9, 9)), out[2]))
    with pytest.raises(MaterialError, match="out: new_state shares memory"):
        material.update(F, state, out=(out[0], out[1], state))
    with pytest.raises(MaterialError, match="out: expected a tuple"):
        material.update(F, state, out=out[0])


def test_bad_input_is_refused_with_a_clear_message():
    material = EndochronicDamage(presets.load("85-15"))
    state = material.initial_state(2)
    with pytest.raises(MaterialError, match=r"F: expected shape \(n, 3, 3\)"):
        material.update(np.eye(3), state)
    with pytest.raises(MaterialError, match="state: expected shape"):
        material.update(np.tile(np.eye(3), (3, 1, 1)), state)
    with pytest.raises(MaterialError, match="det F <= 0 at 1 of 2 points"):
        material.update(np.stack([np.eye(3), -np.eye(3)]), state)
    with pytest.raises(MaterialError, match="bulk_modulus"):
        EndochronicDamage(presets.load("85-15"), bulk_modulus=-1.0)
    with pytest.raises(MaterialError, match="form"):
        EndochronicDamage(presets.load("85-15"), form="dev-inside")
    with pytest.raises(MaterialError, match="damage_measure"):
        EndochronicDamage(presets.load("85-15"), damage_measure="C")
    with pytest.raises(ValueError, match=r"Eq\. 5\.11"):
        EndochronicParameters.from_dict(
            {**presets.load("85-15").to_dict(), "mu": [-0.7483]}
        )  # a parameter file that fails Eq. 5.11 never reaches the material


@pytest.mark.parametrize("measure", ["isochoric", "total"])
def test_numba_kernel_equals_the_numpy_implementation(measure):
    """The point-by-point Mandel kernel and the full-tensor NumPy update agree to
    round-off: stress, tangent and state, along loading and after a reversal."""
    from mechanics.material._numpy import update_numpy

    material = EndochronicDamage(presets.load("85-15"), damage_measure=measure)
    state = material.initial_state(20)
    for F in random_path(np.random.default_rng(11), 20):
        P, dPdF, new = material.update(F, state)
        P_np, dPdF_np, new_np = update_numpy(material, F, state)
        np.testing.assert_allclose(P_np, P, atol=1e-12 * np.abs(P).max())
        np.testing.assert_allclose(dPdF_np, dPdF, atol=1e-11 * np.abs(dPdF).max())
        np.testing.assert_allclose(new_np, new, atol=1e-12)
        state = new


@given(seed=st.integers(0, 2**31 - 1))
@settings(max_examples=25, deadline=None)
def test_free_reversals_from_a_frozen_update_equal_the_free_update(seed):
    """The decisions the rule takes freely (Eq. 5.34) are recovered from an update whose
    decisions were imposed: a solver needs no extra update to check its frozen ones."""
    material = EndochronicDamage(presets.load("85-15"))
    rng = np.random.default_rng(seed)
    n = 16
    H = 0.05 * rng.standard_normal((n, 3, 3))
    state = material.initial_state(n)
    for t in (0.5, 1.0, 0.7 + 0.6 * rng.random()):
        _, _, state = material.update(np.eye(3) + t * H, state, tangent=False)
    F = np.eye(3) + (0.6 + 0.8 * rng.random((n, 1, 1))) * H
    _, _, free = material.update(F, state, tangent=False)
    expected = material.reversals(state, free)
    imposed = rng.integers(0, 2, n).astype(np.int8)
    _, _, frozen = material.update(F, state, tangent=False, reversal=imposed)
    np.testing.assert_array_equal(material.free_reversals(state, frozen), expected)
    unchanged = material.update(np.eye(3) + 0.9 * H, state, tangent=False)[2]
    assert not material.free_reversals(unchanged, unchanged).any()
