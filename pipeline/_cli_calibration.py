"""Sub-commands of the calibration stage (thesis Ch. 5.4–5.5, 6.2): ``calibrate``,
``validate-calibration`` and ``sensitivity``.

Each reads the reduced test curves written by the test stage
(``<results>/tests/<test_id>/curve.nc``: ``strain_1`` and ``stress_MPa`` as measured) and
writes one output folder atomically, every file with its provenance.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline._errors import InputError
from pipeline.config import WorkflowConfig, load_config
from pipeline.io import atomic_directory, provenance, write_csv_atomic, write_json_atomic
from pipeline.io._files import read_netcdf, read_text, reading

#: Defaults of the ``calibration:`` config block (the library defaults are more thorough).
DEFAULTS: dict[str, Any] = {
    "fit_kinds": ["cyclic", "monotonic"],
    "validate_kinds": ["loading_unloading"],
    "n_ogden": 1,
    "n_branches": None,  # None: the N of the formulation's preset (Table 6.1)
    "n_branch_terms": 1,
    "fit_offset": True,
    "damage": True,
    "seed": 0,
    "n_starts": 32,
    "max_nfev": 1500,
    "strain_step": 0.001,
    "n_refine": 2,
    "refine_nfev": 2000,
    "n_agree": 0,
    "workers": None,
    "force": False,
    "sensitivity": {"relative_change": 0.25, "sobol_samples": 64, "sobol_range": 0.2},
}


#: Fewest data points per free parameter that a calibration accepts without --force.
POINTS_PER_PARAMETER = 10

#: Test kinds that unload: damage (Eq. 5.13) and the endochronic branches act on unloading.
UNLOADING_KINDS = ("cyclic", "loading_unloading")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the calibration sub-commands to the ``compax`` parser."""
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


def settings(cfg: WorkflowConfig) -> dict[str, Any]:
    """The ``calibration:`` block of the config with the defaults filled in."""
    block = dict(cfg.config.get("calibration") or {})
    unknown = sorted(set(block) - set(DEFAULTS))
    if unknown:
        raise InputError(
            f"calibration: unknown option(s) {unknown}; expected {sorted(DEFAULTS)}", cfg.path
        )
    merged = {**DEFAULTS, **block}
    merged["sensitivity"] = {**DEFAULTS["sensitivity"], **(block.get("sensitivity") or {})}
    return merged


def formulation_tests(cfg: WorkflowConfig, formulation: str, kinds: list[str]) -> list[str]:
    """Ids of the virgin tests of a formulation with a kind in ``kinds``, sheet order."""
    if formulation not in cfg.formulations.get("formulations", {}):
        raise InputError(
            f"formulation '{formulation}' is not in the formulations file; expected one of "
            f"{sorted(cfg.formulations.get('formulations', {}))}",
            cfg.config["formulations"],
        )
    ids = []
    for test_id, row in cfg.tests.iterrows():
        specimen = cfg.specimen(row["specimen_id"])
        if (
            specimen["formulation"] == formulation
            and row["state"] == "virgin"
            and row["kind"] in kinds
        ):
            ids.append(str(test_id))
    return ids


def read_curve(results: Path, test_id: str) -> tuple[np.ndarray, np.ndarray, Path]:
    """Measured nominal strain and stress of a reduced test (``curve.nc``)."""
    path = results / "tests" / test_id / "curve.nc"
    if not path.is_file():
        raise InputError("reduced test curve not found (run the test stage first)", path)
    data = read_netcdf(path, f"the reduced curve of test '{test_id}'")
    for name in ("strain_1", "stress_MPa"):
        if name not in data:
            raise InputError(f"variable '{name}' missing; expected a reduced curve", path)
    strain = np.asarray(data["strain_1"].values, dtype=float)
    stress = np.asarray(data["stress_MPa"].values, dtype=float)
    if strain.size < 2 or not (np.all(np.isfinite(strain)) and np.all(np.isfinite(stress))):
        raise InputError("strain_1/stress_MPa: expected finite values, at least 2", path)
    return strain, stress, path


def _preset_branches(cfg: WorkflowConfig, formulation: str) -> int:
    from mechanics import presets

    entry = cfg.formulations["formulations"][formulation]
    return presets.load(entry["preset"]).N if entry.get("preset") else 3


