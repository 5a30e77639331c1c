"""Sub-command ``compax fe-specimen``: the calibrated model in an FE model of the test.

For one formulation and its calibration (``result.json`` of ``compax calibrate``) it
simulates the formulation's cyclic test programme on the specimen of the sheets, between
platens of the configured condition, and writes one output folder atomically, every file
with its provenance.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import xarray as xr

from pipeline._errors import InputError
from pipeline.config import load_config
from pipeline.io import (
    atomic_directory,
    provenance,
    write_csv_atomic,
    write_json_atomic,
    write_netcdf_atomic,
)
from pipeline.io._provenance import provenance_json

#: CLI flag -> key of the ``fe:`` config block; a given flag overrides the config.
_OVERRIDES = {
    "n_radial": "n_radial",
    "n_axial": "n_axial",
    "strain_step": "strain_step",
    "platens": "platens",
    "max_corrections": "max_corrections",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``fe-specimen`` to the ``compax`` parser."""
    parser = subparsers.add_parser(
        "fe-specimen",
        help="FE model of the specimen test with a calibrated material (issue 21)",
        description="Simulate the cyclic test programme of one formulation (strain levels "
        "and cycles from the test sheet, specimen height and diameter from the specimen "
        "sheet) with the calibrated endochronic-damage material on an axisymmetric FE "
        "model between rigid platens, and the homogeneous response on the same path. "
        "Write to --out-dir: curves.nc (homogeneous and FE nominal curves), fields.nc and "
        "vtu/ (fields at the turning points, ParaView series fields.pvd), bias.csv "
        "(per-cycle peak, valley, apparent stiffness, dissipated energy, homogeneous vs FE, "
        "% difference), corrected_parameters.csv, correction_history.csv, "
        "corrected_result.json and correction.json (the FE-corrected calibration) and "
        "tessellation.nc (FE fields on the CT tessellation grid). Mesh, strain step, "
        "platens and the correction loop come from the config block fe: "
        "(config/schema/config.schema.json documents each option and its default); the "
        "flags below override it.",
    )
    parser.add_argument("--config", default="config/config.yaml", help="workflow config")
    parser.add_argument("--formulation", required=True, help="formulation name, e.g. 85-15")
    parser.add_argument("--results", default="results", help="results folder of the workflow")
    parser.add_argument("--calibration", required=True, help="result.json of `calibrate`")
    parser.add_argument("--out-dir", required=True, help="output folder")
    parser.add_argument(
        "--n-radial", type=int, help="mesh cells along the radius, >= 4 (fe.n_radial)"
    )
    parser.add_argument(
        "--n-axial", type=int, help="mesh cells along the half height, >= 4 (fe.n_axial)"
    )
    parser.add_argument(
        "--strain-step", type=float, help="nominal strain per FE increment (fe.strain_step)"
    )
    parser.add_argument(
        "--platens",
        choices=["bonded", "frictionless"],
        help="platen condition of the FE model (fe.platens)",
    )
    parser.add_argument(
        "--max-corrections",
        type=int,
        help="recalibrations of the FE-corrected calibration at most (fe.max_corrections)",
    )
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="progress bars of the FE runs on stderr (default: on)",
    )
    parser.set_defaults(func=_fe_specimen)


def _fe_specimen(args: argparse.Namespace) -> int:
    from mechanics import cyclic_path
    from mechanics.fe import CorrectionOptions, SpecimenError, SpecimenOptions, specimen_mesh
    from pipeline._cli_calibration import _load_result
    from pipeline.fe import ct_grid, cyclic_programme, fe_settings, tessellation_geometry

    cfg = load_config(args.config)
    options = fe_settings(cfg)
    for flag, key in _OVERRIDES.items():
        if getattr(args, flag) is not None:
            options[key] = getattr(args, flag)
    programme = cyclic_programme(cfg, args.formulation)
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
    initial, result_path = _load_result(args.calibration)
    strain = cyclic_path(
        programme["strain_max"],
        programme["strain_min"],
        programme["n_cycles"],
        step=correction.strain_step,
    )
    try:
        outputs = _simulate(cfg, args, initial, result_path, programme, strain, mesh, correction)
        outputs["grid"] = ct_grid(outputs["specimen"], grid_geometry, programme["n_cycles"])
    except SpecimenError as error:
        raise InputError(f"fe: {error}", cfg.path) from None
    sheets = [cfg.path, *(cfg.config[k] for k in ("specimens", "tests", "scans"))]
    record = provenance(
        [result_path, *sheets, *outputs["inputs"]],
        {"fe": options, "formulation": args.formulation, "programme": programme,
         "tessellation": grid_geometry},
    )  # fmt: skip
    outputs["grid"].attrs["tessellation_scale"] = grid_geometry["scale"]
    _write(Path(args.out_dir), outputs, record, correction)
    bias = outputs["bias"]
    corrected = outputs["corrected"]
    print(
        f"{args.formulation}: {options['platens']} FE vs homogeneous, cycle 1 peak "
        f"{bias['peak_stress_MPa_difference_pct'].iloc[0]:+.2f} %; corrected calibration "
        f"{'converged' if corrected.converged else 'NOT converged'} after "
        f"{corrected.n_iterations} recalibration(s) -> {args.out_dir}"
    )
    return 0


def _simulate(cfg, args, initial, result_path, programme, strain, mesh, correction) -> dict:
    """The FE and homogeneous runs, the bias table and the corrected calibration."""
    from mechanics.fe import simulate_specimen
    from mechanics.material import EndochronicDamage, homogeneous_uniaxial
    from pipeline.fe import bias_table, corrected_calibration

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
        progress=args.progress,
    )
    homogeneous = homogeneous_uniaxial(material, strain)
    fe_stress = specimen.curve["stress_MPa"].values
    bias = bias_table(
        strain, homogeneous, fe_stress, programme["strain_max"], programme["strain_min"]
    )
    corrected, inputs = corrected_calibration(
        cfg,
        Path(args.results),
        initial,
        result_path,
        correction,
        progress=args.progress,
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
