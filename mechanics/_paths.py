"""Strain paths for uniaxial simulations: piecewise-linear through reversal levels."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mechanics._errors import MechanicsError


def strain_path(levels: Sequence[float], step: float = 1e-4) -> np.ndarray:
    r"""Piecewise-linear nominal strain path from 0 through the given reversal levels.

    Parameters
    ----------
    levels : sequence of float
        Strain levels visited in order after the start at 0, e.g.
        ``[0.16, 0.08, 0.16, 0.08]``; compression positive, each < 1. A level equal to
        the previous one adds nothing.
    step : float, default 1e-4
        Strain increment. Each segment from :math:`a` to :math:`b` is cut into
        :math:`\lceil |b - a|/\Delta\varepsilon \rceil` equal increments, so the levels are
        hit exactly and the increment equals ``step`` when it divides the segment.

    Returns
    -------
    (n,) ndarray of float64
        The path, starting with 0.0 and ending with ``levels[-1]``.

    Examples
    --------
    >>> strain_path([0.3, 0.1], step=0.1)
    array([0. , 0.1, 0.2, 0.3, 0.2, 0.1])
    """
    if not (math.isfinite(step) and step > 0.0):
        raise MechanicsError(f"step: expected a positive strain increment, got {step}")
    levels = np.asarray(levels, dtype=float)
    if levels.ndim != 1 or not np.all(np.isfinite(levels)) or np.any(levels >= 1.0):
        raise MechanicsError(
            f"levels: expected finite strain levels below 1, got {levels.tolist()}"
        )
    pieces = [np.zeros(1)]
    start = 0.0
    for level in levels:
        # Ratios such as 0.16 / 1e-4 = 1600.0000000000002 must not add a step.
        n = math.ceil(abs(level - start) / step * (1.0 - 1e-12))
        if n:
            pieces.append(start + (level - start) * np.arange(1, n + 1) / n)
        start = level
    return np.concatenate(pieces)


def cyclic_path(
    strain_max: float, strain_min: float, n_cycles: int, step: float = 1e-4
) -> np.ndarray:
    r"""Cyclic compression path of ``n_cycles`` cycles between two strain levels.

    Follows the compax cycle convention (DESIGN.md): cycle :math:`i` runs from the start of
    loading path :math:`i` to the end of unloading path :math:`i`, so the path is
    :math:`0 \to \varepsilon_\max \to \varepsilon_\min` followed by
    :math:`n - 1` times :math:`\varepsilon_\min \to \varepsilon_\max \to \varepsilon_\min`;
    it has ``n_cycles`` peaks and ``n_cycles`` valleys and ends at ``strain_min``.

    Parameters
    ----------
    strain_max, strain_min : float
        Peak and valley nominal strains, :math:`\varepsilon_\min < \varepsilon_\max < 1`
        (a negative valley reaches into tension).
    n_cycles : int
        Number of cycles, >= 1.
    step : float, default 1e-4
        Strain increment (see :func:`strain_path`).

    Returns
    -------
    (n,) ndarray of float64
    """
    if not (math.isfinite(strain_min) and strain_min < strain_max < 1.0):
        raise MechanicsError(
            f"strain_min, strain_max: expected strain_min < strain_max < 1, "
            f"got {strain_min} and {strain_max}"
        )
    if int(n_cycles) != n_cycles or n_cycles < 1:
        raise MechanicsError(f"n_cycles: expected a positive integer, got {n_cycles}")
    return strain_path([strain_max, strain_min] * int(n_cycles), step)