def check_determined(
    cfg: WorkflowConfig, formulation: str, options: dict, n_branches: int, curves: dict
) -> None:
    """Refuse a fit that the data cannot determine (unless ``options["force"]``).

    A fit needs `POINTS_PER_PARAMETER` data points per free parameter, and a test that
    unloads (cyclic or loading-unloading) for the damage parameters and the endochronic
    branches: a monotonic loading alone cannot tell them from the elastic branch.

    Raises
    ------
    InputError
        Naming the config file, the formulation, the tests and the data that are needed.
    """
    from mechanics.calibration import ParameterSpace

    if options["force"]:
        return
    space = ParameterSpace(
        M=options["n_ogden"],
        N=n_branches,
        P=options["n_branch_terms"],
        damage=options["damage"],
        fit_offset=options["fit_offset"],
    )
    kinds = {cfg.test(t)["kind"] for t in curves}
    where = f"calibration of '{formulation}' on {', '.join(curves)}"
    unloading = [name for name, on in (("damage", options["damage"]), (
        "endochronic branches", n_branches > 0)) if on]  # fmt: skip
    if unloading and not kinds & set(UNLOADING_KINDS):
        raise InputError(
            f"{where}: {' and '.join(unloading)} cannot be identified from "
            f"{'/'.join(sorted(kinds))} tests alone; add a test that unloads ("
            f"{' or '.join(UNLOADING_KINDS)}) to calibration.fit_kinds, or set damage: false "
            "and n_branches: 0, or pass --force",
            cfg.path,
        )
    n_points = sum(strain.size for strain, _ in curves.values())
    needed = POINTS_PER_PARAMETER * space.size
    if n_points < needed:
        raise InputError(
            f"{where}: {n_points} data points for {space.size} free parameters; a fit needs "
            f"at least {needed} ({POINTS_PER_PARAMETER} per parameter): add tests or longer "
            "records, fit fewer parameters (n_ogden, n_branches, n_branch_terms, damage, "
            "fit_offset), or pass --force",
            cfg.path,
        )


def _cycle_table(
    cfg: WorkflowConfig, test_id: str, strain, stress, model, path: Path
) -> pd.DataFrame:
    from pipeline.cyclic import reduce_cycles

    row = cfg.test(test_id)
    try:
        measured = reduce_cycles(strain, stress, row["strain_max"], row["strain_min"])
        simulated = reduce_cycles(strain, model, row["strain_max"], row["strain_min"])
    except InputError as error:
        raise InputError(f"test '{test_id}': {error.problem}", path) from None
    table = measured.merge(simulated, on="cycle", suffixes=("", "_model"))
    table.insert(0, "test_id", test_id)
    return table


def _calibrate(args: argparse.Namespace) -> int:
    from mechanics.calibration import CalibrationTest, IdentifiabilityWarning, calibrate

    cfg = load_config(args.config)
    options = settings(cfg)
    results = Path(args.results)
    ids = formulation_tests(cfg, args.formulation, options["fit_kinds"])
    if not ids:
        raise InputError(
            f"no virgin test of formulation '{args.formulation}' with a kind in "
            f"{options['fit_kinds']} (calibration.fit_kinds)",
            cfg.config["tests"],
        )
    curves, tests, inputs = {}, [], []
    for test_id in ids:
        strain, stress, path = read_curve(results, test_id)
        curves[test_id] = (strain, stress)
        inputs.append(path)
        tests.append(CalibrationTest(strain, stress, name=test_id, kind=cfg.test(test_id)["kind"]))
    n_branches = options["n_branches"]
    if n_branches is None:
        n_branches = _preset_branches(cfg, args.formulation)
    options["force"] = options["force"] or args.force
    check_determined(cfg, args.formulation, options, n_branches, curves)
    record = provenance(inputs, {"calibration": options, "formulation": args.formulation})
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        result = calibrate(
            tests,
            n_ogden=options["n_ogden"],
            n_branches=n_branches,
            n_branch_terms=options["n_branch_terms"],
            fit_offset=options["fit_offset"],
            damage=options["damage"],
            seed=options["seed"],
            n_starts=options["n_starts"],
            max_nfev=options["max_nfev"],
            strain_step=options["strain_step"],
            n_refine=options["n_refine"],
            refine_nfev=options["refine_nfev"],
            n_agree=options["n_agree"],
            workers=options["workers"],
            progress=args.progress,
            provenance=record,
        )
    for warning in caught:
        print(f"warning: {warning.message}")
    out = Path(args.out_dir)
    with atomic_directory(out) as tmp:
        write_json_atomic(tmp / "result.json", json.loads(result.to_json()))
        write_csv_atomic(tmp / "parameters.csv", result.table(), record)
        write_csv_atomic(tmp / "per_test.csv", result.per_test, record)
        write_csv_atomic(tmp / "starts.csv", result.starts, record)
        write_csv_atomic(tmp / "curves.csv", _curves(result, curves, cfg), record)
        cycles = [
            _cycle_table(cfg, t, *curves[t], result.simulate(curves[t][0]), path)
            for t, path in zip(ids, inputs, strict=True)
            if cfg.test(t)["kind"] == "cyclic"
        ]
        cycles_frame = pd.concat(cycles, ignore_index=True) if cycles else pd.DataFrame()
        write_csv_atomic(tmp / "cycles.csv", cycles_frame, record)
    print(
        f"{args.formulation}: {len(ids)} tests, RMSE {result.rmse:.4g} MPa, "
        f"{result.agreement:.0%} of starts in the best basin, {result.n_evaluations} "
        f"evaluations in {result.wall_time_s:.1f} s -> {out}"
    )
    return 0


