"""FE fields on the micro-CT tessellation grid, at the states the report compares."""

from __future__ import annotations

import numpy as np
import xarray as xr

from mechanics.fe import SpecimenResult, tessellation_average


def ct_grid(result: SpecimenResult, geometry: dict, n_cycles: int) -> xr.Dataset:
    """FE fields averaged over the CT tessellation elements at three states of the test.

    Parameters
    ----------
    result : SpecimenResult
        FE run of the cyclic programme (:func:`mechanics.cyclic_path`): its turning points
        are peak 1, valley 1, ..., peak ``n_cycles``, valley ``n_cycles`` (the end).
    geometry : dict
        ``n_discs``, ``n_sectors``, ``ring_width_mm``, ``r_max_mm`` (and ``scale``) from
        :func:`pipeline.fe.tessellation_geometry`.
    n_cycles : int
        Cycles of the programme.

    Returns
    -------
    xarray.Dataset
        :func:`mechanics.fe.tessellation_average` on ``(state, disc, sector, ring)``, the
        dimension names of the CT tessellation netCDF, with ``state`` =
        ``peak_cycle_1``, ``peak_cycle_<n>``, ``end`` (the last turning points' steps and
        strains kept as coordinates).
    """
    turning = result.fields.sizes["turning_point"]
    if turning != 2 * n_cycles:
        raise ValueError(
            f"result: expected the {2 * n_cycles} turning points of a {n_cycles}-cycle "
            f"programme, got {turning}"
        )
    pick = np.array([0, 2 * (n_cycles - 1), 2 * n_cycles - 1])
    geometry = {k: geometry[k] for k in ("n_discs", "n_sectors", "ring_width_mm", "r_max_mm")}
    grid = tessellation_average(result, **geometry).isel(turning_point=pick)
    states = ["peak_cycle_1", f"peak_cycle_{n_cycles}", "end"]
    grid = grid.rename({"turning_point": "state"}).assign_coords(
        state=("state", states, {"long_name": "state of the test"})
    )
    grid.attrs["title"] = "FE fields on the radial tessellation grid of the micro-CT (Ch. 4.6)"
    return grid
