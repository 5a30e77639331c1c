"""Exceptions of the finite-element specimen model."""

from __future__ import annotations

from mechanics._errors import MechanicsError

__all__ = ["IncrementError", "SpecimenError"]


class SpecimenError(MechanicsError):
    """Bad input to the specimen model: the message names the field and what was expected."""


class IncrementError(SpecimenError):
    """A load increment of the specimen model did not converge.

    Attributes
    ----------
    increment : int
        Index of the failed increment on the strain path (0 is the first path point).
    strain : float
        Nominal strain the increment was driven to.
    residual : float
        Relative residual norm of the last Newton iteration (NaN if the linear solve
        produced NaN values before a residual was evaluated).
    """

    def __init__(self, message: str, *, increment: int, strain: float, residual: float):
        super().__init__(message)
        self.increment = increment
        self.strain = strain
        self.residual = residual
