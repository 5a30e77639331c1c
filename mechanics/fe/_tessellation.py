"""FE fields on the disc x sector x ring grid of the micro-CT radial tessellation."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from mechanics.fe._errors import SpecimenError
from mechanics.fe._fields import FIELD_ATTRS

__all__ = ["tessellation_average"]


def _bilinear_coefficients(result) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, coefficients of the bilinear interpolant through the quadrature points."""
    mesh, quadrature = result.mesh, result.quadrature
    i, j = mesh.cell_of_index.T
    r0, r1 = mesh.r_edges_mm[i], mesh.r_edges_mm[i + 1]
    z0, z1 = mesh.z_edges_mm[j], mesh.z_edges_mm[j + 1]
    s = (quadrature["r_mm"].values - 0.5 * (r0 + r1)[:, None]) / (0.5 * (r1 - r0))[:, None]
    t = (quadrature["z_mm"].values - 0.5 * (z0 + z1)[:, None]) / (0.5 * (z1 - z0))[:, None]
    design = np.stack([np.ones_like(s), s, t, s * t], axis=-1)  # (cell, point, 4)
    values = np.stack([quadrature[name].values for name in FIELD_ATTRS])  # (f, tp, cell, pt)
    n_f, n_t, n_c, n_p = values.shape
    rhs = values.transpose(2, 3, 0, 1).reshape(n_c, n_p, n_f * n_t)
    return np.linalg.solve(design, rhs), np.column_stack([r0, r1, z0, z1])


