"""Sensitivity study (Ch. 5.5): one-at-a-time perturbations and Sobol indices."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mechanics import cyclic_path, presets, simulate_uniaxial
from mechanics.sensitivity import (
    OUTPUTS,
    one_at_a_time,
    perturbable,
    response_outputs,
    sobol_indices,
)

LEVELS = dict(strain_max=0.16, strain_min=0.08, n_cycles=4)


@pytest.fixture(scope="module")
def oat():
    return one_at_a_time(presets.load("85-15"), relative_change=0.25, step=1e-3, **LEVELS)


def test_perturbable_names_follow_ch_5_5():
    names = perturbable(presets.load("85-15"))
    assert names == [
        "mu_i_1", "mu_i_2", "mu_i_3", "gamma_1", "gamma_2", "gamma_3",
        "c", "s", "beta_c", "beta_s", "m", "p",
    ]  # fmt: skip
    assert "gamma_3" not in perturbable(presets.load("85-00"))  # N = 2


def test_reference_curves_are_the_model(oat):
    curves, peaks = oat
    params = presets.load("85-15")
    path = cyclic_path(0.16, 0.08, 4, 1e-3)
    stress = simulate_uniaxial(params, path)
    reference = peaks[(peaks["parameter"] == "c") & (peaks["factor"] == 1.0)]
    expected = stress[np.isclose(path, 0.16, rtol=0, atol=1e-12)]
    np.testing.assert_allclose(reference["peak_stress_MPa"], expected, rtol=1e-12)
    stable = curves[(curves["parameter"] == "gamma_1") & (curves["factor"] == 1.0)
                    & (curves["response"] == "stable_cycle")]  # fmt: skip
    assert stable["strain_1"].max() == pytest.approx(0.16)
    assert stable["strain_1"].iloc[0] == pytest.approx(0.08)


@pytest.mark.parametrize("name", ["s", "beta_s"])
def test_s_and_beta_s_leave_the_first_peak_unchanged(oat, name):
    # z_ref = 0 during the first loading, so f_inf = c whatever s and beta_s (Eq. 5.27)
    _, peaks = oat
    rows = peaks[(peaks["parameter"] == name) & (peaks["cycle"] == 1)]
    np.testing.assert_allclose(
        rows["peak_stress_MPa"], rows["peak_stress_MPa"].iloc[1], rtol=1e-12
    )
    last = peaks[(peaks["parameter"] == name) & (peaks["cycle"] == 4)]["peak_stress_MPa"]
    assert np.ptp(last.to_numpy()) > 0.0  # ... but the later peaks


def test_c_scales_every_peak_in_the_same_direction(oat):
    _, peaks = oat
    table = peaks[peaks["parameter"] == "c"].pivot(index="cycle", columns="factor",
                                                   values="peak_stress_MPa")  # fmt: skip
    assert (table[0.75] < table[1.0]).all() and (table[1.0] < table[1.25]).all()


def test_cumulative_energy_matches_the_cycle_reduction():
    from pipeline.cyclic import reduce_cycles

    params = presets.load("85-15")
    outputs = response_outputs(params, step=1e-3, **LEVELS)
    path = cyclic_path(0.16, 0.08, 4, 1e-3)
    cycles = reduce_cycles(path, simulate_uniaxial(params, path), 0.16, 0.08)
    assert outputs["cumulative_energy_MJ_m3"] == pytest.approx(
        cycles["cumulative_energy_MJ_m3"].iloc[-1], rel=1e-6
    )
    assert outputs["first_peak_MPa"] == pytest.approx(cycles["peak_stress_MPa"].iloc[0])
    assert 0.0 < outputs["residual_strain_1"] < 0.16


def test_sobol_indices_of_inert_parameters_vanish():
    params = presets.load("85-15")
    table = sobol_indices(params, n_samples=8, seed=1, names=["c", "s", "beta_s"], **LEVELS)
    assert set(table["output"]) == set(OUTPUTS)
    first = table[table["output"] == "first_peak_MPa"].set_index("parameter")
    assert abs(first.loc["s", "ST"]) < 1e-12 and abs(first.loc["beta_s", "ST"]) < 1e-12
    assert first.loc["c", "ST"] > 0.5


def test_sobol_indices_are_reproducible_with_seed_zero():
    """The bootstrap confidence intervals too: SALib leaves them unseeded for seed 0."""
    params = presets.load("85-15")
    tables = [
        sobol_indices(params, n_samples=4, seed=0, names=["c", "beta_c"], **LEVELS)
        for _ in range(2)
    ]
    pd.testing.assert_frame_equal(tables[0], tables[1])


def test_bad_options_are_rejected():
    params = presets.load("85-15")
    with pytest.raises(ValueError, match="power of 2"):
        sobol_indices(params, n_samples=10, **LEVELS)
    with pytest.raises(ValueError, match="relative_change"):
        one_at_a_time(params, relative_change=1.5, **LEVELS)
    with pytest.raises(ValueError, match="unknown parameter"):
        one_at_a_time(params, names=["zeta"], **LEVELS)
