"""Mechanical-test stage: readers -> reduction -> levels (thesis Ch. 4.2-4.4).

The stage reads a machine export named in the test sheet (:mod:`pipeline.io.mechanical`),
reduces it to the nominal curve and its metrics (:mod:`pipeline.mechanical.cyclic`: pure
functions on arrays, also reached as :mod:`pipeline.cyclic`), and writes the per-test and
cross-test tables (:mod:`pipeline.mechanical.reduction`). ``compax reduce-test`` and
``compax summarize-tests`` call :func:`reduce_test` and :func:`summarize_tests`.
"""

from pipeline.mechanical import cyclic
from pipeline.mechanical.cyclic import *  # noqa: F403 (the names of cyclic.__all__)
from pipeline.mechanical.reduction import reduce_test, reduction_settings, summarize_tests

__all__ = [*cyclic.__all__, "reduce_test", "reduction_settings", "summarize_tests"]
