"""Calibration workbench (Eq. 5.41): constraints by reparametrisation, objective,
variable projection, a small fit, trust metrics, JSON round-trip, pure Ogden fits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mechanics import (
    CalibrationResult,
    CalibrationTest,
    EndochronicParameters,
    MechanicsError,
    calibrate,
    cyclic_path,
    presets,
    simulate_uniaxial,
    strain_path,
)
from mechanics.calibration import (
    CalibrationBounds,
    Objective,
    ParameterSpace,
    Refinement,
    SearchStrategy,
    decimate,
    fit_ogden,
    model_strain,
    ogden_test,
    synthetic_tests,
)

SPACES = [
    ParameterSpace(1, 3, 1),
    ParameterSpace(2, 2, 2, alpha_signs=(1, -1), branch_alpha_signs=((1, -1), (1, 1))),
    ParameterSpace(1, 0, 0, damage=False, fit_offset=False),
]


@st.composite
def free_vectors(draw, space):
    low, high = space.free_bounds()
    fractions = draw(st.lists(st.floats(0.0, 1.0), min_size=space.size, max_size=space.size))
    return low + np.array(fractions) * (high - low)


@pytest.mark.parametrize("space", SPACES, ids=["M1N3P1", "M2N2P2", "ogden"])
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_every_free_vector_in_the_box_satisfies_the_constraints(space, data):
    x = data.draw(free_vectors(space))
    params, offset = space.unpack(x)  # EndochronicParameters validates Eqs 5.11, 5.21, 5.27
    bounds = space.bounds
    for mu, alpha in zip(params.mu, params.alpha, strict=True):
        assert mu * alpha > 0.0
    for row_mu, row_alpha in zip(params.branch_mu, params.branch_alpha, strict=True):
        assert all(m * a > 0.0 for m, a in zip(row_mu, row_alpha, strict=True))
    assert 1.0 <= params.s <= params.c * (1 + 1e-12)  # s <= c (Eq. 5.41)
    gamma = np.array(params.gamma)
    assert np.all(np.diff(gamma) >= 0.0)  # ordered branches
    assert np.all(
        (gamma >= bounds.gamma[0] * (1 - 1e-12)) & (gamma <= bounds.gamma[1] * (1 + 1e-12))
    )
    assert np.sign(params.alpha).tolist() == list(space.alpha_signs)
    if space.fit_offset:
        assert bounds.strain_offset[0] <= offset <= bounds.strain_offset[1]
    # pack inverts unpack (gamma: up to the stick-breaking of a fraction at 1)
    y = space.pack(params, offset)
    np.testing.assert_allclose(space.unpack(y)[0].to_vector(), params.to_vector(), rtol=1e-9)


@pytest.mark.parametrize("space", SPACES[:2], ids=["M1N3P1", "M2N2P2"])
def test_lmfit_expressions_equal_the_numpy_maps(space):
    x = 0.5 * np.add(*space.free_bounds()) + 0.1
    x = space.clip(x)
    lm = space.parameters(x)
    expected = dict(zip(space.model_names, space.model_vector(x), strict=True))
    for name, value in expected.items():
        if name != "strain_offset":
            assert lm[name].value == pytest.approx(value, rel=1e-12)
            assert lm[name].expr is not None


def test_table_61_presets_round_trip_through_the_space():
    for name in ("85-00", "85-15", "85-30"):
        params = presets.load(name)
        space = ParameterSpace(1, params.N, 1)
        back, offset = space.unpack(space.pack(params, 0.012))
        np.testing.assert_allclose(back.to_vector(), params.to_vector(), rtol=1e-12)
        assert offset == 0.012
        assert space.size == params.n_parameters + 1  # 17 + eps_o for 85-15 (Ch. 5.4.3)


def test_bounds_are_checked():
    with pytest.raises(ValueError, match="bounds.gamma"):
        CalibrationBounds(gamma=(0.0, 1.0))
    with pytest.raises(ValueError, match="bounds.s"):
        CalibrationBounds(s=(0.5, 2.0))
    with pytest.raises(ValueError, match="low < high"):
        CalibrationBounds(m=(1.0, 0.1))
    assert CalibrationBounds.from_dict(CalibrationBounds().to_dict()) == CalibrationBounds()


def test_calibration_test_rejects_bad_input():
    with pytest.raises(ValueError, match="same length"):
        CalibrationTest(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="weight"):
        CalibrationTest(np.zeros(3), np.zeros(3), weight=0.0)
    with pytest.raises(ValueError, match="below 1"):
        CalibrationTest(np.array([0.0, 1.0]), np.zeros(2))


def test_model_strain_applies_the_offset_and_the_toe():
    strain = np.array([0.0, 0.005, 0.01, 0.02])
    lam3, toe = model_strain(strain, 0.01)
    np.testing.assert_array_equal(toe, [True, True, True, False])
    np.testing.assert_allclose(lam3, [1.0, 1.0, 1.0, 0.99])
    lam3, toe = model_strain(-strain, 0.0)  # tension is kept when there is no offset
    np.testing.assert_allclose(lam3, 1.0 + strain)
    assert not toe.any()


def _tests(params, offset=0.012, noise=0.0, seed=0, n_cycles=20, step=1e-4):
    return synthetic_tests(
        params, strain_max=0.16, strain_min=0.08, n_cycles=n_cycles, strain_offset=offset,
        noise_fraction=noise, step=step, seed=seed,
    )  # fmt: skip


def test_objective_is_eq_5_41_and_vanishes_at_the_truth():
    params = presets.load("85-15")
    tests, truth = _tests(params)
    space = ParameterSpace(1, 3, 1)
    x = space.pack(params, 0.012)
    assert Objective(tests, space).mse(x) < 1e-24
    # weighted mean squared error of Eq. 5.41 from its definition
    weighted = [
        CalibrationTest(t.strain, t.stress + 0.01 * (i + 1), weight=w)
        for i, (t, w) in enumerate(zip(tests, (2.0, 0.5), strict=True))
    ]
    expected = (2.0 * 0.01**2 * tests[0].strain.size + 0.5 * 0.02**2 * tests[1].strain.size) / (
        2.0 * tests[0].strain.size + 0.5 * tests[1].strain.size
    )
    assert Objective(weighted, space).mse(x) == pytest.approx(expected, rel=1e-9)


def test_projection_recovers_the_moduli_exactly():
    params = presets.load("85-15")
    tests, _ = _tests(params, n_cycles=3)
    space = ParameterSpace(1, 3, 1)
    objective = Objective(tests, space)
    x = space.pack(params, 0.012)
    wrong = x.copy()
    elastic, branch = space.modulus_slices
    wrong[elastic] += 0.7
    wrong[branch] -= np.array([0.3, 0.5, -0.4])
    projected, residual = objective.project(wrong)
    np.testing.assert_allclose(projected, x, atol=1e-7)
    assert np.abs(residual).max() < 1e-9
    # the basis columns add up to the full model
    A = objective.basis(x)
    coef = np.concatenate([[params.ground_state_modulus], params.branch_moduli])
    np.testing.assert_allclose(A @ coef, objective.target, atol=1e-10)


def test_decimation_keeps_reversals_and_model_accuracy():
    params = presets.load("85-15")
    path = cyclic_path(0.16, 0.08, 5)
    keep = decimate(path, 1e-3)
    assert 0.09 * path.size < keep.size < 0.15 * path.size
    peaks = np.flatnonzero(np.isclose(path, 0.16))
    valleys = np.flatnonzero(np.isclose(path, 0.08))
    assert set(peaks) <= set(keep) and set(valleys) <= set(keep)
    fine = simulate_uniaxial(params, path)
    coarse = simulate_uniaxial(params, path[keep])
    assert np.abs(coarse - fine[keep]).max() < 1e-3 * fine.max()


def _small_problem(noise=0.0, seed=0):
    truth = EndochronicParameters(
        mu=[0.8], alpha=[8.0], branch_mu=[[4.0]], branch_alpha=[[1.2]], gamma=[0.02],
        c=8.0, s=2.0, beta_c=200.0, beta_s=20.0, m=0.05, p=0.6,
    )  # fmt: skip
    tests, clean = synthetic_tests(
        truth, strain_max=0.12, strain_min=0.06, n_cycles=3, monotonic_strain=0.2,
        strain_offset=0.01, noise_fraction=noise, step=1e-3, seed=seed,
    )  # fmt: skip
    return truth, tests, clean


@pytest.fixture(scope="module")
def small_fit():
    truth, tests, clean = _small_problem(noise=0.01)
    result = calibrate(
        tests, n_branches=1, seed=3, n_starts=6, batch_size=6, max_nfev=600, workers=1,
        warn=False,
    )  # fmt: skip
    return truth, tests, clean, result


def test_small_fit_reaches_the_noise_level(small_fit):
    truth, tests, clean, result = small_fit
    sizes = np.array([c.size for c in clean])  # noise pooled over points, as the RMSE
    noise = np.sqrt(np.sum(sizes * np.array([0.01 * c.max() for c in clean]) ** 2) / sizes.sum())
    assert result.rmse <= 1.05 * noise
    assert result.strain_offset == pytest.approx(0.01, abs=1e-3)
    for test, stress in zip(tests, clean, strict=True):
        model = result.simulate(test.strain)
        assert np.abs(model - stress).max() < 0.03 * stress.max()
    assert (result.per_test["r2"] > 0.99).all()
    assert 0.0 < result.agreement <= 1.0
    assert result.n_evaluations > 0 and result.evaluation_rate > 0


def test_trust_metrics_are_consistent(small_fit):
    _, _, _, result = small_fit
    corr = result.correlation
    names = result.space.model_names
    assert list(corr.columns) == names
    np.testing.assert_allclose(np.diag(corr), 1.0)
    np.testing.assert_allclose(corr.to_numpy(), corr.to_numpy().T, atol=1e-12)
    assert np.all(np.abs(corr.to_numpy()) <= 1.0)
    for name in names + ["mu_e", "mu_i_1", "mu_total", "c_over_s"]:
        assert result.stderr[name] >= 0.0
    # mu_e = mu_1 alpha_1 / 2: its error follows from the propagated covariance
    table = result.table()
    row = table.set_index("symbol").loc["mu_e"]
    assert row["value"] == pytest.approx(result.parameters.ground_state_modulus)


def test_json_round_trip(small_fit):
    _, tests, _, result = small_fit
    text = result.to_json()
    back = CalibrationResult.from_json(text)
    assert back.to_json() == text
    assert back.parameters == result.parameters
    np.testing.assert_array_equal(back.simulate(tests[0].strain), result.simulate(tests[0].strain))
    with pytest.raises(ValueError, match="format"):
        CalibrationResult.from_json('{"format": "other"}')


def test_result_does_not_depend_on_the_number_of_workers():
    _, tests, _ = _small_problem(noise=0.01, seed=1)
    options = dict(n_branches=1, seed=5, n_starts=2, batch_size=2, max_nfev=150, warn=False)
    one = calibrate(tests, workers=1, **options)
    two = calibrate(tests, workers=2, **options)
    assert one.free_vector == two.free_vector
    assert one.to_json() == two.to_json()


def test_unidentified_parameters_are_flagged():
    # a monotonic test alone cannot identify the cyclic softening s, beta_s
    _, tests, _ = _small_problem(noise=0.01)
    with pytest.warns(UserWarning, match="not identified|bound"):
        result = calibrate(
            tests[1:], n_branches=1, n_starts=2, batch_size=2, max_nfev=200, workers=1
        )
    assert result.warnings


def test_pure_ogden_fit_recovers_known_parameters():
    mu, alpha = np.array([0.6, 0.004]), np.array([1.5, 6.0])
    stretch_t = np.linspace(1.0, 3.0, 81)
    stretch_c = np.linspace(1.0, 0.6, 41)

    def nominal(lam):
        return sum(
            m * (lam ** (a - 1) - lam ** (-a / 2 - 1)) for m, a in zip(mu, alpha, strict=True)
        )

    tests = [ogden_test(stretch_t, nominal(stretch_t)), ogden_test(stretch_c, nominal(stretch_c))]
    result = fit_ogden(tests, n_ogden=2, seed=0, workers=1, n_starts=4, max_nfev=800, warn=False)
    assert result.parameters.N == 0 and not result.parameters.damage
    order = np.argsort(result.parameters.alpha)
    np.testing.assert_allclose(np.array(result.parameters.alpha)[order], alpha, rtol=1e-4)
    np.testing.assert_allclose(np.array(result.parameters.mu)[order], mu, rtol=1e-4)
    assert all(
        m * a > 0 for m, a in zip(result.parameters.mu, result.parameters.alpha, strict=True)
    )
    assert result.rmse < 1e-8
    # the Ogden fit is the same model: simulate_uniaxial reproduces the data
    np.testing.assert_allclose(
        -simulate_uniaxial(result.parameters, 1.0 - stretch_t), nominal(stretch_t), atol=1e-7
    )


def test_calibrate_rejects_bad_options():
    _, tests, _ = _small_problem()
    with pytest.raises(ValueError, match="strategy"):
        calibrate(tests, strategy="annealing")
    with pytest.raises(ValueError, match="n_starts"):
        calibrate(tests, n_starts=0)
    with pytest.raises(ValueError, match="tests"):
        calibrate([])
    with pytest.raises(ValueError, match="n_branch_terms"):
        calibrate(tests, n_branch_terms=0)
    assert strain_path([0.1]).size  # paths used above are the public ones


def test_differential_evolution_is_deterministic_and_refined():
    _, tests, _ = _small_problem(noise=0.01, seed=2)
    options = dict(
        n_branches=1, strategy="evolution", evolution_iterations=8, evolution_population=5,
        refine_nfev=100, seed=4, warn=False,
    )  # fmt: skip
    one = calibrate(tests, workers=1, **options)
    two = calibrate(tests, workers=2, **options)
    assert one.free_vector == two.free_vector
    stages = list(one.starts["stage"])
    assert stages == ["evolution", "refine"]
    assert one.starts["rmse_MPa"].iloc[1] <= one.starts["rmse_MPa"].iloc[0]


def test_option_groups_are_the_keyword_call():
    _, tests, _ = _small_problem(noise=0.01, seed=1)
    keywords = calibrate(
        tests, n_branches=1, fit_offset=False, strain_offset=0.01, bounds={"gamma": (1e-3, 0.5)},
        seed=5, n_starts=2, batch_size=2, max_nfev=150, strain_step=3e-3, n_refine=1,
        refine_nfev=80, workers=1, warn=False,
    )  # fmt: skip
    groups = calibrate(
        tests,
        space=ParameterSpace(
            N=1, fit_offset=False, strain_offset=0.01, bounds=CalibrationBounds(gamma=(1e-3, 0.5))
        ),
        search=SearchStrategy(seed=5, n_starts=2, batch_size=2, max_nfev=150),
        refinement=Refinement(strain_step=3e-3, n_refine=1, refine_nfev=80),
        workers=1,
        warn=False,
    )
    assert groups.to_json() == keywords.to_json()
    assert list(groups.starts["stage"]) == ["start", "start", "refine"]


def test_option_groups_are_frozen_and_checked():
    search = SearchStrategy()
    assert (search.strategy, search.n_starts, search.max_nfev, search.seed) == (
        "multistart", 32, 1500, 0,
    )  # fmt: skip
    assert Refinement() == Refinement(strain_step=None, n_refine=2, refine_nfev=2000)
    assert (ParameterSpace().M, ParameterSpace().N, ParameterSpace().P) == (1, 3, 1)
    with pytest.raises(AttributeError):
        search.n_starts = 4
    with pytest.raises(MechanicsError, match="strategy"):
        SearchStrategy(strategy="annealing")
    with pytest.raises(MechanicsError, match="refine_nfev"):
        Refinement(refine_nfev=0)
    _, tests, _ = _small_problem()
    with pytest.raises(TypeError, match="n_starts"):
        calibrate(tests, search=SearchStrategy(), n_starts=4)
    with pytest.raises(TypeError, match="unexpected"):
        calibrate(tests, n_start=4)
