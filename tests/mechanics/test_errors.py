"""One exception type for bad input to mechanics: MechanicsError, a ValueError."""

from __future__ import annotations

import numpy as np
import pytest

import mechanics
from mechanics import MechanicsError, presets
from mechanics.calibration import CalibrationTest, ParameterSpace, SearchStrategy, decimate
from mechanics.material import EndochronicDamage, MaterialError


def test_mechanics_error_is_a_value_error_and_exported():
    assert issubclass(MechanicsError, ValueError)
    assert "MechanicsError" in mechanics.__all__
    assert issubclass(MaterialError, MechanicsError)
    assert issubclass(presets.UnknownPresetError, MechanicsError)
    assert issubclass(presets.UnknownPresetError, KeyError)


def test_fe_errors_derive_from_mechanics_error():
    fe = pytest.importorskip("mechanics.fe")
    assert issubclass(fe.SpecimenError, MechanicsError)
    assert issubclass(fe.IncrementError, MechanicsError)


@pytest.mark.parametrize(
    "bad_call",
    [
        lambda: mechanics.simulate_uniaxial(presets.load("85-15"), np.array([0.0, 1.5])),
        lambda: mechanics.strain_path([0.1], step=-1.0),
        lambda: mechanics.calibrate([]),
        lambda: CalibrationTest([0.0, 0.1], [0.0]),
        lambda: ParameterSpace(M=0),
        lambda: SearchStrategy(n_starts=0),
        lambda: decimate([0.0, 0.1, 0.2], -1.0),
        lambda: presets.load("no-such-preset"),
        lambda: EndochronicDamage(presets.load("85-15")).initial_state(-1),
        lambda: mechanics.EndochronicParameters.from_json("[]"),
    ],
    ids=[
        "simulate_uniaxial", "strain_path", "calibrate", "CalibrationTest", "ParameterSpace",
        "SearchStrategy", "decimate", "presets.load", "material", "parameters",
    ],
)  # fmt: skip
def test_bad_input_raises_mechanics_error(bad_call):
    with pytest.raises(MechanicsError):
        bad_call()
