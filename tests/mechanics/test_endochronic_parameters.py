"""EndochronicParameters: validation, conversions and the derived quantities of Table 6.1."""

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mechanics import EndochronicParameters, presets

BASE = dict(
    mu=[1.0],
    alpha=[8.0],
    branch_mu=[[2.0], [0.5]],
    branch_alpha=[[1.2], [1.5]],
    gamma=[0.01, 0.2],
    c=10.0,
    s=2.0,
    beta_c=100.0,
    beta_s=10.0,
    m=0.05,
    p=0.6,
)


def make(**changes):
    return EndochronicParameters(**{**BASE, **changes})


@pytest.mark.parametrize(
    ("changes", "field", "rule"),
    [
        ({"mu": [-1.0]}, "mu, alpha", "mu_k * alpha_k > 0"),
        ({"alpha": [0.0]}, "mu, alpha", "mu_k * alpha_k > 0"),
        ({"branch_alpha": [[1.2], [-1.5]]}, "branch_mu, branch_alpha", "mu_ij * alpha_ij > 0"),
        ({"gamma": [0.01, 0.0]}, "gamma", "gamma_j > 0"),
        ({"c": 0.0}, "c", "c > 0"),
        ({"s": 0.99}, "s", "s >= 1"),
        ({"beta_c": -1.0}, "beta_c", "beta_c > 0"),
        ({"beta_s": 0.0}, "beta_s", "beta_s > 0"),
        ({"m": 0.0}, "m", "m > 0"),
        ({"p": -0.5}, "p", "p > 0"),
        ({"alpha": [8.0, 2.0]}, "mu, alpha", "same length"),
        ({"mu": [], "alpha": []}, "mu, alpha", "M >= 1"),
        ({"branch_alpha": [[1.2]]}, "branch_mu, branch_alpha", "N x P"),
        ({"branch_mu": [[2.0], [0.5, 1.0]]}, "branch_mu", "same number P"),
        ({"gamma": [0.01]}, "gamma", "one value per endochronic branch"),
        ({"c": float("nan")}, "c", "finite"),
        ({"mu": [float("inf")]}, "mu", "finite"),
        ({"damage": "yes"}, "damage", "True or False"),
    ],
)
def test_invalid_parameters_name_field_and_rule(changes, field, rule):
    with pytest.raises(ValueError) as error:
        make(**changes)
    message = str(error.value)
    assert message.startswith(field)
    assert rule in message


def test_s_equal_one_and_no_branches_are_valid():
    params = make(s=1.0, branch_mu=[], branch_alpha=[], gamma=[])
    assert (params.M, params.N, params.P) == (1, 0, 0)
    assert params.branch_moduli == ()
    assert params.total_stiffness == params.ground_state_modulus == 4.0
    assert params.n_parameters == 2 * 1 + 6


def test_inputs_are_normalised_to_tuples_of_float():
    params = make(mu=np.array([1]), branch_mu=np.array([[2.0], [0.5]]))
    assert params.mu == (1.0,) and isinstance(params.mu[0], float)
    assert params.branch_mu == ((2.0,), (0.5,))
    assert hash(params) == hash(make())
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.c = 1.0


def test_sizes_and_parameter_count():
    params = make(
        mu=[1.0, -0.1],
        alpha=[8.0, -2.0],
        branch_mu=[[2.0, 0.1], [0.5, 0.2], [0.3, 0.3]],
        branch_alpha=[[1.2, 3.0], [1.5, 2.0], [1.0, 1.0]],
        gamma=[0.01, 0.2, 0.3],
    )
    assert (params.M, params.N, params.P) == (2, 3, 2)
    assert params.n_parameters == 2 * 2 + 2 * 2 * 3 + 3 + 6 == len(params.to_vector())


def test_derived_moduli_follow_their_definitions():
    params = make(mu=[1.0, -0.1], alpha=[8.0, -2.0], branch_mu=[[2.0], [0.5]])
    assert params.ground_state_modulus == pytest.approx((1.0 * 8.0 + 0.1 * 2.0) / 2)  # (5.12)
    assert params.branch_moduli == pytest.approx((2.0 * 1.2 / 2, 0.5 * 1.5 / 2))  # (5.24)
    assert params.total_stiffness == pytest.approx(4.1 + 1.2 + 0.375)
    assert params.stabilized_saturation == 5.0


def test_dict_and_json_round_trip_exactly():
    params = presets.load("85-15")
    assert EndochronicParameters.from_dict(params.to_dict()) == params
    text = params.to_json()
    assert json.loads(text)["branch_alpha"] == [[0.8418], [1.5255], [1.6687]]
    assert EndochronicParameters.from_json(text) == params
    undamaged = dataclasses.replace(params, damage=False)
    assert EndochronicParameters.from_json(undamaged.to_json(indent=None)) == undamaged


def test_from_dict_rejects_unknown_and_missing_fields():
    data = make().to_dict()
    with pytest.raises(ValueError, match=r"unknown parameter field\(s\) \['mu_1'\]"):
        EndochronicParameters.from_dict({**data, "mu_1": 1.0})
    del data["gamma"]
    with pytest.raises(ValueError, match=r"missing parameter field\(s\) \['gamma'\]"):
        EndochronicParameters.from_dict(data)
    with pytest.raises(ValueError, match="invalid JSON"):
        EndochronicParameters.from_json("{mu: 1}")
    with pytest.raises(ValueError, match="JSON object"):
        EndochronicParameters.from_json("[1, 2]")


def test_damage_defaults_to_true_in_from_dict():
    data = make(damage=False).to_dict()
    del data["damage"]
    assert EndochronicParameters.from_dict(data).damage is True


