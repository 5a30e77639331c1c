"""Calibration stage (thesis Ch. 5.4-5.5, 6.2): the workflow glue around
:mod:`mechanics.calibration` and :mod:`mechanics.sensitivity`.

The settings of the ``calibration:`` config block, the virgin tests of a formulation and
their reduced curves, and the stage functions that ``compax calibrate``,
``compax validate-calibration`` and ``compax sensitivity`` call. The FE stage
(:mod:`pipeline.fe`) reads its tests and calibrations through the same functions.
"""

from pipeline.calibration._stage import (
    POINTS_PER_PARAMETER,
    UNLOADING_KINDS,
    calibrate_formulation,
    check_determined,
    formulation_tests,
    load_result,
    read_curve,
    sensitivity_study,
    settings,
    validate_calibration,
)

__all__ = [
    "POINTS_PER_PARAMETER",
    "UNLOADING_KINDS",
    "calibrate_formulation",
    "check_determined",
    "formulation_tests",
    "load_result",
    "read_curve",
    "sensitivity_study",
    "settings",
    "validate_calibration",
]
