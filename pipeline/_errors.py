"""The single exception type of the pipeline package."""

from __future__ import annotations

from pathlib import Path


class InputError(ValueError):
    """Bad user input: a file, a field or a value that the pipeline cannot use.

    The message always names the offending file (when there is one), the field and
    what was expected, so that the command line can print it as a single line. It is a
    :class:`ValueError`, so that callers that catch the ValueError of a bad value (as
    :mod:`pipeline.formulation` raised before it raised InputError) keep working.

    Parameters
    ----------
    problem : str
        What is wrong and what was expected.
    path : str or Path, optional
        The file in which the problem was found.
    """

    def __init__(self, problem: str, path: str | Path | None = None):
        self.problem = problem
        self.path = None if path is None else Path(path)
        super().__init__(f"{self.path}: {problem}" if self.path is not None else problem)