def _curves(result, curves: dict, cfg: WorkflowConfig, step: float = 1e-3) -> pd.DataFrame:
    from mechanics.calibration import decimate

    frames = []
    for test_id, (strain, stress) in curves.items():
        model = result.simulate(strain)
        keep = decimate(strain, step)
        frames.append(
            pd.DataFrame(
                {
                    "test_id": test_id,
                    "kind": cfg.test(test_id)["kind"],
                    "strain_1": strain[keep],
                    "stress_MPa": stress[keep],
                    "model_stress_MPa": model[keep],
                }
            )
        )
    return pd.concat(frames, ignore_index=True)


def _load_result(path: str | Path):
    from mechanics.calibration import CalibrationResult

    path = Path(path)
    with reading(path, "a calibration result"):
        return CalibrationResult.from_json(read_text(path)), path


def _validate(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    options = settings(cfg)
    result, result_path = _load_result(args.calibration)
    used = {t["name"] for t in result.provenance.get("tests", [])}
    ids = [
        t for t in formulation_tests(cfg, args.formulation, options["validate_kinds"])
        if t not in used
    ]  # fmt: skip
    curves, inputs, rows = {}, [result_path], []
    for test_id in ids:
        strain, stress, path = read_curve(Path(args.results), test_id)
        curves[test_id] = (strain, stress)
        inputs.append(path)
        model = result.simulate(strain)
        error = model - stress
        peak = int(np.argmax(strain))
        unloading = slice(peak, None)
        total = float(np.sum((stress - stress.mean()) ** 2))
        rows.append(
            {
                "test_id": test_id,
                "kind": cfg.test(test_id)["kind"],
                "n_points": strain.size,
                "rmse_MPa": float(np.sqrt(np.mean(error**2))),
                "r2": 1.0 - float(error @ error) / total if total > 0 else float("nan"),
                "unloading_rmse_MPa": float(np.sqrt(np.mean(error[unloading] ** 2))),
                "max_stress_MPa": float(stress.max()),
                "model_max_stress_MPa": float(model.max()),
            }
        )
    record = provenance(inputs, {"calibration": options, "formulation": args.formulation})
    columns = ["test_id", "kind", "n_points", "rmse_MPa", "r2", "unloading_rmse_MPa",
               "max_stress_MPa", "model_max_stress_MPa"]  # fmt: skip
    out = Path(args.out_dir)
    with atomic_directory(out) as tmp:
        write_csv_atomic(tmp / "validation.csv", pd.DataFrame(rows, columns=columns), record)
        frame = _curves(result, curves, cfg) if curves else pd.DataFrame(
            columns=["test_id", "kind", "strain_1", "stress_MPa", "model_stress_MPa"]
        )  # fmt: skip
        write_csv_atomic(tmp / "curves.csv", frame, record)
    print(f"{args.formulation}: validated against {len(ids)} test(s) -> {out}")
    return 0


def _sensitivity(args: argparse.Namespace) -> int:
    from mechanics.sensitivity import one_at_a_time, sobol_indices

    cfg = load_config(args.config)
    options = settings(cfg)["sensitivity"]
    result, result_path = _load_result(args.calibration)
    ids = formulation_tests(cfg, args.formulation, ["cyclic"])
    if not ids:
        raise InputError(
            f"no virgin cyclic test of formulation '{args.formulation}' for the strain levels",
            cfg.config["tests"],
        )
    row = cfg.test(ids[0])
    levels = dict(
        strain_max=float(row["strain_max"]),
        strain_min=float(row["strain_min"]),
        n_cycles=int(row["n_cycles"]),
    )
    curves, peaks = one_at_a_time(
        result.parameters, relative_change=options["relative_change"], **levels
    )
    sobol = sobol_indices(
        result.parameters,
        relative_range=options["sobol_range"],
        n_samples=options["sobol_samples"],
        seed=settings(cfg)["seed"],
        **levels,
    )
    record = provenance([result_path], {"sensitivity": options, "levels": levels})
    out = Path(args.out_dir)
    with atomic_directory(out) as tmp:
        write_csv_atomic(tmp / "oat_curves.csv", curves, record)
        write_csv_atomic(tmp / "oat_peaks.csv", peaks, record)
        write_csv_atomic(tmp / "sobol.csv", sobol, record)
    print(f"{args.formulation}: sensitivity of {peaks['parameter'].nunique()} parameters -> {out}")
    return 0
