"""Atomic netCDF and VTU output of the specimen model's curve and fields."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import meshio
import numpy as np
import xarray as xr

from mechanics.fe._fields import FIELD_ATTRS

__all__ = ["write_fields"]


def _temporary(path: Path) -> Path:
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(handle)
    return Path(name)


def _vtu(result, k: int) -> meshio.Mesh:
    fields = result.fields.isel(turning_point=k)
    points_rz = result.mesh.points_rz
    displacement = np.column_stack(
        [
            fields["deformed_r_mm"].values - points_rz[:, 0],
            fields["deformed_z_mm"].values - points_rz[:, 1],
            np.zeros(points_rz.shape[0]),
        ]
    )
    # counter-clockwise in the (r, z) plane of the file
    cells = result.mesh.cells[:, ::-1]
    return meshio.Mesh(
        points=np.column_stack([points_rz, np.zeros(points_rz.shape[0])]),
        cells=[("quad", cells)],
        point_data={"displacement_mm": displacement},
        cell_data={name: [fields[name].values] for name in FIELD_ATTRS},
    )


def _pvd(names: list[str], steps: list[int]) -> str:
    rows = "\n".join(
        f'    <DataSet timestep="{step}" part="0" file={quoteattr(name)}/>'
        for name, step in zip(names, steps, strict=True)
    )
    return (
        '<?xml version="1.0"?>\n'
        '<VTKFile type="Collection" version="0.1">\n'
        f"  <Collection>\n{rows}\n  </Collection>\n"
        "</VTKFile>\n"
    )


def write_fields(result, *, netcdf_path=None, vtu_dir=None) -> list[Path]:
    """Write a specimen result to netCDF and/or a VTU series, atomically.

    Parameters
    ----------
    result : SpecimenResult
    netcdf_path : path, optional
        One netCDF file holding the curve (dimension ``step``) and the cell fields
        (dimensions ``turning_point``, ``cell``, ``node``, ``corner``), each variable
        with ``units`` and ``long_name``.
    vtu_dir : path, optional
        Folder (created if missing) for one ``turning_point_<k>.vtu`` per turning point
        (reference (r, z) node coordinates, ``displacement_mm`` per node for ParaView's
        *Warp By Vector*, the fields per cell) and ``fields.pvd``, a series whose
        time steps are the increments of the turning points.

    Returns
    -------
    list of Path
        The files written.

    Notes
    -----
    Every file is first written under a temporary name in its own folder; only when all
    are complete are they renamed (``os.replace``) to their final names, so an error
    leaves no partial output.
    """
    jobs = []
    if netcdf_path is not None:
        netcdf_path = Path(netcdf_path)
        dataset = xr.merge([result.curve, result.fields], combine_attrs="override")
        jobs.append((netcdf_path, lambda tmp: dataset.to_netcdf(tmp, engine="netcdf4")))
    if vtu_dir is not None:
        vtu_dir = Path(vtu_dir)
        vtu_dir.mkdir(parents=True, exist_ok=True)
        names = []
        for k in range(result.fields.sizes["turning_point"]):
            name = f"turning_point_{k:03d}.vtu"
            names.append(name)
            jobs.append(
                (vtu_dir / name, lambda tmp, k=k: meshio.write(tmp, _vtu(result, k), "vtu"))
            )
        steps = [int(s) for s in result.fields["turning_step"].values]
        jobs.append((vtu_dir / "fields.pvd", lambda tmp: tmp.write_text(_pvd(names, steps))))
    written = []
    try:
        for path, write in jobs:
            tmp = _temporary(path)
            written.append((tmp, path))
            write(tmp)
    except BaseException:
        for tmp, _ in written:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, path in written:
        # mkstemp creates 0600; give the file the permissions of an ordinary new file
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    return [path for _, path in written]
