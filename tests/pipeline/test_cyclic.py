"""Reversal detection and per-cycle metrics of cyclic tests (thesis Ch. 4.4, Fig. 4.11)."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline import InputError
from pipeline.cyclic import (
    CYCLE_COLUMNS,
    METRICS,
    compare_states,
    reduce_cycles,
    stabilization_cycle,
    turning_points,
)

EPS_MIN, EPS_MAX = 0.05, 0.09  # 85-00 levels (Ch. 4.4)


def polyline(vertices, samples, holds=None):
    """Sample the straight segments between ``vertices`` (ε, σ) in time order.

    ``samples[j]`` samples on segment j (its end vertex included), ``holds[j]`` extra
    samples repeating vertex j + 1 (a hold at constant strain and stress).
    Returns strain, stress and the index of every vertex (first sample of its hold).
    """
    vertices = np.asarray(vertices, dtype=float)
    strain, stress, at = [vertices[0, 0]], [vertices[0, 1]], [0]
    for j, (a, b) in enumerate(zip(vertices[:-1], vertices[1:], strict=True)):
        t = np.linspace(0.0, 1.0, samples[j] + 1)[1:]
        strain.extend(a[0] + t * (b[0] - a[0]))
        stress.extend(a[1] + t * (b[1] - a[1]))
        strain[-1], stress[-1] = b  # vertices exact
        at.append(len(strain) - 1)
        if holds is not None and holds[j]:
            strain.extend([b[0]] * holds[j])
            stress.extend([b[1]] * holds[j])
    return np.array(strain), np.array(stress), np.array(at)


def triangle_loops(peaks, valleys, eps_min=EPS_MIN, eps_max=EPS_MAX, n=40):
    """0 → (ε_max, p_1) → (ε_min, v_1) → (ε_max, p_2) → ... straight paths."""
    vertices = [(0.0, 0.0)]
    for p, v in zip(peaks, valleys, strict=True):
        vertices += [(eps_max, p), (eps_min, v)]
    return polyline(vertices, [n] * (len(vertices) - 1))


def parallelogram_vertices(peaks, valley, d, a, eps_min=EPS_MIN, eps_max=EPS_MAX):
    """Loops whose loading rises steeply by ``a`` over ``d`` then follows a shallow side,
    and whose unloading drops by ``a`` over ``d`` then follows the parallel side."""
    vertices = [(0.0, 0.0), (eps_min, valley)]
    for p in peaks:
        vertices += [
            (eps_min + d, valley + a),
            (eps_max, p),
            (eps_max - d, p - a),
            (eps_min, valley),
        ]
    return vertices


def parallelogram_area(p, valley, d, a, eps_min=EPS_MIN, eps_max=EPS_MAX):
    # |u x w| with sides u = (d, a) and w = (Δε - d, p - a - v)
    return abs(d * (p - a - valley) - a * (eps_max - eps_min - d))


PEAKS = np.array([1.8, 1.5, 1.35, 1.3])
D, A, VALLEY = 0.01, 0.6, 0.25


# --- turning points ------------------------------------------------------------------


def test_turning_points_of_a_triangle_wave_are_its_vertices():
    strain, _, at = triangle_loops(PEAKS, [0.2] * 4)
    np.testing.assert_array_equal(turning_points(strain), at[1:-1])


def test_turning_points_at_a_hold_are_the_first_sample_of_the_hold():
    vertices = [(0.0, 0.0), (EPS_MAX, 1.0), (EPS_MIN, 0.2), (EPS_MAX, 0.9), (EPS_MIN, 0.2)]
    strain, _, at = polyline(vertices, [90, 40, 40, 40], holds=[25, 2, 25, 0])
    np.testing.assert_array_equal(turning_points(strain), at[1:-1])


def test_turning_points_ignore_wiggles_below_the_threshold():
    # a dip of 0.002 on the way up is no reversal with a threshold of 0.005
    vertices = [(0.0, 0), (0.06, 0), (0.058, 0), (EPS_MAX, 0), (EPS_MIN, 0), (EPS_MAX, 0)]
    strain, _, at = polyline(vertices, [60, 20, 40, 40, 40])
    np.testing.assert_array_equal(turning_points(strain, threshold=0.005), [at[3], at[4]])
    np.testing.assert_array_equal(turning_points(strain, threshold=0.001), at[1:-1])


def test_turning_points_with_noise_and_holds():
    rng = np.random.default_rng(7)
    vertices = [(0.0, 0.0)] + [(EPS_MAX, 0.0), (EPS_MIN, 0.0)] * 5
    strain, _, at = polyline(vertices, [900] + [400] * 9, holds=[20] * 10)
    noisy = strain + rng.normal(0.0, 2e-5, strain.size)  # 0.5 µm LVDT noise on 26 mm
    found = turning_points(noisy)
    assert found.size == at.size - 2
    # within a couple of samples (1e-4 strain each) of the first sample of each hold
    assert np.max(np.abs(found - at[1:-1])) <= 2


def test_turning_points_with_noise_at_sharp_reversals_are_the_vertices():
    # noise (2e-5) well below the step (1e-4): the extreme itself, never a sample early
    rng = np.random.default_rng(8)
    vertices = [(0.0, 0.0)] + [(EPS_MAX, 0.0), (EPS_MIN, 0.0)] * 10
    strain, _, at = polyline(vertices, [900] + [400] * 19)
    noisy = strain + rng.normal(0.0, 2e-5, strain.size)
    np.testing.assert_array_equal(turning_points(noisy), at[1:-1])


def test_turning_points_of_a_monotonic_record_are_empty():
    assert turning_points(np.linspace(0.0, 0.3, 500)).size == 0
    assert turning_points(np.zeros(10)).size == 0


# --- reduce_cycles on analytic loops -----------------------------------------------


def test_parallelogram_loops_exact_metrics():
    vertices = parallelogram_vertices(PEAKS, VALLEY, D, A)
    strain, stress, at = polyline(vertices, [50] + [10, 300, 10, 300] * 4)
    cycles = reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)
    assert list(cycles.columns) == list(CYCLE_COLUMNS)
    np.testing.assert_array_equal(cycles["cycle"], [1, 2, 3, 4])
    np.testing.assert_allclose(cycles["peak_stress_MPa"], PEAKS, rtol=0, atol=1e-14)
    np.testing.assert_allclose(cycles["valley_stress_MPa"], VALLEY, rtol=0, atol=1e-14)
    np.testing.assert_allclose(
        cycles["apparent_stiffness_MPa"], (PEAKS - VALLEY) / (EPS_MAX - EPS_MIN), rtol=1e-13
    )
    # first cycle: area under the initial segment 0 -> (ε_min, v) plus the loop
    areas = np.array([parallelogram_area(p, VALLEY, D, A) for p in PEAKS])
    expected = areas + np.array([VALLEY * EPS_MIN / 2.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(cycles["dissipated_energy_MJ_m3"], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cycles["cumulative_energy_MJ_m3"], np.cumsum(expected), atol=1e-12)
    # indices: cycle i peaks at vertex 3 + 4(i-1) and ends at vertex 5 + 4(i-1)
    np.testing.assert_array_equal(cycles["peak_index"], at[3::4])
    np.testing.assert_array_equal(cycles["valley_index"], at[5::4])
    np.testing.assert_array_equal(cycles["start_index"], np.r_[0, at[5::4][:-1]])


def test_triangle_loops_closed_form():
    peaks = np.array([1.2, 1.0, 0.9])
    valleys = np.array([0.30, 0.22, 0.20])
    strain, stress, _ = triangle_loops(peaks, valleys)
    cycles = reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)
    span = EPS_MAX - EPS_MIN
    w1 = peaks[0] * EPS_MAX / 2.0 - (peaks[0] + valleys[0]) * span / 2.0
    rest = (valleys[:-1] - valleys[1:]) * span / 2.0  # (v_{i-1} - v_i) Δε / 2
    np.testing.assert_allclose(
        cycles["dissipated_energy_MJ_m3"], np.r_[w1, rest], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(cycles["valley_stress_MPa"], valleys, atol=1e-14)
    np.testing.assert_allclose(cycles["peak_strain_1"], EPS_MAX, atol=1e-15)
    np.testing.assert_allclose(cycles["valley_strain_1"], EPS_MIN, atol=1e-15)


def test_holds_with_relaxation_peak_is_stress_at_the_start_of_the_hold():
    # during a hold at ε_max the stress relaxes by 0.1 MPa, at ε_min it recovers by 0.05
    vertices = [(0.0, 0.0), (EPS_MAX, 1.0), (EPS_MAX, 0.9), (EPS_MIN, 0.2), (EPS_MIN, 0.25)]
    vertices += [(EPS_MAX, 0.95), (EPS_MAX, 0.85), (EPS_MIN, 0.2), (EPS_MIN, 0.25)]
    strain, stress, at = polyline(vertices, [90, 30, 40, 20, 40, 30, 40, 20])
    cycles = reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)
    np.testing.assert_allclose(cycles["peak_stress_MPa"], [1.0, 0.95], atol=1e-14)
    np.testing.assert_allclose(cycles["valley_stress_MPa"], [0.2, 0.2], atol=1e-14)
    np.testing.assert_array_equal(cycles["peak_index"], [at[1], at[5]])
    np.testing.assert_array_equal(cycles["valley_index"], [at[3], at[7]])
    # holds add no area: W_1 = 1.0 ε_max/2 - (0.9 + 0.2)Δε/2,
    # W_2 = (0.25 + 0.95)Δε/2 - (0.85 + 0.2)Δε/2
    span = EPS_MAX - EPS_MIN
    expected = [EPS_MAX / 2 - 1.1 * span / 2, (1.2 - 1.05) * span / 2]
    np.testing.assert_allclose(cycles["dissipated_energy_MJ_m3"], expected, atol=1e-12)


def test_noise_and_holds_metrics_close_to_the_exact_ones():
    rng = np.random.default_rng(2020)
    vertices = parallelogram_vertices(PEAKS, VALLEY, D, A)
    segments = [500] + [100, 300, 100, 300] * 4  # 1e-4 strain per sample
    holds = [0] + [0, 30, 0, 30] * 4
    strain, stress, _ = polyline(vertices, segments, holds=holds)
    strain = strain + rng.normal(0.0, 2e-5, strain.size)
    stress = stress + rng.normal(0.0, 1e-3, stress.size)  # 0.5 N on a 25.6 mm specimen
    cycles = reduce_cycles(strain, stress, EPS_MAX, EPS_MIN, n_cycles=4)
    np.testing.assert_allclose(cycles["peak_stress_MPa"], PEAKS, atol=0.01)
    np.testing.assert_allclose(cycles["valley_stress_MPa"], VALLEY, atol=0.01)
    areas = np.array([parallelogram_area(p, VALLEY, D, A) for p in PEAKS])
    expected = areas + np.array([VALLEY * EPS_MIN / 2.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(cycles["dissipated_energy_MJ_m3"], expected, rtol=0.02)


def test_incomplete_final_cycles_are_dropped():
    vertices = [(0.0, 0.0)] + [(EPS_MAX, 1.0), (EPS_MIN, 0.2)] * 3
    # a final partial loading ...
    strain, stress, _ = polyline(vertices + [(0.08, 0.8)], [90] + [40] * 6 + [30])
    assert len(reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)) == 3
    # ... or a final unloading that stops short of the minimum level
    strain, stress, _ = polyline(vertices + [(EPS_MAX, 1.0), (0.07, 0.5)], [90] + [40] * 8)
    assert len(reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)) == 3
    # a record ending exactly at the minimum level closes its last cycle
    strain, stress, _ = polyline(vertices, [90] + [40] * 5)
    assert len(reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)) == 3


# --- errors --------------------------------------------------------------------------


def test_errors_name_the_field():
    strain, stress, _ = triangle_loops([1.0, 0.9], [0.2, 0.2])
    with pytest.raises(InputError, match="n_cycles = 3"):
        reduce_cycles(strain, stress, EPS_MAX, EPS_MIN, n_cycles=3)
    with pytest.raises(InputError, match="strain_max > strain_min"):
        reduce_cycles(strain, stress, EPS_MIN, EPS_MAX)
    with pytest.raises(InputError, match="percent"):
        reduce_cycles(100 * strain, stress, EPS_MAX, EPS_MIN)
    with pytest.raises(InputError, match="same number of samples"):
        reduce_cycles(strain, stress[:-1], EPS_MAX, EPS_MIN)
    bad = stress.copy()
    bad[7] = np.nan
    with pytest.raises(InputError, match="stress_MPa.*sample 7"):
        reduce_cycles(strain, bad, EPS_MAX, EPS_MIN)
    with pytest.raises(InputError, match="loading path"):
        reduce_cycles(strain[50:], stress[50:], EPS_MAX, EPS_MIN)
    with pytest.raises(InputError, match="complete cycle"):
        reduce_cycles(np.linspace(0, 0.09, 100), np.linspace(0, 1, 100), EPS_MAX, EPS_MIN)
    with pytest.raises(InputError, match="hold_tol"):
        turning_points(strain, threshold=0.001, hold_tol=0.002)


# --- property tests ------------------------------------------------------------------


@st.composite
def loop_records(draw, elastic=False):
    eps_min = draw(st.floats(0.02, 0.08))
    span = draw(st.floats(0.03, 0.1))
    eps_max = eps_min + span
    n = draw(st.integers(1, 5))
    per_segment = draw(st.integers(3, 30))
    if elastic:
        a, b = draw(st.floats(1.0, 50.0)), draw(st.floats(0.0, 500.0))
        levels = [0.0, eps_min] + [eps_max, eps_min] * n
        strain, _, _ = polyline([(x, 0.0) for x in levels], [per_segment] * (len(levels) - 1))
        return strain, a * strain + b * strain**3, eps_max, eps_min, n, (a, b)
    stresses = st.floats(0.0, 5.0)
    vertices = [(0.0, 0.0)]
    for _ in range(n):
        vertices += [(eps_max, draw(stresses)), (eps_min, draw(stresses))]
    tail = draw(st.sampled_from(["none", "reload", "unload"]))
    fraction = draw(st.floats(0.5, 0.9))
    if tail == "reload":
        vertices.append((eps_min + fraction * span, draw(stresses)))
    elif tail == "unload":
        vertices += [(eps_max, draw(stresses)), (eps_min + fraction * span, draw(stresses))]
    strain, stress, _ = polyline(vertices, [per_segment] * (len(vertices) - 1))
    return strain, stress, eps_max, eps_min, n, None


@settings(max_examples=60, deadline=None)
@given(loop_records(), st.floats(1e-3, 1e3))
def test_reduce_cycles_properties(record, scale):
    strain, stress, eps_max, eps_min, n, _ = record
    cycles = reduce_cycles(strain, stress, eps_max, eps_min)
    # one row per complete loop, whatever the tail
    assert len(cycles) == n
    np.testing.assert_array_equal(cycles["cycle"], np.arange(1, n + 1))
    # cumulative energy is the running sum of the dissipated energy
    np.testing.assert_allclose(
        cycles["cumulative_energy_MJ_m3"], np.cumsum(cycles["dissipated_energy_MJ_m3"])
    )
    # apparent stiffness is the peak-valley slope over the nominal levels
    np.testing.assert_allclose(
        cycles["apparent_stiffness_MPa"],
        (cycles["peak_stress_MPa"] - cycles["valley_stress_MPa"]) / (eps_max - eps_min),
    )
    # scaling the stress scales every stress-like metric and keeps the reversals
    scaled = reduce_cycles(strain, scale * stress, eps_max, eps_min)
    # (absolute tolerance: energies are differences of areas of size max|σ| ε_max)
    atol = 1e-12 * scale * (1.0 + np.abs(stress).max()) / (eps_max - eps_min)
    for column in METRICS:
        np.testing.assert_allclose(scaled[column], scale * cycles[column], rtol=1e-12, atol=atol)
    for column in ("peak_index", "valley_index", "start_index"):
        np.testing.assert_array_equal(scaled[column], cycles[column])


@settings(max_examples=40, deadline=None)
@given(loop_records(elastic=True))
def test_purely_elastic_loops_dissipate_nothing(record):
    strain, stress, eps_max, eps_min, n, (a, b) = record
    cycles = reduce_cycles(strain, stress, eps_max, eps_min)
    assert len(cycles) == n
    energy = cycles["dissipated_energy_MJ_m3"].to_numpy()
    scale = a * eps_max**2 + b * eps_max**4
    np.testing.assert_allclose(energy[1:], 0.0, atol=1e-12 * scale)
    # cycle 1 keeps the area under its first stretch 0 -> ε_min (trapezoid error bound)
    exact = a * eps_min**2 / 2 + b * eps_min**4 / 4
    h = strain[1] - strain[0]
    assert abs(energy[0] - exact) <= eps_min * h**2 * 6 * b * eps_min / 12 + 1e-12 * scale


# --- stabilization and virgin-vs-aged ------------------------------------------------


@pytest.mark.parametrize(("amplitude", "ratio", "tol"), [(0.5, 0.7, 0.01), (0.3, 0.8, 0.005)])
def test_stabilization_of_a_decaying_peak_sequence(amplitude, ratio, tol):
    # p_i = p_inf + A r^(i-1): the change |p_i - p_(i-1)| = A r^(i-2) (1 - r) falls
    # below tol p_(i-1) once r^m < tol p_inf / (A (1 - r - tol)), m = i - 2
    p_inf = 1.0
    peaks = p_inf + amplitude * ratio ** np.arange(30)
    m = int(np.floor(np.log(tol * p_inf / (amplitude * (1 - ratio - tol))) / np.log(ratio))) + 1
    assert stabilization_cycle(peaks, tolerance=tol) == m + 2
    # the definition: the change at the stabilization cycle is below tol, not before
    i = m + 2
    assert abs(peaks[i - 1] - peaks[i - 2]) < tol * peaks[i - 2]
    assert abs(peaks[i - 2] - peaks[i - 3]) >= tol * peaks[i - 3]


def test_stabilization_none_and_errors():
    assert stabilization_cycle(1.05 ** np.arange(20)) is None
    assert stabilization_cycle([1.0]) is None
    with pytest.raises(InputError, match="stabilization_tolerance"):
        stabilization_cycle([1.0, 1.0], tolerance=0.0)


def test_compare_states_percent_change_and_mean():
    strain, stress, _ = triangle_loops([1.2, 1.0, 0.9], [0.3, 0.22, 0.2])
    virgin = reduce_cycles(strain, stress, EPS_MAX, EPS_MIN)
    aged = virgin.copy()
    factors = {m: f for m, f in zip(METRICS, [1.45, 1.66, 1.41, 2.0, 0.42], strict=True)}
    for metric, factor in factors.items():
        aged[metric] = factor * virgin[metric]
    aged = aged.iloc[::-1]  # order does not matter
    result = compare_states(virgin, aged)
    assert list(result.columns) == ["cycle"] + [f"{m}_change_pct" for m in METRICS]
    assert list(result["cycle"]) == [1, 2, 3, "mean"]
    for metric, factor in factors.items():
        np.testing.assert_allclose(result[f"{metric}_change_pct"], 100 * (factor - 1))


def test_compare_states_common_cycles_zero_virgin_and_errors():
    virgin = pd.DataFrame({"cycle": [1, 2, 3], **{m: [1.0, 0.0, 2.0] for m in METRICS}})
    aged = pd.DataFrame({"cycle": [1, 2], **{m: [1.5, 1.0] for m in METRICS}})
    result = compare_states(virgin, aged)
    assert list(result["cycle"]) == [1, 2, "mean"]
    change = result["peak_stress_MPa_change_pct"].to_numpy()
    assert change[0] == pytest.approx(50.0)
    assert np.isnan(change[1])
    assert change[2] == pytest.approx(50.0)  # the undefined change is left out of the mean
    with pytest.raises(InputError, match="aged cycles: missing columns"):
        compare_states(virgin, aged.drop(columns="valley_stress_MPa"))
    with pytest.raises(InputError, match="common cycle"):
        compare_states(virgin, aged.assign(cycle=[7, 8]))
