"""Datasets of an FE specimen run: the nominal curve and the fields at the turning points."""

from __future__ import annotations

import numpy as np
import xarray as xr

from mechanics.fe._fields import FIELD_ATTRS
from mechanics.fe._mesh import SpecimenMesh


def curve_dataset(strain, force, iterations, conflicts, height_mm, area, attrs) -> xr.Dataset:
    """The nominal curve of a run, on dimension ``step``."""
    return xr.Dataset(
        {
            "strain_1": (
                "step",
                strain,
                {"units": "1", "long_name": "nominal strain, platen displacement / H0"},
            ),
            "stress_MPa": (
                "step",
                force / area,
                {"units": "MPa", "long_name": "nominal stress, platen force / A0"},
            ),
            "force_N": ("step", force, {"units": "N", "long_name": "platen force"}),
            "displacement_mm": (
                "step",
                strain * height_mm,
                {"units": "mm", "long_name": "platen displacement"},
            ),
            "newton_iterations": (
                "step",
                iterations,
                {"units": "1", "long_name": "Newton iterations of the increment"},
            ),
            "reversal_conflicts": (
                "step",
                conflicts,
                {
                    "units": "1",
                    "long_name": "quadrature points whose reversal decision (Eq. 5.34) "
                    "disagreed with the solution after the last pass",
                },
            ),
        },
        coords={
            "step": ("step", np.arange(strain.size), {"units": "1", "long_name": "increment"})
        },
        attrs={**attrs, "sign_convention": "compression positive"},
    )


def _turning_coords(strain, turning) -> dict:
    return {
        "turning_point": (
            "turning_point",
            np.arange(turning.size),
            {"units": "1", "long_name": "turning point of the path (reversals and the end)"},
        ),
        "turning_step": (
            "turning_point",
            turning,
            {"units": "1", "long_name": "increment of the turning point"},
        ),
        "turning_strain_1": (
            "turning_point",
            strain[turning],
            {"units": "1", "long_name": "nominal strain at the turning point"},
        ),
    }


def quadrature_fields(model, strain, turning, snapshots, attrs) -> xr.Dataset:
    """The fields of the turning points per quadrature point, with coordinates and volumes."""
    dims = ("turning_point", "cell", "point")
    data = {
        name: (dims, np.stack([s[name].T for s in snapshots]), FIELD_ATTRS[name])
        for name in FIELD_ATTRS
    }
    coords = {
        **_turning_coords(strain, turning),
        "r_mm": (
            ("cell", "point"),
            model.points_zr[1].T,
            {"units": "mm", "long_name": "radius of the quadrature point (reference)"},
        ),
        "z_mm": (
            ("cell", "point"),
            model.points_zr[0].T,
            {"units": "mm", "long_name": "height above the mid-plane (reference)"},
        ),
        "volume_mm3": (
            ("cell", "point"),
            model.volume.T,
            {"units": "mm3", "long_name": "ring volume 2 pi r dA of the point (reference)"},
        ),
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def cell_fields(model, mesh: SpecimenMesh, quadrature, snapshots, attrs) -> xr.Dataset:
    """The fields per cell (volume-weighted), deformed nodes and the connectivity."""
    volume = quadrature["volume_mm3"]
    cell_volume = volume.sum("point")
    data = {name: (quadrature[name] * volume).sum("point") / cell_volume for name in FIELD_ATTRS}
    for name in FIELD_ATTRS:
        data[name].attrs = FIELD_ATTRS[name]
    points_rz = mesh.points_rz
    displacement = np.stack([s["displacement"] for s in snapshots])  # (tp, node, (z, r))
    cell_rz = points_rz[mesh.cells].mean(axis=1)
    ds = xr.Dataset(data, attrs={**attrs, "cell_average": "volume-weighted over 2x2 Gauss points"})
    ds["deformed_r_mm"] = (
        ("turning_point", "node"),
        points_rz[:, 0] + displacement[..., 1],
        {"units": "mm", "long_name": "deformed radius of the node"},
    )
    ds["deformed_z_mm"] = (
        ("turning_point", "node"),
        points_rz[:, 1] + displacement[..., 0],
        {"units": "mm", "long_name": "deformed height of the node above the mid-plane"},
    )
    ds["cell_nodes"] = (
        ("cell", "corner"),
        mesh.cells,
        {"units": "1", "long_name": "corner nodes of the cell"},
    )
    ds["cell_volume_mm3"] = (
        "cell",
        cell_volume.values,
        {"units": "mm3", "long_name": "ring volume of the cell (reference)"},
    )
    return ds.assign_coords(
        r_mm=(
            "cell",
            cell_rz[:, 0],
            {"units": "mm", "long_name": "cell-centre radius (reference)"},
        ),
        z_mm=(
            "cell",
            cell_rz[:, 1],
            {"units": "mm", "long_name": "cell-centre height above the mid-plane (reference)"},
        ),
        node_r_mm=(
            "node",
            points_rz[:, 0],
            {"units": "mm", "long_name": "node radius (reference)"},
        ),
        node_z_mm=(
            "node",
            points_rz[:, 1],
            {"units": "mm", "long_name": "node height above the mid-plane (reference)"},
        ),
        cell=("cell", np.arange(mesh.n_cells), {"units": "1", "long_name": "cell index"}),
        node=("node", np.arange(points_rz.shape[0]), {"units": "1", "long_name": "node index"}),
        corner=("corner", np.arange(4), {"units": "1", "long_name": "corner of the cell"}),
    )
