"""The exception type of :mod:`mechanics` for bad input."""

from __future__ import annotations

__all__ = ["MechanicsError"]


class MechanicsError(ValueError):
    """Bad input to :mod:`mechanics`: the message names the field and what was expected.

    A ``ValueError``, so that callers catching ``ValueError`` keep working. The specialised
    errors of the subpackages derive from it (:class:`mechanics.material.MaterialError`,
    :class:`mechanics.fe.SpecimenError`, :class:`mechanics.presets.UnknownPresetError`).
    """
