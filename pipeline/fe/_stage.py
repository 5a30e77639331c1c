"""The FE stage: the calibrated model in an FE model of the specimen test (issue 21).

For one formulation and its calibration (``result.json`` of ``compax calibrate``)
:func:`specimen_study` simulates the formulation's cyclic test programme on the specimen
of the sheets, between platens of the configured condition, and writes one output folder
atomically, every file with its provenance. ``compax fe-specimen`` calls it.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import xarray as xr

from pipeline._errors import InputError
from pipeline.calibration import load_result
from pipeline.config import WorkflowConfig
from pipeline.fe._bias import bias_table
from pipeline.fe._calibration import corrected_calibration
from pipeline.fe._grid import ct_grid
from pipeline.fe._settings import cyclic_programme, fe_settings, tessellation_geometry
from pipeline.io import (
    atomic_directory,
    provenance,
    write_csv_atomic,
    write_json_atomic,
    write_netcdf_atomic,
)
from pipeline.io._provenance import provenance_json


def specimen_study(
    cfg: WorkflowConfig,
    formulation: str,
    results: str | Path,
    calibration: str | Path,
    out_dir: str | Path,
    *,
    overrides: dict[str, Any] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """FE and homogeneous runs of a formulation's test programme, written to ``out_dir``.

    Simulates the cyclic test programme of the formulation (strain levels and cycles from
    the test sheet, specimen height and diameter from the specimen sheet) with the
    calibrated endochronic-damage material on an axisymmetric FE model between rigid
    platens, and the homogeneous response on the same path. Writes ``curves.nc``
    (homogeneous and FE nominal curves), ``fields.nc`` and ``vtu/`` (fields at the turning
    points), ``bias.csv`` (per-cycle metrics, homogeneous vs FE), the FE-corrected
    calibration (``corrected_parameters.csv``, ``correction_history.csv``,
    ``corrected_result.json``, ``correction.json``) and ``tessellation.nc`` (FE fields on
    the CT tessellation grid).

    Parameters
    ----------
    cfg : WorkflowConfig
    formulation : str
        Formulation name, e.g. ``"85-15"``.
    results : str or Path
        Results folder of the workflow (the test stage's curves).
    calibration : str or Path
        ``result.json`` of :func:`pipeline.calibration.calibrate_formulation`.
    out_dir : str or Path
        Output folder, written atomically.
    overrides : dict, optional
        Options of the ``fe:`` config block that replace the configured ones.
    progress : bool
        Progress bars of the FE runs on stderr.

    Returns
    -------
    dict
        ``options`` (the resolved ``fe:`` block), ``bias`` (the bias table) and
        ``corrected`` (the :class:`mechanics.fe.CorrectedCalibration`).

    Raises
    ------
    InputError
        Bad settings or mesh (named as ``fe: ...`` in the config file), a missing test
        programme, or a calibration that cannot be read.
    """
    from mechanics import cyclic_path
    from mechanics.fe import CorrectionOptions, SpecimenError, SpecimenOptions, specimen_mesh

    options = {**fe_settings(cfg), **(overrides or {})}
    programme = cyclic_programme(cfg, formulation)
    grid_geometry = tessellation_geometry(cfg, programme["specimen_id"], programme["diameter_mm"])
    # settings and mesh first: bad ones fail before the calibration is read or anything runs
    try:
        specimen_options = SpecimenOptions(
            bulk_modulus=options["bulk_modulus"],
            tolerance=options["newton_tolerance"],
            max_iterations=options["max_newton_iterations"],
        )
        correction = CorrectionOptions(
            platens=options["platens"],
            n_radial=options["n_radial"],
            n_axial=options["n_axial"],
            grading=options["grading"],
            strain_step=options["strain_step"],
            rtol=options["correction_rtol"],
            max_iterations=options["max_corrections"],
            specimen=specimen_options,
        )
        mesh = specimen_mesh(
            programme["height_mm"],
            programme["diameter_mm"],
            n_radial=correction.n_radial,
            n_axial=correction.n_axial,
            grading=correction.grading,
        )
    except SpecimenError as error:
        raise InputError(f"fe: {error}", cfg.path) from None
    initial, result_path = load_result(calibration)
    strain = cyclic_path(
        programme["strain_max"],
        programme["strain_min"],
        programme["n_cycles"],
        step=correction.strain_step,
    )
    try:
        outputs = _simulate(
            cfg, Path(results), initial, result_path, programme, strain, mesh, correction, progress
        )
        outputs["grid"] = ct_grid(outputs["specimen"], grid_geometry, programme["n_cycles"])
    except SpecimenError as error:
        raise InputError(f"fe: {error}", cfg.path) from None
    sheets = [cfg.path, *(cfg.config[k] for k in ("specimens", "tests", "scans"))]
    record = provenance(
        [result_path, *sheets, *outputs["inputs"]],
        {"fe": options, "formulation": formulation, "programme": programme,
         "tessellation": grid_geometry},
    )  # fmt: skip
    outputs["grid"].attrs["tessellation_scale"] = grid_geometry["scale"]
    _write(Path(out_dir), outputs, record, correction)
    return {"options": options, "bias": outputs["bias"], "corrected": outputs["corrected"]}


def _simulate(
    cfg, results, initial, result_path, programme, strain, mesh, correction, progress
) -> dict:
    """The FE and homogeneous runs, the bias table and the corrected calibration."""
    from mechanics.fe import simulate_specimen
    from mechanics.material import EndochronicDamage, homogeneous_uniaxial

    height, diameter = programme["height_mm"], programme["diameter_mm"]
    material = EndochronicDamage(initial.parameters, bulk_modulus=0.0)
    specimen = simulate_specimen(
        material,
        strain,
        height_mm=height,
        diameter_mm=diameter,
        platens=correction.platens,
        mesh=mesh,
        options=correction.specimen,
        progress=progress,
    )
    homogeneous = homogeneous_uniaxial(material, strain)
    fe_stress = specimen.curve["stress_MPa"].values
    bias = bias_table(
        strain, homogeneous, fe_stress, programme["strain_max"], programme["strain_min"]
    )
    corrected, inputs = corrected_calibration(
        cfg,
        results,
        initial,
        result_path,
        correction,
        progress=progress,
    )
    return {
        "specimen": specimen,
        "homogeneous": homogeneous,
        "strain": strain,
        "bias": bias,
        "corrected": corrected,
        "inputs": inputs,
    }


def _curves(outputs: dict, correction) -> xr.Dataset:
    """Homogeneous and FE nominal curves with the FE solver's counts per increment."""
    curve = outputs["specimen"].curve
    platens = correction.platens
    return xr.Dataset(
        {
            "strain_1": curve["strain_1"],
            "homogeneous_stress_MPa": (
                "step",
                outputs["homogeneous"],
                {"units": "MPa", "long_name": "nominal stress of the homogeneous model"},
            ),
            "fe_stress_MPa": (
                "step",
                curve["stress_MPa"].values,
                {
                    "units": "MPa",
                    "long_name": f"nominal stress of the FE model, {platens} platens",
                },
            ),
            "force_N": curve["force_N"],
            "displacement_mm": curve["displacement_mm"],
            "newton_iterations": curve["newton_iterations"],
            "cutbacks": curve["cutbacks"],
            "reversal_conflicts": curve["reversal_conflicts"],
        },
        attrs={
            **curve.attrs,
            "title": "homogeneous and FE nominal curves of the test programme",
            "strain_step": correction.strain_step,
            "grading": correction.grading,
        },
    )


def _write(out: Path, outputs, record, correction) -> None:
    specimen = outputs["specimen"]
    corrected = outputs["corrected"]
    text = provenance_json(record)
    settings = {"strain_step": correction.strain_step, "grading": correction.grading}
    tagged = dataclasses.replace(
        specimen,
        curve=specimen.curve.assign_attrs(provenance=text, **settings),
        fields=specimen.fields.assign_attrs(provenance=text, **settings),
    )
    summary = {
        "converged": corrected.converged,
        "reason": corrected.reason,
        "max_deviation": correction.max_deviation,
        "n_iterations": corrected.n_iterations,
        "max_iterations": correction.max_iterations,
        "rtol": correction.rtol,
        "platens": correction.platens,
        "rmse_uncorrected_MPa": corrected.initial.rmse,
        "rmse_corrected_MPa": corrected.final.rmse,
        "provenance": record,
    }
    with atomic_directory(out) as tmp:
        write_netcdf_atomic(tmp / "curves.nc", _curves(outputs, correction), record)
        tagged.write(netcdf_path=tmp / "fields.nc", vtu_dir=tmp / "vtu")
        write_csv_atomic(tmp / "bias.csv", outputs["bias"], record)
        write_csv_atomic(tmp / "corrected_parameters.csv", corrected.table(), record)
        write_csv_atomic(tmp / "correction_history.csv", corrected.history, record)
        write_json_atomic(tmp / "corrected_result.json", json.loads(corrected.final.to_json()))
        write_json_atomic(tmp / "correction.json", summary)
        write_netcdf_atomic(tmp / "tessellation.nc", outputs["grid"], record)
