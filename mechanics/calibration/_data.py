"""Measured curves entering a calibration: :class:`CalibrationTest` and decimation."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from mechanics._errors import MechanicsError


@dataclass(frozen=True)
class CalibrationTest:
    r"""One measured uniaxial test as seen by the objective of Eq. 5.41.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain :math:`\varepsilon` as measured (compression positive, the
        machine–specimen mismatch offset *not* removed), < 1. Tension is negative.
    stress : (n,) array_like of float
        Nominal stress :math:`T^\mathrm{exp}`, MPa, compression positive.
    weight : float, default 1.0
        Relative weight :math:`w_t > 0` of every point of this test in the objective.
    name : str, default ""
        Label used in the per-test metrics (e.g. the test id).
    kind : str, default ""
        Free label, e.g. ``"cyclic"``, ``"monotonic"``, ``"loading_unloading"``.

    Raises
    ------
    MechanicsError
        For arrays of different length, fewer than 2 points, non-finite values, strains
        not below 1 or a weight that is not positive.
    """

    strain: np.ndarray
    stress: np.ndarray
    weight: float = 1.0
    name: str = ""
    kind: str = field(default="")

    def __post_init__(self) -> None:
        strain = np.ascontiguousarray(self.strain, dtype=float)
        stress = np.ascontiguousarray(self.stress, dtype=float)
        label = self.name or "test"
        if strain.ndim != 1 or strain.shape != stress.shape:
            raise MechanicsError(
                f"{label}: strain and stress must be 1-D arrays of the same length, "
                f"got shapes {strain.shape} and {stress.shape}"
            )
        if strain.size < 2:
            raise MechanicsError(f"{label}: need at least 2 points, got {strain.size}")
        if not (np.all(np.isfinite(strain)) and np.all(np.isfinite(stress))):
            raise MechanicsError(f"{label}: strain and stress must be finite")
        if strain.max() >= 1.0:
            raise MechanicsError(f"{label}: nominal strain must stay below 1, got {strain.max()}")
        if not (math.isfinite(self.weight) and self.weight > 0.0):
            raise MechanicsError(f"{label}: weight must be a positive number, got {self.weight}")
        strain.flags.writeable = False
        stress.flags.writeable = False
        object.__setattr__(self, "strain", strain)
        object.__setattr__(self, "stress", stress)
        object.__setattr__(self, "weight", float(self.weight))

    def decimated(self, strain_step: float | None) -> CalibrationTest:
        """This test thinned to about one point per ``strain_step`` of strain travel.

        See :func:`decimate`; ``None`` or 0 returns the test unchanged.
        """
        if not strain_step:
            return self
        keep = decimate(self.strain, strain_step)
        return CalibrationTest(
            self.strain[keep], self.stress[keep], self.weight, self.name, self.kind
        )


def as_test(test: CalibrationTest | Sequence[ArrayLike], index: int) -> CalibrationTest:
    """A :class:`CalibrationTest` from a test or a ``(strain, stress)`` pair."""
    if isinstance(test, CalibrationTest):
        return test
    try:
        strain, stress = test
    except (TypeError, ValueError) as error:
        raise MechanicsError(
            f"tests[{index}]: expected a CalibrationTest or a (strain, stress) pair"
        ) from error
    return CalibrationTest(strain, stress, name=f"test_{index + 1}")


def as_tests(tests: Sequence[CalibrationTest | Sequence[ArrayLike]]) -> list[CalibrationTest]:
    """The data stage of a calibration: the tests as :class:`CalibrationTest`, at least one.

    Raises
    ------
    MechanicsError
        For no tests, or an entry that is neither a test nor a ``(strain, stress)`` pair.
    """
    tests = [as_test(test, i) for i, test in enumerate(tests)]
    if not tests:
        raise MechanicsError("tests: expected at least one test")
    return tests


def decimate(strain: ArrayLike, strain_step: float) -> np.ndarray:
    r"""Indices of a strain path thinned to about one point per ``strain_step`` of travel.

    A point is kept when the strain has travelled at least ``strain_step`` along the path
    (:math:`\sum |\Delta\varepsilon|`) since the last kept point, or when it is a strain
    reversal (a local extremum of :math:`\varepsilon`, so that peaks and valleys of the
    cycles survive); the first and the last point are always kept.

    Parameters
    ----------
    strain : (n,) array_like of float
        Nominal strain path.
    strain_step : float
        Target strain spacing, > 0 (e.g. 1e-3 for a 1e-4 acquisition: 10x fewer points).

    Returns
    -------
    (k,) ndarray of int
        Increasing indices into ``strain``.

    Notes
    -----
    The model is integrated along the kept points only; with the midpoint rule of
    Eq. 5.33 a spacing of 1e-3 changes the Table 6.1 responses by less than 0.1 % of the
    peak stress (checked in the tests), far below a typical measurement noise.
    Measurement noise of the strain signal adds to the travel; a reversal is recognised on
    a strain signal smoothed over ``strain_step`` so that noise does not count as one.
    """
    strain = np.asarray(strain, dtype=float)
    if not (math.isfinite(strain_step) and strain_step > 0.0):
        raise MechanicsError(f"strain_step: expected a positive strain spacing, got {strain_step}")
    n = strain.size
    if n <= 2:
        return np.arange(n)
    travel = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(strain)))])
    bins = np.floor(travel / strain_step).astype(np.int64)
    keep = np.zeros(n, dtype=bool)
    keep[np.flatnonzero(np.diff(bins)) + 1] = True
    keep[[0, -1]] = True
    # Reversals: the extreme of each run between sign changes of the smoothed slope.
    spacing = max(np.median(np.abs(np.diff(strain))), 1e-300)
    width = max(1, int(round(strain_step / spacing)))
    if width > 1 and n > width:
        kernel = np.ones(width) / width
        smooth = np.convolve(strain, kernel, mode="same")
    else:
        smooth = strain
    slope = np.sign(np.diff(smooth))
    slope_nonzero = slope[slope != 0]
    positions = np.flatnonzero(slope != 0)
    turns = positions[np.flatnonzero(np.diff(slope_nonzero) != 0) + 1]
    edges = np.concatenate([[0], turns, [n - 1]])
    for start, stop in zip(edges[:-1], edges[1:], strict=True):
        if stop <= start:
            continue
        segment = strain[start : stop + 1]
        keep[start + int(np.argmax(segment))] = True
        keep[start + int(np.argmin(segment))] = True
    return np.flatnonzero(keep)
