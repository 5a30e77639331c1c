"""Sub-commands of the calibration stage (thesis Ch. 5.4–5.5, 6.2): ``calibrate``,
``validate-calibration`` and ``sensitivity`` (:mod:`pipeline.calibration`)."""

from __future__ import annotations

import argparse

from pipeline.config import load_config


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the calibration sub-commands to the ``compax`` parser."""
    from pipeline.calibration import POINTS_PER_PARAMETER

    fit = subparsers.add_parser(
        "calibrate",
        help="calibrate the endochronic-damage model of one formulation (Eq. 5.41)",
        description="Fit the model jointly to the virgin tests of one formulation whose kind "
        "is in calibration.fit_kinds (cyclic + monotonic, Ch. 6.2) and write result.json, "
        "parameters.csv (Table 6.1 layout with standard errors), per_test.csv, starts.csv, "
        "curves.csv and cycles.csv (measured vs model per-cycle metrics, Fig. 5.3b-c).",
    )
    _common(fit)
    fit.add_argument("--progress", action="store_true", help="show a progress bar")
    fit.add_argument(
        "--force",
        action="store_true",
        help="fit even when the data cannot determine the model: fewer than "
        f"{POINTS_PER_PARAMETER} data points per free parameter, or damage and endochronic "
        "branches without a test that unloads (as calibration.force: true)",
    )
    fit.set_defaults(func=_calibrate)

    check = subparsers.add_parser(
        "validate-calibration",
        help="compare a calibration with the formulation's unloading tests (Ch. 5.4.4)",
        description="Simulate the virgin tests of the formulation whose kind is in "
        "calibration.validate_kinds and that the fit did not use; write validation.csv "
        "(RMSE, R^2 per test) and curves.csv.",
    )
    _common(check)
    check.add_argument("--calibration", required=True, help="result.json of `calibrate`")
    check.set_defaults(func=_validate)

    sens = subparsers.add_parser(
        "sensitivity",
        help="one-at-a-time (Figs 5.4-5.6) and Sobol sensitivity of a calibration",
        description="Perturb the calibrated parameters one at a time and compute Sobol "
        "indices of the first and stabilized peak stress, the cumulative energy and the "
        "residual strain; write oat_curves.csv, oat_peaks.csv and sobol.csv.",
    )
    _common(sens)
    sens.add_argument("--calibration", required=True, help="result.json of `calibrate`")
    sens.set_defaults(func=_sensitivity)


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default="config/config.yaml", help="workflow config")
    parser.add_argument("--formulation", required=True, help="formulation name, e.g. 85-15")
    parser.add_argument("--results", default="results", help="results folder of the workflow")
    parser.add_argument("--out-dir", required=True, help="output folder")


def _calibrate(args: argparse.Namespace) -> int:
    from pipeline.calibration import calibrate_formulation

    result, ids, warned = calibrate_formulation(
        load_config(args.config),
        args.formulation,
        args.results,
        args.out_dir,
        force=args.force,
        progress=args.progress,
    )
    for message in warned:
        print(f"warning: {message}")
    print(
        f"{args.formulation}: {len(ids)} tests, RMSE {result.rmse:.4g} MPa, "
        f"{result.agreement:.0%} of starts in the best basin, {result.n_evaluations} "
        f"evaluations in {result.wall_time_s:.1f} s -> {args.out_dir}"
    )
    return 0


def _validate(args: argparse.Namespace) -> int:
    from pipeline.calibration import validate_calibration

    cfg = load_config(args.config)
    ids = validate_calibration(cfg, args.formulation, args.results, args.calibration, args.out_dir)
    print(f"{args.formulation}: validated against {len(ids)} test(s) -> {args.out_dir}")
    return 0


def _sensitivity(args: argparse.Namespace) -> int:
    from pipeline.calibration import sensitivity_study

    cfg = load_config(args.config)
    peaks = sensitivity_study(cfg, args.formulation, args.calibration, args.out_dir)
    n_parameters = peaks["parameter"].nunique()
    print(f"{args.formulation}: sensitivity of {n_parameters} parameters -> {args.out_dir}")
    return 0
