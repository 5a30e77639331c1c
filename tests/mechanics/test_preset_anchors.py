"""Qualitative anchors: the Table 6.1 presets against the behaviour the thesis reports.

Model strains; the thesis's experimental strains also contain the machine/specimen
mismatch offset (Table 6.1 gives none), so levels are the nominal test levels and the
tolerances are those of reading the thesis's figures (apparent stiffness +/- 1.5 MPa).
All with the compax convention S-tilde_j(0) = 0.
"""

import numpy as np
import pytest

from mechanics import (
    cyclic_path,
    presets,
    simulate_uniaxial,
    simulate_uniaxial_history,
    strain_path,
)

MONOTONIC = strain_path([0.30])


def peak_and_valley_stress(strain, stress):
    turning = np.flatnonzero(np.diff(np.sign(np.diff(strain))) != 0) + 1
    return stress[turning[0::2]], stress[np.r_[turning[1::2], strain.size - 1]]


def test_85_30_hardens_without_an_ultimate_stress_below_30_percent():
    stress = simulate_uniaxial(presets.load("85-30"), MONOTONIC)
    assert np.all(np.diff(stress) > 0)  # Ch. 4.3, Fig. 6.1f


def test_85_00_reaches_its_ultimate_stress_near_10_to_13_percent():
    stress = simulate_uniaxial(presets.load("85-00"), MONOTONIC)
    peak = np.argmax(stress)
    assert 0.10 <= MONOTONIC[peak] <= 0.13  # Table 4.6: 10.14 and 12.00 %
    assert stress[-1] < 0.5 * stress[peak]  # then loses its strength rapidly


def test_85_15_shows_an_ultimate_stress_before_30_percent():
    stress = simulate_uniaxial(presets.load("85-15"), MONOTONIC)
    peak = np.argmax(stress)
    assert 0.10 < MONOTONIC[peak] < 0.25  # Fig. 6.3c
    assert stress[-1] < 0.9 * stress[peak]


def test_scale_function_saturation_on_monotonic_loading_as_in_fig_6_3():
    saturated = {}
    for name in ("85-00", "85-15", "85-30"):
        params = presets.load(name)
        h = simulate_uniaxial_history(params, MONOTONIC)
        at_c = np.flatnonzero(h.f >= 0.99 * params.c)
        saturated[name] = (
            MONOTONIC[at_c[0]] if at_c.size else None,
            MONOTONIC[np.argmax(h.stress)],
        )
    # 85-15: f reaches c long before the ultimate stress; 85-00: near the end of loading,
    # after the ultimate stress; 85-30: not within 30 %.
    assert saturated["85-15"][0] < 0.5 * saturated["85-15"][1]
    assert saturated["85-00"][0] > saturated["85-00"][1]
    assert saturated["85-30"][0] is None


@pytest.mark.parametrize(
    ("name", "levels", "reported"),
    [("85-00", (0.09, 0.05), (5.0, 7.0)), ("85-15", (0.16, 0.08), (6.0, 11.0)),
     ("85-30", (0.09, 0.06), (4.0, 11.0))],
)  # fmt: skip
def test_apparent_stiffness_of_20_cycles_in_the_reported_range(name, levels, reported):
    strain_max, strain_min = levels
    strain = cyclic_path(strain_max, strain_min, 20)
    peak, valley = peak_and_valley_stress(strain, simulate_uniaxial(presets.load(name), strain))
    stiffness = (peak - valley) / (strain_max - strain_min)  # E_i (Ch. 4.4, DESIGN.md)
    assert stiffness.size == 20
    assert reported[0] - 1.5 <= stiffness.min() and stiffness.max() <= reported[1] + 1.5
    assert np.all(np.diff(stiffness) < 0)  # softening towards a stable cycle
    assert np.all(valley > 0)  # the specimen stays in compression (Ch. 4.3)


@pytest.mark.parametrize(
    ("name", "strain_max", "reported"), [("85-00", 0.09, 0.01), ("85-15", 0.16, 0.02)]
)
def test_residual_strain_after_unloading(name, strain_max, reported):
    strain = strain_path([strain_max, 0.0])
    stress = simulate_uniaxial(presets.load(name), strain)
    unloading = np.arange(strain.size) >= round(strain_max / 1e-4)
    first = np.flatnonzero(unloading & (stress <= 0.0))[0]
    # Stress returns to zero at the residual strain (Ch. 4.3: about 1 % and 2 %).
    residual = np.interp(0.0, stress[[first, first - 1]], strain[[first, first - 1]])
    assert residual == pytest.approx(reported, abs=0.005)
