"""FE stage (issue 21): the calibrated model in an FE model of the specimen test.

The stage function :func:`specimen_study`, which ``compax fe-specimen`` (rule
``fe_specimen``) calls, and its parts: the test programme and settings from the config,
the bias table of the homogeneous assumption (homogeneous vs bonded-platen FE, per cycle),
the FE-corrected calibration, and the FE fields on the micro-CT tessellation grid.
"""

from pipeline.fe._bias import METRICS, bias_table
from pipeline.fe._calibration import calibration_tests, corrected_calibration
from pipeline.fe._grid import ct_grid
from pipeline.fe._settings import (
    cyclic_programme,
    fe_settings,
    specimen_size,
    tessellation_geometry,
)
from pipeline.fe._stage import specimen_study

__all__ = [
    "METRICS",
    "bias_table",
    "calibration_tests",
    "corrected_calibration",
    "ct_grid",
    "cyclic_programme",
    "fe_settings",
    "specimen_size",
    "specimen_study",
    "tessellation_geometry",
]
