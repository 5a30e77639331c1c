"""Endochronic-damage constitutive model of particle-binder composites (thesis Ch. 5, 6).

Finite-deformation Ogden elasticity, yield-surface-free endochronic plasticity with a
fading-memory scale function, and discontinuous isotropic damage, integrated for
uniaxial, incompressible, unconfined loading (Ch. 5.3–5.4.1) and, as a 3D finite-strain
material, in :mod:`mechanics.material`; the finite-element model of the specimen test is
:mod:`mechanics.fe` (imported on its own: it loads FElupe). Published parameter sets are
in :mod:`mechanics.presets`.
"""

from mechanics import calibration, material, presets, sensitivity
from mechanics._errors import MechanicsError
from mechanics._functions import damage_variable, deformation_measure, scale_function
from mechanics._parameters import EndochronicParameters
from mechanics._paths import cyclic_path, strain_path
from mechanics._uniaxial import UniaxialHistory, simulate_uniaxial, simulate_uniaxial_history
from mechanics.calibration import CalibrationResult, CalibrationTest, calibrate
from mechanics.sensitivity import one_at_a_time, sobol_indices

__all__ = [
    "CalibrationResult",
    "CalibrationTest",
    "EndochronicParameters",
    "MechanicsError",
    "UniaxialHistory",
    "calibrate",
    "calibration",
    "cyclic_path",
    "damage_variable",
    "deformation_measure",
    "material",
    "one_at_a_time",
    "presets",
    "scale_function",
    "sensitivity",
    "simulate_uniaxial",
    "simulate_uniaxial_history",
    "sobol_indices",
    "strain_path",
]