def tessellation_average(
    result,
    *,
    n_discs: int = 3,
    n_sectors: int = 20,
    ring_width_mm: float = 0.6,
    r_max_mm: float = 12.0,
) -> xr.Dataset:
    r"""Fields of a specimen result averaged over the elements of the CT tessellation.

    The elements are those of :func:`pipeline.ct.radial_tessellation` (thesis Ch. 4.6):
    ``n_discs`` equal discs along the full specimen height, ``n_sectors`` equal angular
    sectors, rings of ``ring_width_mm`` up to ``r_max_mm`` about the axis.

    Parameters
    ----------
    result : SpecimenResult
        From :func:`mechanics.fe.simulate_specimen`.
    n_discs, n_sectors : int
        Equal discs along the height and equal angular sectors.
    ring_width_mm, r_max_mm : float
        Ring width and outer radius in mm; ``r_max_mm / ring_width_mm`` must be an
        integer.

    Returns
    -------
    xarray.Dataset
        Every field of :data:`mechanics.fe.FIELD_ATTRS` on
        ``(turning_point, disc, sector, ring)`` (axisymmetric: equal over sectors),
        ``element_volume_mm3(ring)``, ``coverage(disc, sector, ring)`` and the
        coordinates of the CT tessellation Dataset (``disc``, ``sector``, ``ring``,
        ``ring_edge_mm``, ``ring_center_mm``, ``sector_start_deg``).

    Notes
    -----
    Averages are volume-weighted in the reference configuration,

    .. math:: \bar f_{d,i} = \frac{\int_{V_{d,i}} f\, 2\pi r\, dr\, dz}
              {\int_{V_{d,i}} 2\pi r\, dr\, dz},

    with :math:`f` the bilinear interpolant, in each cell, of its 2 × 2 Gauss-point
    values. Cells and elements are intersected exactly (the mesh cells are rectangles),
    and every intersection is integrated with a 2 × 2 Gauss rule, exact for the
    integrand :math:`f\,r`. A field linear in :math:`r` and :math:`z` therefore averages
    to its exact element means whatever the mesh. The half model
    :math:`0 \le z \le H_0/2` is mirrored at the mid-plane onto the full height, with
    disc 0 at the lower platen. ``coverage`` is the specimen volume in an element over
    its nominal volume (below 1 where a ring reaches beyond the specimen radius; the
    fields are NaN where it is 0).
    """
    if int(n_discs) != n_discs or n_discs < 1 or int(n_sectors) != n_sectors or n_sectors < 1:
        raise SpecimenError(
            f"tessellation: expected positive integers n_discs, n_sectors, got "
            f"{n_discs!r}, {n_sectors!r}"
        )
    if not (math.isfinite(ring_width_mm) and ring_width_mm > 0 and r_max_mm > 0):
        raise SpecimenError(
            f"tessellation: expected positive ring_width_mm and r_max_mm, got "
            f"{ring_width_mm!r}, {r_max_mm!r}"
        )
    n_rings = int(round(r_max_mm / ring_width_mm))
    if n_rings < 1 or abs(r_max_mm / ring_width_mm - n_rings) > 1e-9 * n_rings:
        raise SpecimenError(
            f"tessellation: expected r_max_mm / ring_width_mm to be an integer, got "
            f"{r_max_mm} / {ring_width_mm}"
        )
    mesh = result.mesh
    height, radius = mesh.height_mm, 0.5 * mesh.diameter_mm
    ring_edges = np.arange(n_rings + 1) * ring_width_mm
    disc_edges = np.abs(np.linspace(-0.5 * height, 0.5 * height, n_discs + 1))

    # sub-rectangles: the cells cut by the ring and disc boundaries
    r_cuts = np.unique(np.concatenate([mesh.r_edges_mm, ring_edges[ring_edges < radius]]))
    z_cuts = np.unique(np.concatenate([mesh.z_edges_mm, disc_edges[disc_edges < 0.5 * height]]))
    ra, za = np.meshgrid(r_cuts[:-1], z_cuts[:-1], indexing="ij")
    rb, zb = np.meshgrid(r_cuts[1:], z_cuts[1:], indexing="ij")
    ra, rb, za, zb = ra.ravel(), rb.ravel(), za.ravel(), zb.ravel()
    r_mid, z_mid = 0.5 * (ra + rb), 0.5 * (za + zb)
    ring = np.floor(r_mid / ring_width_mm).astype(np.int64)
    keep = ring < n_rings
    ra, rb, za, zb, r_mid, z_mid, ring = (a[keep] for a in (ra, rb, za, zb, r_mid, z_mid, ring))
    cell_i = np.searchsorted(mesh.r_edges_mm, r_mid) - 1
    cell_j = np.searchsorted(mesh.z_edges_mm, z_mid) - 1
    cell = cell_j * mesh.n_radial + cell_i

    coefficients, bounds = _bilinear_coefficients(result)
    r0, r1, z0, z1 = bounds[cell].T
    gauss = np.array([-1.0, 1.0]) / math.sqrt(3.0)
    integral = 0.0
    for g_r in gauss:
        for g_z in gauss:
            r = r_mid + 0.5 * (rb - ra) * g_r
            z = z_mid + 0.5 * (zb - za) * g_z
            s = (r - 0.5 * (r0 + r1)) / (0.5 * (r1 - r0))
            t = (z - 0.5 * (z0 + z1)) / (0.5 * (z1 - z0))
            basis = np.stack([np.ones_like(s), s, t, s * t], axis=-1)
            value = np.einsum("nk,nkm->nm", basis, coefficients[cell])
            weight = 2.0 * np.pi * r * 0.25 * (rb - ra) * (zb - za)
            integral = integral + value * weight[:, None]
    volume = np.pi * (rb**2 - ra**2) * (zb - za)

    # mirror at the mid-plane: the upper and the lower copy of every sub-rectangle
    sums = np.zeros((n_discs, n_rings, integral.shape[1]))
    volumes = np.zeros((n_discs, n_rings))
    for sign in (1.0, -1.0):
        disc = np.floor((0.5 * height + sign * z_mid) / height * n_discs).astype(np.int64)
        np.add.at(sums, (disc, ring), integral)
        np.add.at(volumes, (disc, ring), volume)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = sums / volumes[..., None]
    n_f, n_t = len(FIELD_ATTRS), result.quadrature.sizes["turning_point"]
    means = means.reshape(n_discs, n_rings, n_f, n_t).transpose(2, 3, 0, 1)
    element_volume = np.pi * np.diff(ring_edges**2) / n_sectors * height / n_discs
    dims = ("turning_point", "disc", "sector", "ring")
    data = {
        name: (
            dims,
            np.repeat(means[k][:, :, None, :], n_sectors, axis=2),
            FIELD_ATTRS[name],
        )
        for k, name in enumerate(FIELD_ATTRS)
    }
    data["element_volume_mm3"] = (
        "ring",
        element_volume,
        {"units": "mm3", "long_name": "nominal element volume"},
    )
    data["coverage"] = (
        ("disc", "sector", "ring"),
        np.repeat((volumes / n_sectors / element_volume)[:, None, :], n_sectors, axis=1),
        {"units": "1", "long_name": "specimen volume over nominal element volume"},
    )
    quadrature = result.quadrature
    coords = {
        name: quadrature.coords[name]
        for name in ("turning_point", "turning_step", "turning_strain_1")
    }
    coords.update(
        disc=(
            "disc",
            np.arange(n_discs),
            {"units": "1", "long_name": "disc index from the lower platen"},
        ),
        sector=("sector", np.arange(n_sectors), {"long_name": "angular sector index"}),
        ring=("ring", np.arange(1, n_rings + 1), {"long_name": "ring index from the axis"}),
        ring_edge_mm=("ring_edge", ring_edges, {"units": "mm", "long_name": "ring edge radius"}),
        ring_center_mm=(
            "ring",
            0.5 * (ring_edges[:-1] + ring_edges[1:]),
            {"units": "mm", "long_name": "ring mid radius"},
        ),
        sector_start_deg=(
            "sector",
            np.arange(n_sectors) * 360.0 / n_sectors,
            {"units": "degree", "long_name": "sector start angle"},
        ),
        disc_lower_mm=(
            "disc",
            np.arange(n_discs) * height / n_discs,
            {"units": "mm", "long_name": "lower disc boundary above the lower platen"},
        ),
        disc_upper_mm=(
            "disc",
            np.arange(1, n_discs + 1) * height / n_discs,
            {"units": "mm", "long_name": "upper disc boundary above the lower platen"},
        ),
    )
    return xr.Dataset(
        data,
        coords=coords,
        attrs={
            **quadrature.attrs,
            "title": "FE fields on the radial tessellation grid (thesis Ch. 4.6)",
        },
    )
