r"""Calibration of the endochronic-damage model (thesis Ch. 5.4.2–5.4.4, Ch. 6.2).

Constrained least squares of Eq. 5.41 over one or several uniaxial tests, with the
constraints built into the parametrisation (:class:`ParameterSpace`, :class:`CalibrationBounds`),
a multi-start trust-region (or differential evolution) global search on lmfit
(:class:`SearchStrategy`), the refinement of its best optima (:class:`Refinement`), and the
standard errors, correlations and per-test metrics that say how far to trust each number.
"""

from mechanics.calibration._calibrate import IdentifiabilityWarning, calibrate
from mechanics.calibration._data import CalibrationTest, decimate
from mechanics.calibration._objective import Objective, model_strain
from mechanics.calibration._ogden import fit_ogden, ogden_test
from mechanics.calibration._options import Refinement, SearchStrategy
from mechanics.calibration._result import CalibrationResult
from mechanics.calibration._space import CalibrationBounds, ParameterSpace
from mechanics.calibration._synthetic import synthetic_tests

__all__ = [
    "CalibrationBounds",
    "CalibrationResult",
    "CalibrationTest",
    "IdentifiabilityWarning",
    "Objective",
    "ParameterSpace",
    "Refinement",
    "SearchStrategy",
    "calibrate",
    "decimate",
    "fit_ogden",
    "model_strain",
    "ogden_test",
    "synthetic_tests",
]