def test_vector_round_trip_and_order():
    params = make()
    vector = params.to_vector()
    # Ch. 5.4.2 order: mu_k, alpha_k, mu_ij, alpha_ij, gamma_j, c, s, beta_c, beta_s, m, p.
    np.testing.assert_array_equal(
        vector, [1.0, 8.0, 2.0, 0.5, 1.2, 1.5, 0.01, 0.2, 10.0, 2.0, 100.0, 10.0, 0.05, 0.6]
    )
    assert EndochronicParameters.from_vector(vector, M=1, N=2, P=1) == params
    with pytest.raises(ValueError, match="expected 14 values"):
        EndochronicParameters.from_vector(vector[:-1], M=1, N=2, P=1)


@st.composite
def parameter_sets(draw):
    M, N, P = draw(st.integers(1, 3)), draw(st.integers(0, 3)), draw(st.integers(1, 2))
    positive = st.floats(1e-3, 1e3)

    def signed_pair():
        sign = draw(st.sampled_from([-1.0, 1.0]))
        return sign * draw(positive), sign * draw(positive)

    elastic = [signed_pair() for _ in range(M)]
    branches = [[signed_pair() for _ in range(P)] for _ in range(N)]
    return EndochronicParameters(
        mu=[pair[0] for pair in elastic],
        alpha=[pair[1] for pair in elastic],
        branch_mu=[[pair[0] for pair in row] for row in branches],
        branch_alpha=[[pair[1] for pair in row] for row in branches],
        gamma=[draw(positive) for _ in range(N)],
        c=draw(positive),
        s=1.0 + draw(st.floats(0.0, 100.0)),
        beta_c=draw(positive),
        beta_s=draw(positive),
        m=draw(positive),
        p=draw(positive),
        damage=draw(st.booleans()),
    )


@settings(max_examples=50, deadline=None)
@given(parameter_sets())
def test_round_trips_hold_for_any_valid_parameters(params):
    assert EndochronicParameters.from_json(params.to_json()) == params
    assert (
        EndochronicParameters.from_vector(
            params.to_vector(), params.M, params.N, params.P, params.damage
        )
        == params
    )
    assert params.n_parameters == params.to_vector().size
    assert params.ground_state_modulus > 0 and all(mu > 0 for mu in params.branch_moduli)


# Table 6.1 as printed: initial shear moduli (elastic, branches), total stiffness and c/s
# (Ch. 6.2.1-6.2.2), 4 decimals.
TABLE_6_1 = {
    "85-00": {"mu_e": 5.1922, "mu_i": (0.0011, 0.0002), "total": 5.1941, "c_s": 11.9027},
    "85-15": {"mu_e": 4.0768, "mu_i": (2.3766, 2.1910, 3.6688), "total": 12.3132, "c_s": 14.4811},
    "85-30": {"mu_e": 0.7037, "mu_i": (7.2038, 0.0001, 0.3792), "total": 8.2868, "c_s": 99.0748},
}
TABLE_5_1 = {"mu_e": 7.5939, "mu_i": (7.1034, 0.7857, 0.3415)}


def rounding_bound(weights_and_factors):
    """Largest change of sum(mu * alpha) / 2 when every printed mu, alpha is off by half a
    unit of the 4th decimal, plus half a unit for the printed result."""
    half = 0.5e-4
    return sum((abs(mu) + abs(alpha)) * half / 2 for mu, alpha in weights_and_factors) + half


@pytest.mark.parametrize("name", sorted(TABLE_6_1))
def test_derived_moduli_agree_with_table_6_1_to_printing_precision(name):
    params, printed = presets.load(name), TABLE_6_1[name]
    elastic = list(zip(params.mu, params.alpha, strict=True))
    assert abs(params.ground_state_modulus - printed["mu_e"]) <= rounding_bound(elastic)
    for j, mu_j in enumerate(params.branch_moduli):
        terms = list(zip(params.branch_mu[j], params.branch_alpha[j], strict=True))
        assert abs(mu_j - printed["mu_i"][j]) <= rounding_bound(terms)
    assert round(params.stabilized_saturation, 4) == printed["c_s"]


@pytest.mark.parametrize("name", ["85-15", "85-30"])
def test_total_stiffness_equals_table_sum_and_printed_value(name):
    params, printed = presets.load(name), TABLE_6_1[name]
    assert math.isclose(printed["mu_e"] + sum(printed["mu_i"]), printed["total"], abs_tol=1e-9)
    assert params.total_stiffness == pytest.approx(printed["total"], abs=1e-3)


def test_total_stiffness_85_00_misprinted_in_thesis():
    # Ch. 6.2.1 prints 5.1941 MPa, but Table 6.1's own entries sum to 5.1935 and the
    # parameters give 5.1938: the printed total is a typo; the property follows Eq. 6.2.1.
    params, printed = presets.load("85-00"), TABLE_6_1["85-00"]
    table_sum = printed["mu_e"] + sum(printed["mu_i"])
    assert round(table_sum, 4) == 5.1935
    assert params.total_stiffness == pytest.approx(5.19375, abs=1e-5)
    assert abs(params.total_stiffness - printed["total"]) > 3e-4


def test_derived_moduli_agree_with_table_5_1():
    params = presets.load("85-15-ch5")
    elastic = list(zip(params.mu, params.alpha, strict=True))
    assert abs(params.ground_state_modulus - TABLE_5_1["mu_e"]) <= rounding_bound(elastic)
    for j, mu_j in enumerate(params.branch_moduli):
        terms = list(zip(params.branch_mu[j], params.branch_alpha[j], strict=True))
        assert abs(mu_j - TABLE_5_1["mu_i"][j]) <= rounding_bound(terms)
    assert params.n_parameters == 17  # "a total of 17 material parameters" (Ch. 5.4.3)
