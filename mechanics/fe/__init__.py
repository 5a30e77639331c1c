"""Finite-element model of the specimen test with FElupe (issue 21).

An axisymmetric model of a cylindrical specimen between rigid platens (frictionless or
bonded), with a mixed u–p–J formulation for the nearly incompressible endochronic-damage
material of :mod:`mechanics.material`, driven by a nominal strain path. It returns the
nominal curve and the fields at the turning points of the path, writes them to netCDF
and VTU, and averages them over the micro-CT tessellation grid.

>>> import mechanics
>>> from mechanics import fe
>>> params = mechanics.presets.load("85-15")
>>> strain = mechanics.cyclic_path(0.16, 0.08, n_cycles=2, step=4e-3)
>>> result = fe.simulate_specimen(params, strain, height_mm=27.0, diameter_mm=25.7)
... # doctest: +SKIP
"""

from mechanics.fe._correction import (
    CorrectedCalibration,
    CorrectionOptions,
    fe_corrected_calibration,
    response_ratio,
)
from mechanics.fe._errors import IncrementError, SpecimenError
from mechanics.fe._fields import FIELD_ATTRS
from mechanics.fe._mesh import MIN_CELLS, SpecimenMesh, specimen_mesh
from mechanics.fe._output import write_fields
from mechanics.fe._specimen import (
    Platens,
    SolverStatistics,
    SpecimenOptions,
    SpecimenResult,
    simulate_specimen,
    turning_points,
)
from mechanics.fe._tessellation import tessellation_average

__all__ = [
    "CorrectedCalibration",
    "CorrectionOptions",
    "FIELD_ATTRS",
    "MIN_CELLS",
    "IncrementError",
    "Platens",
    "SolverStatistics",
    "SpecimenError",
    "SpecimenMesh",
    "SpecimenOptions",
    "SpecimenResult",
    "fe_corrected_calibration",
    "response_ratio",
    "simulate_specimen",
    "specimen_mesh",
    "tessellation_average",
    "turning_points",
    "write_fields",
]
