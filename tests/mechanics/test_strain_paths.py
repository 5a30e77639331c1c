"""strain_path and cyclic_path: piecewise-linear paths through reversal levels."""

import numpy as np
import pytest

from mechanics import cyclic_path, strain_path


def test_strain_path_hits_levels_with_a_constant_increment():
    path = strain_path([0.16, 0.08, 0.16], step=1e-4)
    assert path[0] == 0.0 and path.size == 1600 + 800 + 800 + 1
    assert path[1600] == 0.16 and path[2400] == 0.08 and path[-1] == 0.16
    np.testing.assert_allclose(np.abs(np.diff(path)), 1e-4, rtol=1e-9)


def test_strain_path_shortens_the_step_to_hit_a_level():
    path = strain_path([0.00025], step=1e-4)
    np.testing.assert_allclose(path, [0.0, 0.25e-3 / 3, 0.5e-3 / 3, 0.25e-3])


def test_strain_path_into_tension_and_repeated_levels():
    path = strain_path([0.002, 0.002, -0.001], step=1e-3)
    np.testing.assert_allclose(path, [0.0, 0.001, 0.002, 0.001, 0.0, -0.001], atol=1e-18)
    np.testing.assert_array_equal(strain_path([]), [0.0])


@pytest.mark.parametrize(
    ("levels", "step", "message"),
    [
        ([0.1], 0.0, "step"),
        ([0.1], np.nan, "step"),
        ([1.0], 1e-4, "levels"),
        ([np.inf], 1e-4, "levels"),
    ],
)
def test_strain_path_rejects_bad_input(levels, step, message):
    with pytest.raises(ValueError, match=message):
        strain_path(levels, step)


def test_cyclic_path_follows_the_compax_cycle_convention():
    # Cycle i runs from the start of loading path i to the end of unloading path i:
    # 0 -> max -> min, then (n - 1) x (min -> max -> min).
    path = cyclic_path(0.16, 0.08, 20, step=1e-4)
    assert path.size - 1 == 1600 + 800 + 19 * 1600
    turning = np.flatnonzero(np.diff(np.sign(np.diff(path))) != 0) + 1
    peaks, valleys = turning[0::2], np.r_[turning[1::2], path.size - 1]
    assert peaks.size == valleys.size == 20
    np.testing.assert_allclose(path[peaks], 0.16)
    np.testing.assert_allclose(path[valleys], 0.08)
    np.testing.assert_array_equal(
        cyclic_path(0.09, 0.05, 2), strain_path([0.09, 0.05, 0.09, 0.05])
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [((0.05, 0.09, 3), "strain_min < strain_max"), ((1.0, 0.5, 3), "strain_min < strain_max"),
     ((0.09, 0.05, 0), "n_cycles"), ((0.09, 0.05, 2.5), "n_cycles")],
)  # fmt: skip
def test_cyclic_path_rejects_bad_input(args, message):
    with pytest.raises(ValueError, match=message):
        cyclic_path(*args)
