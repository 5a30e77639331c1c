"""Refitting the semi-mechanistic law's constants: ground truth from the law itself."""

from dataclasses import replace

import numpy as np
import pytest

from contact import THESIS_CONSTANTS
from contact._table_3_2 import TABLE_3_2
from contact.refit import (
    ContactCurve,
    calibrate_radius_parameters,
    fit_radius,
    fit_softening,
    law_curve,
    refit,
)
from contact.semimechanistic import SemiMechanisticLaw, radius_coefficients

R = 10.0
# 4 SC, 3 DC, 3 HC materials of Table 3.2 spanning lambda = 117 ... 5933
MATERIALS = [TABLE_3_2[i] for i in (0, 5, 10, 16, 17, 24, 33, 34, 42, 50)]
FIELDS = ("alpha", "beta", "delta", "h_max", "gamma_h_max", "q", "r", "l")


def _grid(E, nu, sigma_y, loading, constants):
    """Samples from the elastic regime to 0.9 (2R) or past the zero porosity limit."""
    law = SemiMechanisticLaw(E, nu, sigma_y, R, loading, constants)
    end = 0.9 * 2 * R if loading == "SC" else min(1.15 * law.gamma_zp, 0.95 * 2 * R)
    return np.unique(
        np.concatenate([np.geomspace(2e-4 * R, end, 90), np.linspace(0, end, 91)[1:]])
    )


def _curves(constants, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for loading, E, nu, sigma_y, _ in MATERIALS:
        c = law_curve(
            E, nu, sigma_y, R, loading, _grid(E, nu, sigma_y, loading, constants), constants
        )
        if noise:
            scatter = 1.0 + noise * rng.standard_normal((2, c.gamma.size))
            c = replace(c, radius=c.radius * scatter[0], hardness=c.hardness * scatter[1])
        out.append(c)
    return out


def _perturbed(seed=3, size=0.05):
    rng = np.random.default_rng(seed)

    def p(values):
        return tuple(float(v * (1 + size * rng.choice([-1, 1]))) for v in values)

    k = THESIS_CONSTANTS
    b = {"SC": (1.0, 1.0, 1.0), "DC": p(k.b["DC"]), "HC": p(k.b["HC"])}
    return replace(k, b=b, **{f: p(getattr(k, f)) for f in FIELDS})


def _max_relative_error(fitted, truth):
    errors = [
        np.abs(np.array(getattr(fitted, f)) / np.array(getattr(truth, f)) - 1) for f in FIELDS
    ]
    errors += [np.abs(np.array(fitted.b[lc]) / np.array(truth.b[lc]) - 1) for lc in ("DC", "HC")]
    return max(float(e.max()) for e in errors)


@pytest.fixture(scope="module")
def perturbed():
    return _perturbed()


def test_calibrate_radius_parameters_recovers_eq_3_19():
    loading, E, nu, sigma_y, _ = MATERIALS[5]
    c = law_curve(E, nu, sigma_y, R, loading, np.linspace(0.01, 8.0, 50))
    D = calibrate_radius_parameters(c)
    np.testing.assert_allclose(D, radius_coefficients(c.lam, loading), rtol=1e-9)


def test_refit_returns_the_thesis_constants_from_thesis_curves():
    fitted = refit(_curves(THESIS_CONSTANTS))
    assert _max_relative_error(fitted, THESIS_CONSTANTS) < 1e-8
    assert fitted.b["SC"] == (1.0, 1.0, 1.0)
    assert fitted.Gamma == THESIS_CONSTANTS.Gamma and fitted.tau == THESIS_CONSTANTS.tau


def test_refit_recovers_perturbed_constants(perturbed):
    assert _max_relative_error(THESIS_CONSTANTS, perturbed) > 0.04  # the start is off
    fitted = refit(_curves(perturbed))
    assert _max_relative_error(fitted, perturbed) < 1e-6


def _functions(k, curves):
    lam = np.array([c.lam for c in curves])
    zeta = np.array([c.E / (3 * (1 - 2 * c.nu) * c.sigma_y) for c in curves])
    D = np.concatenate([radius_coefficients(lam, lc, k) for lc in ("SC", "DC", "HC")])
    return {
        "D (3.19)": D,
        "H_max (3.24)": k.h_max[0] * np.tanh(k.h_max[1] * lam ** k.h_max[2]),
        "gamma_H_max (3.25)": np.exp(k.gamma_h_max[0] / lam ** k.gamma_h_max[1]) - 1,
        "q (3.44)": k.q[0] * np.tanh(k.q[1] * lam ** k.q[2]),
        "r (3.45)": np.exp(k.r[0] / lam ** k.r[1]),
        "l (3.52)": 1 - 1 / (1 + k.l[0] * zeta ** k.l[1]),
    }


def test_refit_is_robust_to_half_a_percent_noise(perturbed):
    curves = _curves(perturbed, noise=0.005, seed=0)
    fitted = refit(curves)
    # the refitted law reproduces the noise-free truth better than the noise level
    for c in curves:
        truth, law = c.law(perturbed), c.law(fitted)
        np.testing.assert_allclose(law.hardness(c.gamma), truth.hardness(c.gamma), rtol=5e-3)
        np.testing.assert_allclose(law.radius(c.gamma), truth.radius(c.gamma), rtol=5e-3)
    # material functions at the curves' lambda and zeta; the location of the maximum is the
    # least determined (H is flat at its top, C1 with zero slope on both sides)
    tolerance = {"gamma_H_max (3.25)": 0.15}
    expected, found = _functions(perturbed, curves), _functions(fitted, curves)
    for name, value in expected.items():
        err = np.max(np.abs(found[name] / value - 1))
        assert err < tolerance.get(name, 0.03), (name, err)


def test_die_curves_alone_refit_only_b_dc(perturbed):
    truth = replace(THESIS_CONSTANTS, b={**THESIS_CONSTANTS.b, "DC": perturbed.b["DC"]})
    dc = [c for c in _curves(truth) if c.loading == "DC"]
    fitted = fit_radius(dc)
    np.testing.assert_allclose(fitted.b["DC"], perturbed.b["DC"], rtol=1e-9)
    for f in ("alpha", "beta", "delta"):
        assert getattr(fitted, f) == getattr(THESIS_CONSTANTS, f)
    assert fitted.b["HC"] == THESIS_CONSTANTS.b["HC"]
    assert fit_softening(dc) is THESIS_CONSTANTS  # q, r need simple-compression curves


def test_underdetermined_and_malformed_input_is_rejected():
    sc = [c for c in _curves(THESIS_CONSTANTS) if c.loading == "SC"][:2]
    with pytest.raises(ValueError, match="3 distinct lambda"):
        fit_radius(sc)
    g = np.linspace(0.1, 1.0, 5)
    with pytest.raises(ValueError, match="loading"):
        ContactCurve(1e5, 0.3, 100.0, R, "XX", g, g, g)
    with pytest.raises(ValueError, match="same length"):
        ContactCurve(1e5, 0.3, 100.0, R, "SC", g, g[:-1], g)
    with pytest.raises(ValueError, match="inside"):
        ContactCurve(1e5, 0.3, 100.0, R, "SC", g * 30, g, g)
