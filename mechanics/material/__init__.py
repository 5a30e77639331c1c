"""The endochronic-damage model as a 3D finite-strain material (thesis Ch. 5.2-5.3)."""

from mechanics.material._material import EndochronicDamage, MaterialError
from mechanics.material._uniaxial import homogeneous_uniaxial, literal_uniaxial

__all__ = ["EndochronicDamage", "MaterialError", "homogeneous_uniaxial", "literal_uniaxial"]
