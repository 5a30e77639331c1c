"""Sub-command ``compax fe-specimen``: the calibrated model in an FE model of the test
(:func:`pipeline.fe.specimen_study`)."""

from __future__ import annotations

import argparse

from pipeline.cli import add_progress_option
from pipeline.config import load_config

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
    add_progress_option(parser, "the FE runs")
    parser.set_defaults(func=_fe_specimen)


def _fe_specimen(args: argparse.Namespace) -> int:
    from pipeline.fe import specimen_study

    given = {key: getattr(args, flag) for flag, key in _OVERRIDES.items()}
    overrides = {key: value for key, value in given.items() if value is not None}
    done = specimen_study(
        load_config(args.config),
        args.formulation,
        args.results,
        args.calibration,
        args.out_dir,
        overrides=overrides,
        progress=args.progress,
    )
    bias, corrected = done["bias"], done["corrected"]
    print(
        f"{args.formulation}: {done['options']['platens']} FE vs homogeneous, cycle 1 peak "
        f"{bias['peak_stress_MPa_difference_pct'].iloc[0]:+.2f} %; corrected calibration "
        f"{'converged' if corrected.converged else 'NOT converged'} after "
        f"{corrected.n_iterations} recalibration(s) -> {args.out_dir}"
    )
    return 0
