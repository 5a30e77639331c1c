"""The exception type of the :mod:`contact` package."""

from __future__ import annotations

__all__ = ["ContactError"]


class ContactError(ValueError):
    """Bad input to a contact law, a design or the packing solver.

    The message names the argument or field and what was expected.  It subclasses
    :class:`ValueError`, so callers that catch ``ValueError`` keep working.
    """
