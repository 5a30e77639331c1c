"""The packing bench's scaling figures: cost of a load step, same steps, exponent."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_packing  # noqa: E402


def test_a_load_step_costs_its_sub_steps_and_cut_backs():
    # heights 10 (initial), 9, 8, 7; step 2 is cut back once (a failed sub-step to 8), then
    # reached in two halves (8.5, 8); the unloading repeats height 9 after the loading
    step_heights = np.array([10.0, 9.0, 8.0, 7.0, 9.0])
    heights = np.array([10.0, 9.0, 8.0, 8.5, 8.0, 7.0, 8.0, 9.0])
    converged = np.array([True, True, False, True, True, True, True, True])
    times = np.array([1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0])
    cost = bench_packing.load_step_costs(times, heights, converged, step_heights)
    np.testing.assert_array_equal(cost, [1.0, 2.0, 28.0, 32.0, 192.0])


def test_steps_not_reached_are_nan():
    # stopped during step 2: its converged first half is not a step
    cost = bench_packing.load_step_costs(
        np.array([1.0, 2.0, 4.0]),
        np.array([10.0, 9.0, 8.5]),
        np.array([True, True, True]),
        np.array([10.0, 9.0, 8.0, 7.0]),
    )
    np.testing.assert_array_equal(cost, [1.0, 2.0, np.nan, np.nan])


def test_same_steps_are_those_every_size_completed():
    nan = np.nan
    costs = {
        1000: np.array([0.1, 1.0, 2.0, 3.0, 4.0]),
        10000: np.array([1.0, 10.0, 20.0, 30.0, 40.0]),
        100000: np.array([10.0, 100.0, 200.0, nan, nan]),
        300000: np.array([100.0, nan, nan, nan, nan]),  # no load step: takes no part
    }
    k, means = bench_packing.same_steps(costs)
    assert k == 2
    assert means == {1000: 1.5, 10000: 15.0, 100000: 150.0}


def test_no_size_with_a_load_step_gives_no_comparison():
    assert bench_packing.same_steps({1000: np.array([1.0, np.nan])}) == (0, {})


def test_the_exponent_of_a_power_law_comes_back():
    means = {n: 3e-4 * n ** (4.0 / 3.0) for n in (1000, 10000, 30000)}
    assert bench_packing.scaling_exponent(means) == pytest.approx(4.0 / 3.0, rel=1e-12)
    # sizes without a finite cost are left out; one size gives no exponent
    means[100000] = np.nan
    assert bench_packing.scaling_exponent(means) == pytest.approx(4.0 / 3.0, rel=1e-12)
    assert np.isnan(bench_packing.scaling_exponent({1000: 1.0, 10000: np.nan}))
