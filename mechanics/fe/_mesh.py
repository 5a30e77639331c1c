"""Structured quadrilateral mesh of the quarter section of a cylindrical specimen."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mechanics.fe._errors import SpecimenError

__all__ = ["MIN_CELLS", "SpecimenMesh", "specimen_mesh"]

MIN_CELLS = 4
"""Fewest cells along the radius and along the half height (see :func:`specimen_mesh`)."""

_MAX_GRADING = 10.0


@dataclass(frozen=True, eq=False)
class SpecimenMesh:
    r"""Tensor-product quadrilateral mesh of :math:`0 \le r \le R,\ 0 \le z \le H/2`.

    Build it with :func:`specimen_mesh`. Every cell is the rectangle
    :math:`[r_i, r_{i+1}] \times [z_j, z_{j+1}]` of the reference configuration.

    Attributes
    ----------
    height_mm, diameter_mm : float
        Specimen height :math:`H_0` and diameter :math:`D_0`.
    r_edges_mm : (n_radial + 1,) float ndarray
        Radial cell edges, from 0 (the axis) to :math:`R = D_0/2`.
    z_edges_mm : (n_axial + 1,) float ndarray
        Axial cell edges, from 0 (the mid-plane) to :math:`H_0/2` (the platen).
    """

    height_mm: float
    diameter_mm: float
    r_edges_mm: np.ndarray
    z_edges_mm: np.ndarray

    @property
    def n_radial(self) -> int:
        """Number of cells along the radius."""
        return self.r_edges_mm.size - 1

    @property
    def n_axial(self) -> int:
        """Number of cells along the half height."""
        return self.z_edges_mm.size - 1

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return self.n_radial * self.n_axial

    @property
    def points_rz(self) -> np.ndarray:
        """(n_points, 2) float ndarray: node coordinates (r, z) in mm, r fastest."""
        r, z = np.meshgrid(self.r_edges_mm, self.z_edges_mm, indexing="xy")
        return np.column_stack([r.ravel(), z.ravel()])

    @property
    def cells(self) -> np.ndarray:
        """(n_cells, 4) int64 ndarray: corner nodes, counter-clockwise in (z, r).

        FElupe's axisymmetric fields take the axial coordinate first and the radial one
        second, and a quadrilateral must be counter-clockwise in that (z, r) plane.
        """
        nr = self.n_radial + 1
        i, j = np.meshgrid(np.arange(self.n_radial), np.arange(self.n_axial), indexing="xy")
        a = (j * nr + i).ravel()
        # (r_i, z_j), (r_i, z_j+1), (r_i+1, z_j+1), (r_i+1, z_j): counter-clockwise in (z, r)
        return np.column_stack([a, a + nr, a + nr + 1, a + 1]).astype(np.int64)

    @property
    def cell_of_index(self) -> np.ndarray:
        """(n_cells, 2) int64 ndarray: radial and axial index (i, j) of every cell."""
        i, j = np.meshgrid(np.arange(self.n_radial), np.arange(self.n_axial), indexing="xy")
        return np.column_stack([i.ravel(), j.ravel()]).astype(np.int64)


def _graded_edges(length: float, n: int, grading: float) -> np.ndarray:
    """Edges from 0 to ``length`` whose cell sizes shrink geometrically by ``grading``."""
    ratio = grading ** (1.0 / (n - 1))
    sizes = ratio ** -np.arange(n, dtype=float)
    edges = np.concatenate([[0.0], np.cumsum(sizes)]) * (length / sizes.sum())
    edges[-1] = length
    return edges


def specimen_mesh(
    height_mm: float,
    diameter_mm: float,
    *,
    n_radial: int = 12,
    n_axial: int = 12,
    grading: float = 1.0,
) -> SpecimenMesh:
    r"""Structured mesh of the quarter section of a cylindrical specimen.

    The axisymmetric model uses the quarter section :math:`0 \le r \le R`,
    :math:`0 \le z \le H_0/2` with symmetry on the axis and at the mid-plane; the platen
    acts on the face :math:`z = H_0/2`.

    Parameters
    ----------
    height_mm, diameter_mm : float
        Specimen height :math:`H_0` and diameter :math:`D_0` in mm (e.g. 27 and 25.7).
    n_radial, n_axial : int, default 12
        Cells along the radius and along the half height, each at least
        :data:`MIN_CELLS` = 4: with fewer, the bilinear cells cannot resolve the
        barrelling profile between the axis, the free surface and the platen corner.
    grading : float, default 1.0
        Ratio of the largest to the smallest cell size along each direction,
        :math:`1 \le g \le 10`. The sizes shrink geometrically towards the platen corner
        :math:`(R, H_0/2)`, where bonded platens concentrate the strain gradients.

    Returns
    -------
    SpecimenMesh

    Notes
    -----
    Along a direction of length :math:`L` with :math:`n` cells the sizes are
    :math:`h_k = h_0 q^{-k}`, :math:`q = g^{1/(n-1)}`, :math:`k = 0 \dots n-1`,
    scaled to :math:`\sum_k h_k = L`.
    """
    for name, value in (("height_mm", height_mm), ("diameter_mm", diameter_mm)):
        if not (np.isscalar(value) and math.isfinite(value) and value > 0.0):
            raise SpecimenError(f"{name}: expected a positive length in mm, got {value!r}")
    for name, value in (("n_radial", n_radial), ("n_axial", n_axial)):
        if int(value) != value or value < MIN_CELLS:
            raise SpecimenError(
                f"mesh: {name} = {value} is too coarse to be meaningful; expected an integer "
                f">= {MIN_CELLS} cells (along the radius and along the half height)"
            )
    if not (math.isfinite(grading) and 1.0 <= grading <= _MAX_GRADING):
        raise SpecimenError(
            f"mesh: grading: expected a size ratio between 1 and {_MAX_GRADING:g}, got {grading!r}"
        )
    return SpecimenMesh(
        height_mm=float(height_mm),
        diameter_mm=float(diameter_mm),
        r_edges_mm=_graded_edges(0.5 * diameter_mm, int(n_radial), float(grading)),
        z_edges_mm=_graded_edges(0.5 * height_mm, int(n_axial), float(grading)),
    )
